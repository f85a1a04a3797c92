"""Compiled filter kernels against the numpy references and independent maths."""

from __future__ import annotations

from functools import lru_cache

import control
import numpy as np
import pytest
from scipy.linalg import expm

from fddbench import load_scenario, simulate
from fddbench.detect.outputs import divergence
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.estimation.filters import AdaptiveSettings, _longest_finite_prefix, run_augmented_filter
from fddbench.estimation.kernels import _jacobian
from fddbench.estimation.linear import linear_predictor, linear_predictor_reference
from fddbench.estimation.reference import jacobian_reference, taylor4
from fddbench.plant.actuator import rhs_reference
from fddbench.plant.kernels import _constants, rhs
from fddbench.plant.params import PlantParams


@lru_cache(maxsize=2)
def _trial(sid: str = "addsafe-disconnection"):
    sc = load_scenario(sid)
    trial = simulate(sc, run=1, seed=3)
    return trial, NominalModel.from_scenario(sc, trial.observations)


def test_jacobian_matches_finite_differences_and_reference() -> None:
    plant = PlantParams.nominal()
    p = plant.vector()
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = np.array(
            [rng.uniform(-0.04, 0.04), rng.normal(0, 0.03), rng.uniform(-0.4, 0.4), rng.uniform(0, 1)]
        )
        u = rng.uniform(-0.8, 0.8)
        args = (u, plant.actuator.M, 75000.0, -0.12, p)
        ref = jacobian_reference(x, *args)
        F = np.zeros((4, 4))
        d = _jacobian(x[0], x[1], x[2], x[3], u, 75000.0, -0.12, _constants(p, plant.actuator.M), F)
        np.testing.assert_allclose(F, ref, rtol=1e-12, atol=1e-12)
        # The derivative it returns is RK4's first stage: the right-hand side itself, to the bit.
        assert d == rhs(*x, u, plant.actuator.M, 75000.0, -0.12, p, False)
        fd = np.zeros((4, 4))
        for j in range(4):
            h = 1e-7 * max(1e-3, abs(x[j]))
            dx = np.zeros(4)
            dx[j] = h
            fd[:, j] = (rhs_reference(x + dx, *args) - rhs_reference(x - dx, *args)) / (2 * h)
        np.testing.assert_allclose(ref, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("x3", [0.999999999999, 1.0, 1.2])
def test_jacobian_returns_the_right_hand_side_where_the_valve_argument_is_clipped(x3: float) -> None:
    # 1 - x3 below the Jacobian's clip (1e-12) and below zero: the right-hand side clips at 0.
    plant = PlantParams.nominal()
    p, m = plant.vector(), plant.actuator.M
    x = (0.01, 0.02, x3, 1.0)
    d = _jacobian(*x, 0.5, 75000.0, -0.12, _constants(p, m), np.zeros((4, 4)))
    assert d == rhs(*x, 0.5, m, 75000.0, -0.12, p, False)


@pytest.mark.parametrize("implementation", ["compiled", "reference"])
def test_a_diverging_filter_is_reported_or_held_with_its_trace(implementation: str) -> None:
    # A zero innovation variance (P0[0, 0] = -R) divides by zero at the first update. Neither
    # implementation raises there (the kernel runs with numba's numpy error model): the output
    # must be NaN from the first bad sample on (a campaign scores the run as diverged there),
    # or, held, finite with a `diverged` trace from that sample on.
    trial, model = _trial()
    obs = trial.observations.head(50)
    model = model.head(50)
    r = model.measurement_variance
    kw = dict(q=(1e-4, 1e-2, 1e-2, 1e-4), r_scale=1.0, p0=(-r, 1e-4, 1e-4, 1e-2), substeps=10,
              epsilon=0.02, persistence_s=0.1, adaptive=AdaptiveSettings(),
              implementation=implementation)  # fmt: skip
    with np.errstate(all="ignore"):
        raw = run_augmented_filter(obs, model, **kw)
        out = run_augmented_filter(obs, model, allow_divergence=True, **kw)
    assert divergence(raw, 50) == (0, "indicator non-finite") and not raw.alarm.any()
    assert (out.traces["diverged"] == 1.0).all()
    assert np.isfinite(out.estimate).all()


@pytest.mark.parametrize("fails_from", [0, 1, 17, 49])
def test_longest_finite_prefix_keeps_what_completes_and_pads_with_nan(fails_from: int) -> None:
    # A stand-in kernel that raises once its record reaches sample `fails_from`.
    def kernel(y, u, gain, ch, *rest):
        if len(y) > fails_from:
            raise ZeroDivisionError
        n = len(y)
        return (np.ones((n, 4)), np.ones((n, 4)), *(np.arange(n, dtype=float) for _ in range(5)))

    n = 50
    series = tuple(np.zeros(n) for _ in range(4))
    out = _longest_finite_prefix(kernel, (*series, "rest"))
    assert [a.shape for a in out] == [(n, 4), (n, 4)] + [(n,)] * 5
    assert (out[0][:fails_from] == 1.0).all() and np.isnan(out[0][fails_from:]).all()
    np.testing.assert_array_equal(out[2][:fails_from], np.arange(fails_from))
    assert np.isnan(out[6][fails_from:]).all()


def test_taylor4_close_to_expm_at_the_filter_substep() -> None:
    plant = PlantParams.nominal()
    F = jacobian_reference(
        np.array([0.01, 0.02, 0.1, 1.0]), 0.3, plant.actuator.M, 75000.0, -0.12, plant.vector()
    )
    A = F * 1e-3  # the default substep at 100 Hz with 10 substeps
    np.testing.assert_allclose(taylor4(A), expm(A), rtol=0, atol=1e-2 * np.abs(expm(A)).max())


CONFIGS = [
    ("ekf", {}),
    ("ekf", {"q": "1e-5,1e-3,1e-3,1e-2"}),
    ("aekf", {"substeps": "5"}),  # the default tuning, fewer substeps: the oracle is slow
    (
        "aekf",
        {
            "innovation": "residual",
            "normalisation": "none",
            "q_scaling": "boizot",
            "gamma0": "3e-10",
            "gamma1": "5e-10",
        },
    ),
    ("aekf", {"normalisation": "none", "gamma0": "1e-8", "gamma1": "2e-8", "substeps": "4"}),
    ("aekf", {"prediction_restart": "4", "substeps": "5"}),
]


# The reference is plain numpy (~20 s per A-EKF trial): the A-EKF variants run with -m slow.
SLOW_CONFIGS = {2, 4, 5}


@pytest.mark.parametrize(
    ("detector", "overrides"),
    [pytest.param(*c, marks=pytest.mark.slow) if i in SLOW_CONFIGS else c for i, c in enumerate(CONFIGS)],
)
def test_compiled_filter_matches_reference_over_a_trial(detector, overrides) -> None:
    trial, model = _trial()
    obs = trial.observations
    fast = make_detector(detector, None, overrides).run(obs, model)
    slow = make_detector(detector, None, {**overrides, "implementation": "reference"}).run(obs, model)
    for name, ref in slow.arrays().items():
        got = fast.arrays()[name]
        if ref.dtype == bool:
            assert np.array_equal(got, ref), name
            continue
        cols_ref, cols_got = ref.reshape(len(ref), -1).T, got.reshape(len(got), -1).T
        for j, (r, g) in enumerate(zip(cols_ref, cols_got, strict=True)):
            # Relative to each signal's range: x4 and innovations cross zero.
            scale = float(np.abs(r).max()) or 1.0
            np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-9 * scale, err_msg=f"{name}[{j}]")
    if detector == "aekf" and overrides == {"substeps": "5"}:
        assert fast.traces["theta"].max() > 2.0  # the adaptation was exercised


