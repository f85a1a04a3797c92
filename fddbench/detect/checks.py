"""Contract checks for detector plugins, each small and named (run by ``fddbench check-detector``)."""

from __future__ import annotations

import dataclasses
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..detector import Detector, DetectorOutput, NominalModel, output_problem
from ..sim.scenario import load_scenario
from ..sim.simulate import simulate
from ..sim.trial import Observations

#: False-alarm budget on one fault-free 20 s trial: a detector beyond it is not usable as is.
MAX_FAULT_FREE_ONSETS = 3
MAX_FAULT_FREE_FRACTION = 0.05


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one named check."""

    name: str
    passed: bool
    message: str


@lru_cache(maxsize=4)
def _trial(scenario_id: str, run: int) -> tuple[Observations, NominalModel]:
    sc = load_scenario(scenario_id)
    trial = simulate(sc, run=run, seed=20261213)
    return trial.observations, NominalModel.from_scenario(sc, trial.observations)


def _perturbed_after(obs: Observations, k: int) -> Observations:
    """The same trial with plausible changes (extra sensor noise, valve dither) from sample k on.

    Small changes suffice: any dependence of output before k on them shows far above 1e-9.
    """
    rng = np.random.default_rng(k)
    n = obs.n_samples
    y, u = obs.y.copy(), obs.u.copy()
    y[k:] += 2e-5 * rng.standard_normal(n - k)
    u[k:] = np.clip(u[k:] + 0.01 * rng.standard_normal(n - k), -1.0, 1.0)
    return obs.replace_signals(y=y, u=u)


def _describe_mismatch(a: DetectorOutput, b: DetectorOutput, n: int | None = None) -> str | None:
    """Name the first array that differs between two outputs (over the first n samples)."""
    aa, bb = a.arrays(), b.arrays()
    if set(aa) != set(bb):
        return f"different outputs: {sorted(set(aa) ^ set(bb))}"
    for name, va in aa.items():
        va, vb = np.asarray(va), np.asarray(bb[name])
        if n is not None:
            va, vb = va[:n], vb[:n]
        if va.shape != vb.shape:
            return f"{name}: shapes {va.shape} vs {vb.shape}"
        if va.dtype == bool or vb.dtype == bool:
            if not np.array_equal(va, vb):
                k = int(np.argmax(va != vb))
                return f"{name} differs first at sample {k}"
        elif not np.allclose(va, vb, rtol=1e-9, atol=1e-12, equal_nan=True):
            bad = ~np.isclose(va, vb, rtol=1e-9, atol=1e-12, equal_nan=True)
            k = int(np.argmax(bad.reshape(bad.shape[0], -1).any(axis=1)))
            return f"{name} differs first at sample {k}"
    return None


def check_constructs(factory: Callable[[], Detector]) -> str:
    """Constructs with defaults; ``params()`` is a dict matching its tuning."""
    det = factory()
    params = det.params()
    if not isinstance(params, dict):
        raise AssertionError(f"params() returned {type(params).__name__}, expected dict")
    tuning = getattr(det, "tuning", None)
    if dataclasses.is_dataclass(tuning) and params != dataclasses.asdict(tuning):
        raise AssertionError("params() differs from the tuning it runs with")
    return f"params: {params}"


def check_shapes_and_finite(factory: Callable[[], Detector]) -> str:
    """Per-sample outputs of length n, alarm boolean, every value finite."""
    obs, model = _trial("addsafe-disconnection", 0)
    out = factory().run(obs, model)
    n = obs.n_samples
    problem = output_problem(out, n)
    if problem:
        raise AssertionError(problem)
    alarm = np.asarray(out.alarm)
    if alarm.dtype != bool:
        raise AssertionError(f"alarm has dtype {alarm.dtype}, expected bool")
    return f"{len(out.arrays())} arrays of {n} samples, all finite"


def check_deterministic(factory: Callable[[], Detector]) -> str:
    """The same inputs give the same outputs, on one instance run twice and on a fresh one."""
    obs, model = _trial("addsafe-disconnection", 0)
    det = factory()
    a = det.run(obs, model)
    b = det.run(obs, model)
    c = factory().run(obs, model)
    for other, what in ((b, "a second run of the same instance"), (c, "a fresh instance")):
        problem = _describe_mismatch(a, other)
        if problem:
            raise AssertionError(f"{what} gives different output: {problem}")
    return "identical on repeat and on a fresh instance"


def check_causal(factory: Callable[[], Detector]) -> str:
    """Output for samples 0..k is unchanged when later samples are cut or changed."""
    obs, model = _trial("addsafe-disconnection", 0)
    full = factory().run(obs, model)
    n = obs.n_samples
    for k in (n // 4, n // 2, (3 * n) // 4):
        cut = factory().run(obs.head(k), model.head(k))
        problem = _describe_mismatch(full, cut, k)
        if problem:
            raise AssertionError(f"cutting the trial at sample {k} changes earlier output: {problem}")
        changed = factory().run(_perturbed_after(obs, k), model)
        problem = _describe_mismatch(full, changed, k)
        if problem:
            raise AssertionError(f"changing samples from {k} on changes earlier output: {problem}")
    return "outputs up to k do not depend on samples after k (k = n/4, n/2, 3n/4)"


def check_picklable(factory: Callable[[], Detector]) -> str:
    """Survives pickling (needed by process pools and Dask workers) and runs the same after."""
    det = factory()
    clone = pickle.loads(pickle.dumps(det))
    obs, model = _trial("addsafe-disconnection", 0)
    problem = _describe_mismatch(det.run(obs, model), clone.run(obs, model))
    if problem:
        raise AssertionError(f"unpickled copy gives different output: {problem}")
    return "pickles and runs identically"


def check_fault_free_alarms(factory: Callable[[], Detector]) -> str:
    """A fault-free trial raises at most a few alarms."""
    obs, model = _trial("addsafe-nominal", 0)
    alarm = np.asarray(factory().run(obs, model).alarm, dtype=bool)
    onsets = int(alarm[0]) + int(np.sum(alarm[1:] & ~alarm[:-1]))
    frac = float(alarm.mean())
    if onsets > MAX_FAULT_FREE_ONSETS or frac > MAX_FAULT_FREE_FRACTION:
        raise AssertionError(
            f"{onsets} alarm onsets and {frac:.1%} of the time in alarm on a fault-free trial "
            f"(allowed: <= {MAX_FAULT_FREE_ONSETS} onsets and <= {MAX_FAULT_FREE_FRACTION:.0%})"
        )
    return f"{onsets} alarm onsets, {frac:.1%} of the time in alarm on addsafe-nominal run 0"


CHECKS: dict[str, Callable[[Callable[[], Detector]], str]] = {
    "constructs": check_constructs,
    "shapes-and-finite": check_shapes_and_finite,
    "deterministic": check_deterministic,
    "causal": check_causal,
    "picklable": check_picklable,
    "fault-free-alarms": check_fault_free_alarms,
}


def run_checks(factory: Callable[[], Detector], names: list[str] | None = None) -> list[CheckResult]:
    """Run the named checks (all by default); a check that raises fails with its message."""
    results = []
    for name in names or list(CHECKS):
        try:
            results.append(CheckResult(name, True, CHECKS[name](factory)))
        except Exception as exc:  # a plugin may raise anything; report it, do not crash
            msg = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            results.append(CheckResult(name, False, msg))
    return results
