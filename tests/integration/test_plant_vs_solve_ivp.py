"""The fixed-step RK4 truth agrees with scipy's adaptive solve_ivp over a whole run."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fddbench import draw, load_scenario, simulate
from fddbench.plant.actuator import rhs_reference
from fddbench.plant.aero import load_terms
from fddbench.plant.realistic_reference import lvdt_reading, rhs_realistic_reference


@pytest.mark.slow
def test_rk4_truth_matches_solve_ivp(scenario_file) -> None:
    # Quantisation off: a one-LSB flip between integrators would change u and mask the comparison.
    # The matched truth (eq. 14 alone); the realistic one has its own test below.
    no_lsb = {"sensor": {"quantisation_bits": 0}}
    sc = load_scenario(scenario_file("addsafe-disconnection-matched", changes=no_lsb))
    trial = simulate(sc, run=2, seed=11)
    spec = draw(sc, 2, 11)
    obs, truth = trial.observations, trial.truth
    p = spec.plant.vector()
    act, aero = spec.plant.actuator, spec.plant.aero
    noise = obs.y - truth.x[:, 0]  # the sensor noise of this run, recovered exactly
    gain, ch = load_terms(
        np.full(sc.n_samples, spec.flight.qbar),
        truth.alpha,
        truth.p,  # the roll model's true roll rate
        np.full(sc.n_samples, spec.flight.V),
        aero,
        act.r,
    )
    Ts = sc.sample_period_s
    x = truth.x[0, :3].copy()
    worst = 0.0
    for k in range(sc.n_samples):
        worst = max(worst, abs(x[0] - truth.x[k, 0]))
        # Close the loop on solve_ivp's own state so the two runs are independent.
        u = float(np.clip(act.K * (obs.x_cmd[k] - (x[0] + noise[k])), -1.0, 1.0))
        conn, mass = truth.x[k, 3], (act.M if truth.x[k, 3] > 0.5 else act.m_rod)

        def f(_t, s, u=u, conn=conn, mass=mass, k=k):
            return rhs_reference(np.array([*s, conn]), u, mass, gain[k], ch[k], p)[:3]

        sol = solve_ivp(f, (0.0, Ts), x, method="DOP853", rtol=1e-12, atol=1e-14)
        x = sol.y[:, -1]
    assert worst < 1e-8, f"max |x1_rk4 - x1_ivp| = {worst:.3e} m"


def test_realistic_truth_matches_solve_ivp(scenario_file) -> None:
    # The eight-state truth (valve, friction, sensor lag and errors, compliant attachment)
    # through a disconnection, each interval integrated by DOP853 from solve_ivp's own state.
    sc = load_scenario(
        scenario_file(
            changes={
                "sensor": {"quantisation_bits": 0},
                "duration_s": 5.0,
                "fault": {"kind": "disconnection", "time_s": 2.5},
            }
        )
    )
    assert sc.truth_model.realistic
    trial = simulate(sc, run=4, seed=3)
    spec = draw(sc, 4, 3)
    obs, truth = trial.observations, trial.truth
    p = spec.plant.vector()
    act, aero, dyn = spec.plant.actuator, spec.plant.aero, spec.truth
    stroke = act.stroke_m
    noise = obs.y - np.array([lvdt_reading(z, dyn, stroke) for z in truth.hidden[:, 4]])
    gain, ch = load_terms(
        np.full(sc.n_samples, spec.flight.qbar), truth.alpha, truth.p,
        np.full(sc.n_samples, spec.flight.V), aero, act.r,
    )  # fmt: skip
    Ts = sc.sample_period_s
    s = np.concatenate([truth.x[0, :3], truth.hidden[0]])
    worst = 0.0
    for k in range(sc.n_samples):
        worst = max(worst, abs(s[0] - truth.x[k, 0]), abs(s[5] - truth.hidden[k, 2]))
        reading = lvdt_reading(s[7], dyn, stroke) + noise[k]
        u = float(np.clip(act.K * (obs.x_cmd[k] - reading), -1.0, 1.0))
        conn = truth.x[k, 3]
        args = (conn, u, act.M, gain[k], ch[k], p, dyn, act.m_rod, act.M - act.m_rod)

        def f(_t, state, args=args):
            return rhs_realistic_reference(state, *args)

        s = solve_ivp(f, (0.0, Ts), s, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    assert worst < 1e-8, f"max |x_rk4 - x_ivp| (rod, surface) = {worst:.3e} m"
