"""The benchmark's truth is richer than the detectors' model; the paper's case is not."""

from __future__ import annotations

import numpy as np

from fddbench import draw, load_scenario, simulate
from fddbench.plant.aero import load_terms
from fddbench.plant.kernels import open_loop


def _replay_gap(sid: str, run: int = 0, seed: int = 0) -> tuple[float, float]:
    """Max |x1| gap of the nominal model replayed open-loop over the fault-free part, and the
    run's sensor noise rms."""
    sc = load_scenario(sid)
    trial, spec = simulate(sc, run, seed), draw(sc, run, seed)
    truth = trial.truth
    n = sc.n_samples if trial.fault_time is None else round(trial.fault_time * sc.sample_rate_hz)
    act = spec.plant.actuator
    gain, ch = load_terms(
        np.full(n, spec.flight.qbar), truth.alpha[:n], truth.p[:n], np.full(n, spec.flight.V),
        spec.plant.aero, act.r,
    )  # fmt: skip
    # The paper's model, eq. (14), from the true state with what the valve received.
    u_valve, p = truth.u_valve[:n].copy(), spec.plant.vector()
    X = open_loop(truth.x[0].copy(), sc.substeps, sc.integrator_dt_s, u_valve, act.M, gain, ch, p)
    return float(np.max(np.abs(X[:, 0] - truth.x[:n, 0]))), spec.position_noise_m


def test_paper_case_is_the_model_itself() -> None:
    gap, _ = _replay_gap("addsafe-paper")
    assert gap < 1e-9


def test_benchmark_case_is_not_the_model() -> None:
    for run in range(3):
        gap, noise = _replay_gap("addsafe-disconnection", run)
        assert gap > noise, (run, gap, noise)
        gap_matched, _ = _replay_gap("addsafe-disconnection-matched", run)
        assert gap_matched < 1e-9
