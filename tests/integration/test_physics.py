"""Physical sanity of the truth model at the reference flight point."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.plant.aero import load_terms, rod_force
from fddbench.plant.params import FlightPoint, PlantParams
from fddbench.sim.faults import NoFault


def test_rod_follows_10mm_doublet_within_half_a_second(scenario_file) -> None:
    path = scenario_file(
        changes={
            "command": {
                "kind": "doublet",
                "amplitude_m": 0.01,
                "period_s": 4.0,
                "start_s": 1.0,
                "repeat_s": 0.0,
            },
            "fault": {"kind": "none"},
        },
        drop=["command.amplitudes_m", "command.frequencies_hz", "command.ramp_s", "fault.time_s"],
    )
    trial = simulate(load_scenario(path), run=0, seed=0)
    t, x1 = trial.observations.t, trial.truth.x[:, 0]
    for step_t, target in ((1.0, 0.01), (3.0, -0.01)):
        window = (t >= step_t + 0.5) & (t < step_t + 2.0)
        err = np.abs(x1[window] - target)
        assert err.max() < 0.5e-3, f"step at {step_t} s: still {err.max() * 1e3:.2f} mm off after 0.5 s"


def test_pressure_bounded_and_aero_force_in_range() -> None:
    sc = load_scenario("addsafe-disconnection")
    for run in range(3):
        trial = simulate(sc, run=run, seed=5)
        x = trial.truth.x
        assert np.all(np.abs(x[:, 2]) < 1.0)
        stall = sc.plant.actuator.stall_force_n
        before = np.abs(trial.truth.aero_force[~trial.truth.fault]) / stall
        assert before.max() < 0.40, before.max()
        assert np.all(trial.truth.aero_force[trial.truth.fault] == 0.0)


def test_the_truth_s_rod_force_is_computed_when_read_from_the_run_s_own_load() -> None:
    import pickle

    from fddbench.sim.trial import Deferred

    sc = load_scenario("addsafe-disconnection-matched")
    trial = simulate(sc, run=2, seed=5)
    truth = trial.truth
    assert isinstance(vars(truth)["_aero_force"], Deferred)  # a campaign never pays for it
    o, x, par, r = trial.observations, truth.x, trial.parameters, sc.plant.actuator.r
    # The run's true load: true alpha and roll rate, the drawn coefficients and flight point.
    aero = replace(sc.plant.aero, C_H0=par["C_H0"], C_Halpha=par["C_Halpha_per_rad"],
                   C_Hdelta=par["C_Hdelta_per_rad"])  # fmt: skip
    n = o.t.size
    gain, ch = load_terms(np.full(n, par["qbar_pa"]), truth.alpha, truth.p, np.full(n, par["v_mps"]), aero, r)
    want = x[:, 3] * rod_force(x[:, 0], gain, ch, aero.C_Hdelta, r)
    np.testing.assert_allclose(truth.aero_force, want, rtol=1e-12, atol=1e-9)
    assert truth.aero_force is truth.aero_force  # computed once, then kept
    assert np.array_equal(pickle.loads(pickle.dumps(truth)).aero_force, truth.aero_force)
    assert np.array_equal(trial.head(100).truth.aero_force, truth.aero_force[:100])


def test_aero_force_at_reference_point_is_5_to_40_percent_of_stall() -> None:
    plant = PlantParams.nominal()
    fp = FlightPoint()
    gain, ch = load_terms(
        np.array([fp.qbar]),
        np.array([fp.alpha]),
        np.zeros(1),
        np.array([fp.V]),
        plant.aero,
        plant.actuator.r,
    )
    for x1 in (0.0, 0.02, 0.04):  # the null hinge moment is near -23 mm
        share = (
            abs(float(rod_force(x1, gain, ch, plant.aero.C_Hdelta, plant.actuator.r)[0]))
            / plant.actuator.stall_force_n
        )
        assert 0.05 < share < 0.40, (x1, share)
    # and the calibration: no hinge moment at -12 deg
    x_null = plant.actuator.r * np.sin(np.radians(-12.0))
    assert abs(float(rod_force(x_null, gain, ch, plant.aero.C_Hdelta, plant.actuator.r)[0])) < 1e-6


def _fault_effect_rms(sid: str, runs: int = 3) -> tuple[float, float]:
    sc = load_scenario(sid)
    healthy = replace(sc, fault=NoFault())
    diffs, noise = [], []
    for run in range(runs):
        faulty = simulate(sc, run=run, seed=3)
        clean = simulate(healthy, run=run, seed=3)
        k = round(faulty.fault_time * sc.sample_rate_hz)
        d = faulty.truth.x[k:, 0] - clean.truth.x[k:, 0]
        assert np.all(faulty.truth.x[:k, 0] == clean.truth.x[:k, 0])
        diffs.append(np.sqrt(np.mean(d**2)))
        noise.append(faulty.parameters["position_noise_m"])
    return float(np.mean(diffs)), float(np.mean(noise))


def test_disconnection_visible_while_rod_moves_and_weak_when_quiet() -> None:
    moving, noise = _fault_effect_rms("addsafe-disconnection")
    quiet, _ = _fault_effect_rms("addsafe-quiet")
    assert moving > noise, f"fault effect {moving * 1e6:.1f} um vs noise {noise * 1e6:.1f} um"
    assert quiet < moving / 3, f"quiet {quiet * 1e6:.1f} um vs moving {moving * 1e6:.1f} um"