def test_linear_predictor_kernel_matches_reference() -> None:
    trial, model = _trial()
    det = make_detector("linear-residual")
    Ad, Bd, C, L, _S, y0, u0 = det.design(model)
    o = trial.observations
    np.testing.assert_allclose(
        linear_predictor(Ad, Bd, C, L, o.y, o.u, y0, u0),
        linear_predictor_reference(Ad, Bd, C, L, o.y, o.u, y0, u0),
        rtol=1e-12,
        atol=1e-15,
    )


def test_linearisation_matches_analytic_jacobian() -> None:
    _, model = _trial()
    det = make_detector("linear-residual")
    Ad, Bd, C, L, S, _y0, u0 = det.design(model)
    plant = model.plant
    fp = model.flight
    from fddbench.plant.aero import load_terms, rod_force

    gain, ch = (
        float(v[0])
        for v in load_terms(
            np.array([fp.qbar]),
            np.array([fp.alpha]),
            np.zeros(1),
            np.array([fp.V]),
            plant.aero,
            plant.actuator.r,
        )
    )
    x3 = (
        -float(rod_force(0.0, gain, ch, plant.aero.C_Hdelta, plant.actuator.r)) / plant.actuator.stall_force_n
    )
    F = jacobian_reference(np.array([0.0, 0.0, x3, 1.0]), u0, plant.actuator.M, gain, ch, plant.vector())[
        :3, :3
    ]
    Ad_ref = expm(F * model.sample_period_s)
    np.testing.assert_allclose(Ad, Ad_ref, rtol=1e-4, atol=1e-6)
    # The predictor is stable and its innovation variance exceeds R.
    assert np.all(np.abs(np.linalg.eigvals(Ad - np.outer(L, C))) < 1.0)
    assert S > model.measurement_variance
    assert isinstance(control.ss(Ad, Bd[:, None], C[None, :], 0, model.sample_period_s), control.StateSpace)


