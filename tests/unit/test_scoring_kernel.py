"""The compiled scorer gives the rows of the metric definitions composed, bit for bit."""

from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np
import pytest

from fddbench import aot
from fddbench.detector import DetectorOutput
from fddbench.score import scoring
from fddbench.score.scoring import score_run, score_run_reference
from fddbench.sim.simulate import simulate

N = 300
TS = 0.01


@pytest.fixture(autouse=True)
def scoring_kernel(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """``score_run`` on the compiled kernel, or on numba's JIT of it where no build exists:
    without this, a checkout without the install-time build would compare the reference with
    itself."""
    calls: list[str] = []

    def kernel(name: str):
        calls.append(name)
        return aot.kernel(name)

    monkeypatch.setattr(scoring, "compiled_unchecked", kernel)
    return calls


def test_the_scoring_kernel_is_what_is_tested(base, scoring_kernel: list[str]) -> None:
    out = DetectorOutput(
        alarm=np.zeros(base.observations.n_samples, bool), indicator=np.zeros(base.observations.n_samples)
    )
    score_run(base, out, 0.0)
    assert scoring_kernel == ["score_counts"]


@pytest.fixture(scope="module")
def base():
    return simulate("addsafe-disconnection", run=0, seed=0)


def _trial(base, t: np.ndarray, t_f: float | None, truth_x4: np.ndarray):
    obs = base.observations
    cut = {k: v[: t.size].copy() for k, v in vars(obs).items()}
    cut["t"] = t
    x = base.truth.x[: t.size].copy()
    x[:, 3] = truth_x4
    truth = dataclasses.replace(base.truth, x=x)
    return dataclasses.replace(base, observations=type(obs)(**cut), truth=truth, fault_time=t_f)


def _alarm(rng: np.random.Generator, kind: str) -> np.ndarray:
    if kind == "flicker":
        return rng.random(N) < 0.3
    if kind == "blocks":  # a few long intervals with short gaps, on at the start or the end
        a = np.zeros(N, bool)
        for _ in range(4):
            s = int(rng.integers(0, N))
            a[s : s + int(rng.integers(1, 60))] = True
        a[0], a[-1] = rng.random() < 0.5, rng.random() < 0.5
        return a
    return np.full(N, kind == "all")


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        x, y = a[k], b[k]
        assert type(x) is type(y), (k, x, y)
        assert (x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), (k, x, y)


@pytest.mark.parametrize("kind", ["flicker", "blocks", "all", "none"])
@pytest.mark.parametrize("t_f", [None, -1.0, 0.0, 1.234, 1.5, 2.995, 5.0])
def test_compiled_scorer_equals_the_definitions(base, kind: str, t_f: float | None) -> None:
    rng = np.random.default_rng(zlib.crc32(repr((kind, t_f)).encode()))
    t = np.arange(N) * TS
    for trial_no in range(6):
        truth = np.where(t >= (t_f if t_f is not None else np.inf), 0.0, 1.0)
        # Estimates that enter and leave the +-epsilon band; variances with zeros and negatives.
        est = truth + rng.normal(0, 0.03, N) * rng.random()
        var = np.abs(rng.normal(0, 1e-3, N))
        var[rng.random(N) < 0.05] = 0.0
        var[rng.random(N) < 0.02] = -1e-4
        alarm = _alarm(rng, kind)
        outs = [
            DetectorOutput(alarm=alarm, indicator=1 - est, estimate=est, variance=var),
            DetectorOutput(alarm=alarm, indicator=1 - est, estimate=est),
            DetectorOutput(alarm=alarm, indicator=alarm.astype(float)),
        ]
        trial = _trial(base, t, t_f, truth)
        for out in outs:
            for gap, window, eps in ((1.0, 2.0, 0.02), (0.0, 0.5, 0.05), (0.05, 0.0, 0.0)):
                got = score_run(trial, out, 0.1 * trial_no, eps, gap, window)
                _same(got, score_run_reference(trial, out, 0.1 * trial_no, eps, gap, window))


def test_times_that_are_not_increasing_are_scored_by_the_definitions(base) -> None:
    t = np.arange(N) * TS
    t[100], t[101] = t[101], t[100]
    rng = np.random.default_rng(1)
    trial = _trial(base, t, 1.5, np.where(t >= 1.5, 0.0, 1.0))
    est = rng.normal(0.5, 0.5, N)
    out = DetectorOutput(alarm=rng.random(N) < 0.2, indicator=est, estimate=est, variance=np.full(N, 0.1))
    _same(score_run(trial, out, 0.0), score_run_reference(trial, out, 0.0))


def test_campaign_trials_score_alike(base) -> None:
    from fddbench.detect.registry import make_detector
    from fddbench.detector import NominalModel
    from fddbench.sim.scenario import load_scenario

    for sid in ("addsafe-disconnection", "addsafe-nominal"):
        sc = load_scenario(sid)
        trial = simulate(sc, run=1, seed=3)
        model = NominalModel.from_scenario(sc, trial.observations)
        for det in ("ekf", "aekf", "linear-residual"):
            out = make_detector(det).run(trial.observations, model)
            _same(score_run(trial, out, 0.01), score_run_reference(trial, out, 0.01))


def test_without_the_compiled_copy_the_definitions_score(base, monkeypatch) -> None:
    monkeypatch.setattr(scoring, "compiled_unchecked", aot.compiled_unchecked)  # the real lookup
    calls = []
    reference = scoring.score_run_reference
    monkeypatch.setattr(scoring, "score_run_reference", lambda *a: calls.append(a) or reference(*a))
    n = base.observations.n_samples
    out = DetectorOutput(alarm=np.zeros(n, bool), indicator=np.zeros(n))
    monkeypatch.setenv("FDDBENCH_AOT", "0")  # no JIT compilation of the scorer either
    row = score_run(base, out, 0.0)
    assert len(calls) == 1 and row == reference(base, out, 0.0)


def test_the_kernel_sums_as_numpy_sums_an_array() -> None:
    from fddbench.score.kernels import pairwise_sum

    rng = np.random.default_rng(8)
    sizes = [*range(0, 300), 511, 512, 513, 1999, 2000, 2001, 4096, 8191, 8192, 8193, 20_000]
    for n in sizes:
        # Magnitudes over seven decades: the order of the additions shows in the last bits.
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-3, 4, n)
        assert pairwise_sum(x, 0, n) == np.add.reduce(x), n
        if n > 10:
            lo = int(rng.integers(1, n // 2))
            assert pairwise_sum(x, lo, n - lo) == np.add.reduce(x[lo:]), (n, lo)
    assert pairwise_sum(np.array([-0.0, -0.0]), 0, 2) == np.add.reduce(np.array([-0.0, -0.0]))
