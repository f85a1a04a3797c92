"""Contract checks for detector plugins, each small and named (run by ``fddbench check-detector``)."""

from __future__ import annotations

import dataclasses
import functools
import pickle
import typing
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: Fault-free runs of the false-alarm check (``check-detector --runs``).
from ..defaults import DEFAULT_FAULT_FREE_RUNS
from ..detector import Detector, DetectorOutput, NominalModel, persistence_samples, persistent
from ..score.metrics import false_alarm_episodes
from ..score.stats import wilson_interval
from ..sim.scenario import load_scenario
from ..sim.simulate import simulate
from ..sim.trial import Observations
from .outputs import divergence, output_problem
from .sandbox import DetectorRef, SandboxedDetector, SandboxedFactory

#: A false-alarm-run rate above this is reported as a warning (a tuning matter, not a broken contract).
WARN_FALSE_ALARM_RATE = 0.10
FAULT_FREE_SCENARIO = "addsafe-nominal"
CHECK_SEED = 20261213


class CheckWarning(Exception):
    """Raised by a check that passes the contract but whose result deserves attention."""


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one named check."""

    name: str
    passed: bool
    message: str
    warning: bool = False


@lru_cache(maxsize=4)
def _trial(scenario_id: str, run: int) -> tuple[Observations, NominalModel]:
    sc = load_scenario(scenario_id)
    trial = simulate(sc, run=run, seed=CHECK_SEED)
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
    # The per-sample fault labels are a decision like the alarm: held to the same causality.
    la, lb = a.fault_labels, b.fault_labels
    if (la is None) != (lb is None):
        return "fault_labels given in one output only"
    if la is not None and lb is not None:
        ra, rb = np.asarray(la, dtype=object)[:n], np.asarray(lb, dtype=object)[:n]
        if ra.shape != rb.shape or not np.array_equal(ra, rb):
            k = int(np.argmax(ra != rb)) if ra.shape == rb.shape else 0
            return f"fault_labels differs first at sample {k}"
    return None


def check_constructs(factory: Callable[[], Detector]) -> str:
    """Constructs with defaults; ``params()`` is a dict matching its tuning."""
    det = factory()
    params = det.params()
    if not isinstance(params, dict):
        raise AssertionError(f"params() returned {type(params).__name__}, expected dict")
    if isinstance(det, SandboxedDetector):
        matches = det.box.start().get("params_match_tuning", True)
    else:
        tuning = getattr(det, "tuning", None)
        is_instance = dataclasses.is_dataclass(tuning) and not isinstance(tuning, type)
        matches = not is_instance or params == dataclasses.asdict(tuning)  # type: ignore[arg-type]
    if not matches:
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
    diverged = divergence(out, n)
    if diverged:
        k, what = diverged
        raise AssertionError(f"{what} at sample {k} (a campaign's run would be 'diverged')")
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
    obs, model = _trial("addsafe-disconnection", 0)
    det = factory()
    before = det.run(obs, model)
    if isinstance(det, SandboxedDetector):
        after = det.pickled().run(obs, model)
    else:
        after = pickle.loads(pickle.dumps(det)).run(obs, model)
    problem = _describe_mismatch(before, after)
    if problem:
        raise AssertionError(f"unpickled copy gives different output: {problem}")
    return "pickles and runs identically"


def check_fault_free_alarms(
    factory: Callable[[], Detector],
    runs: int = DEFAULT_FAULT_FREE_RUNS,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """False alarms on ``runs`` fault-free trials, as a run rate with its Wilson 95 % interval.

    Fails only when the alarm is on from the first sample and never turns off (a detector that
    cannot be scored); a high false-alarm-run rate is a warning: a tuning matter, which the
    leaderboard's false-alarm budget handles.
    """
    sc = load_scenario(FAULT_FREE_SCENARIO)
    det = factory()
    alarmed, episodes = 0, 0
    for i in range(runs):
        trial = simulate(sc, run=i, seed=CHECK_SEED)
        obs = trial.observations
        alarm = np.asarray(det.run(obs, NominalModel.from_scenario(sc, obs)).alarm, dtype=bool)
        if alarm.size and alarm.all():
            raise AssertionError(
                f"the alarm is on from the first sample and never turns off ({FAULT_FREE_SCENARIO} run {i})"
            )
        n_ep = false_alarm_episodes(obs.t, alarm, None, sc.scoring.merge_gap_s)
        alarmed += n_ep > 0
        episodes += n_ep
        if progress is not None:
            progress(i + 1, runs)
    lo, hi = wilson_interval(alarmed, runs)
    msg = (
        f"{alarmed} of {runs} fault-free runs of {FAULT_FREE_SCENARIO} raise a false alarm "
        f"(run rate {alarmed / runs:.2f} [{lo:.2f}, {hi:.2f}] at 95 %; {episodes} episodes)"
    )
    if alarmed / runs > WARN_FALSE_ALARM_RATE:
        raise CheckWarning(f"{msg}: above {WARN_FALSE_ALARM_RATE:.0%}, consider a less sensitive tuning")
    return msg


def check_indicator_matches_alarm(factory: Callable[[], Detector]) -> str:
    """``indicator > threshold`` held for the tuning's ``persistence_s`` is the ``alarm``.

    The harness calibrates a threshold on ``indicator`` to compare detectors at one false-alarm
    budget; that is the detector's own decision at another threshold only when its native
    threshold reproduces its alarm. Checked on a disconnection and on a fault-free trial.
    """
    det = factory()
    persistence_s = float(det.params().get("persistence_s", 0.0))
    for scenario in ("addsafe-disconnection", FAULT_FREE_SCENARIO):
        obs, model = _trial(scenario, 0)
        out = det.run(obs, model)
        if out.threshold is None:
            raise AssertionError(
                "the output declares no threshold: set DetectorOutput.threshold to the native "
                "threshold on indicator (alarm = indicator > threshold, held for persistence_s)"
            )
        samples = persistence_samples(persistence_s, model.sample_period_s)
        again = persistent(np.asarray(out.indicator, dtype=float) > out.threshold, samples)
        alarm = np.asarray(out.alarm, dtype=bool)
        if not np.array_equal(again, alarm):
            k = int(np.argmax(again != alarm))
            raise AssertionError(
                f"indicator > {out.threshold:g} held for {samples} samples differs from alarm at "
                f"sample {k} of {scenario} run 0 (alarm {bool(alarm[k])}, indicator "
                f"{float(out.indicator[k]):.6g}): make alarm that rule, or indicator its measure"
            )
    return f"alarm = indicator > {out.threshold:g} held for {samples} samples, on both trials"


CHECKS: dict[str, Callable[[Callable[[], Detector]], str]] = {
    "constructs": check_constructs,
    "shapes-and-finite": check_shapes_and_finite,
    "indicator-matches-alarm": check_indicator_matches_alarm,
    "deterministic": check_deterministic,
    "causal": check_causal,
    "picklable": check_picklable,
    "fault-free-alarms": check_fault_free_alarms,
}


#: Training runs of ``addsafe-nominal`` a learning detector is fitted on before its checks.
CHECK_TRAIN_RUNS = 10


def _training_trials() -> list[tuple[Observations, NominalModel]]:
    """The fault-free runs a learning detector is fitted on before its checks."""
    from ..defaults import TRAIN_FIRST_RUN

    return [_trial("addsafe-nominal", TRAIN_FIRST_RUN + i) for i in range(CHECK_TRAIN_RUNS)]


def _fitted(ref: DetectorRef) -> DetectorRef:
    """``ref`` fitted in its sandbox on fault-free training runs, when its detector learns."""
    import dataclasses

    from .sandbox import describe, wire
    from .sandbox.fitting import fit_in_sandbox
    from .sandbox.supervisor import sandbox_for

    if ref.fitted is not None or not describe(ref).get("learns"):
        return ref
    state, _ = fit_in_sandbox(sandbox_for(ref), [wire.trial_payload(o, m) for o, m in _training_trials()])
    return dataclasses.replace(ref, fitted=state)


def _fitted_factory(factory: Callable[[], Detector]) -> Callable[[], Detector]:
    """``factory``, or, for a detector that learns, copies of one instance fitted in-process."""
    import pickle

    probe = factory()
    if not getattr(probe, "learns", False) or not callable(getattr(probe, "fit", None)):
        return factory
    trials = _training_trials()
    probe.fit([o for o, _ in trials], [m for _, m in trials])
    state = pickle.dumps(probe)
    return lambda: pickle.loads(state)


def run_checks(
    target: Callable[[], Detector] | DetectorRef,
    names: list[str] | None = None,
    fault_free_runs: int = DEFAULT_FAULT_FREE_RUNS,
    progress: Callable[[int, int], None] | None = None,
) -> list[CheckResult]:
    """Run the named checks (all by default); a check that raises fails with its message.

    ``target`` is a :class:`DetectorRef` (the detector runs in its sandbox, as in a campaign:
    what ``check-detector`` does; a detector that learns is fitted first, in its sandbox, on
    ``CHECK_TRAIN_RUNS`` fault-free runs at the training indices) or a factory of detectors run
    in this process (a plugin's own unit tests). ``fault_free_runs`` and ``progress`` go to the
    fault-free-alarms check.
    """
    if isinstance(target, DetectorRef):
        target = _fitted(target)
        boxed = SandboxedFactory(target)
        try:
            return run_checks(typing.cast(Callable[[], Detector], boxed), names, fault_free_runs, progress)
        finally:
            boxed.close()
    factory = _fitted_factory(target)
    results = []
    for name in names or list(CHECKS):
        fn = CHECKS[name]
        if fn is check_fault_free_alarms:
            fn = functools.partial(fn, runs=fault_free_runs, progress=progress)
        try:
            results.append(CheckResult(name, True, fn(factory)))
        except CheckWarning as warn:
            results.append(CheckResult(name, True, str(warn), warning=True))
        except Exception as exc:  # a plugin may raise anything; report it, do not crash
            msg = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            results.append(CheckResult(name, False, msg))
    return results