@pytest.mark.parametrize("detector", ["ekf", "aekf"])
def test_q_in_normalised_units_is_the_same_filter_as_converted_si(detector: str) -> None:
    # z = (x1 / half stroke, x2 / no-load speed, x3, x4): Q_si = diag(s^2) Q_z.
    trial, model = _trial()
    a = model.plant.actuator
    scales = np.array([a.r * np.sin(np.radians(25.0)), a.phi_n / a.Ap, 1.0, 1.0])
    assert scales == pytest.approx([0.0465, 0.1, 1.0, 1.0], rel=2e-3)
    q_z = (1e-5, 1e-3, 1e-3, 1e-2)
    q_si = ",".join(repr(float(v)) for v in np.array(q_z) * scales**2)
    base = {"innovation": "residual", "normalisation": "none"} if detector == "aekf" else {}
    norm = make_detector(detector, None, {**base, "q": ",".join(map(str, q_z)), "q_units": "normalised"})
    si = make_detector(detector, None, {**base, "q": q_si, "q_units": "si"})
    out_n, out_s = norm.run(trial.observations, model), si.run(trial.observations, model)
    np.testing.assert_array_equal(out_n.states, out_s.states)
    np.testing.assert_array_equal(out_n.state_variances, out_s.state_variances)
    # ... and the units matter: the same numbers read as SI give another filter.
    raw = make_detector(detector, None, {**base, "q": ",".join(map(str, q_z)), "q_units": "si"})
    assert not np.allclose(raw.run(trial.observations, model).estimate, out_n.estimate)


def test_prediction_restart_sums_the_last_window_of_one_running_prediction() -> None:
    """I_k = sum over the last window of the squared residuals of the open-loop prediction
    started at the newest restart point k - N - ((k - N) mod R), rebuilt here with the plugin
    kit's one-sample step; at the restart samples it equals the exact statistic (R = 1)."""
    from fddbench.estimation.kernels import step_at

    trial, model = _trial()
    obs = trial.observations
    n_win, restart, ts = 30, 10, model.sample_period_s
    assert make_detector("aekf").tuning.prediction_restart == restart  # the default under test
    out = make_detector("aekf").run(obs, model)
    X, I_raw = out.states, out.traces["innovation_integral"]
    p, mass = model.vector, model.plant.actuator.M
    for k in (30, 31, 39, 40, 517, 1234, 1999):
        start = k - n_win - (k - n_win) % restart
        z, total = X[start].copy(), 0.0
        for m in range(start, k):
            z = step_at(z, obs.u[m], mass, model.gain[m], model.ch_const[m], p, ts, 5)
            if m + 1 > k - n_win:
                total += (obs.y[m + 1] - z[0]) ** 2 * ts
        np.testing.assert_allclose(I_raw[k], total, rtol=1e-9, err_msg=f"k = {k}")
    # With theta held at 1 (gamma out of reach) both filters have the same estimates, so the
    # statistic itself is compared: equal where R = 10 restarts, different in between.
    still = {"gamma0": "1e9", "gamma1": "2e9"}
    exact = make_detector("aekf", None, {**still, "prediction_restart": "1"}).run(obs, model)
    fast = make_detector("aekf", None, still).run(obs, model)
    i_exact, i_fast = exact.traces["innovation_integral"], fast.traces["innovation_integral"]
    at_restart = np.arange(n_win, len(i_exact), restart)
    np.testing.assert_array_equal(i_fast[at_restart], i_exact[at_restart])
    between = np.setdiff1d(np.arange(n_win, len(i_exact)), at_restart)
    assert np.mean(i_fast[between] != i_exact[between]) > 0.9
