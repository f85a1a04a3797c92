"""Each fault kind against its fault-free twin (same scenario, run and seed, fault removed).

Before the onset the twin and the faulty run are identical; after it, the kind's signature is
there. The disturbances the detector does not see (local gust, roll rate), the envelope and
the validation of every kind's keys are tested here too.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fddbench import load_scenario, simulate
from fddbench.errors import ScenarioError
from fddbench.plant.actuator import simulate_reference
from fddbench.plant.kernels import simulate_closed_loop
from fddbench.sim.faults import FAULTS, Effects, NoFault

KINDS = ["disconnection", "jamming", "runaway", "oscillation", "sensor-bias", "sensor-drift", "sensor-stuck",
         "leakage", "pressure-loss"]  # fmt: skip


def _pair(kind: str, run: int = 0, seed: int = 3):
    sc = load_scenario(f"addsafe-{kind}")
    trial = simulate(sc, run=run, seed=seed)
    twin = simulate(replace(sc, fault=NoFault()), run=run, seed=seed)
    k0 = int(np.argmax(trial.truth.fault))
    return trial, twin, k0


def test_every_kind_is_registered_with_a_scenario() -> None:
    assert set(KINDS) | {"none"} == set(FAULTS)


@pytest.mark.parametrize("kind", KINDS)
def test_signature_absent_before_onset_and_truth_carries_the_kind(kind: str) -> None:
    trial, twin, k0 = _pair(kind)
    assert (
        8.0 <= trial.fault_time <= 12.0 and trial.truth.fault[k0:].all() and not trial.truth.fault[:k0].any()
    )
    assert trial.truth.fault_kind == kind and twin.truth.fault_kind == "none"
    for name in ("y", "u"):
        np.testing.assert_array_equal(
            getattr(trial.observations, name)[:k0], getattr(twin.observations, name)[:k0]
        )
    np.testing.assert_array_equal(trial.truth.x[:k0], twin.truth.x[:k0])
    # ... and present after it: the runs differ.
    assert np.abs(trial.truth.x[k0 + 10 :, :3] - twin.truth.x[k0 + 10 :, :3]).max() > 0


def test_jamming_holds_the_rod() -> None:
    trial, twin, k0 = _pair("jamming")
    x1 = trial.truth.x[k0:, 0]
    assert np.ptp(x1) == 0.0 and np.ptp(twin.truth.x[k0:, 0]) > 1e-3


@pytest.mark.parametrize("run", [0, 1, 2, 3])
def test_runaway_drives_to_a_hard_over_the_computer_does_not_command(run: int) -> None:
    trial, _, k0 = _pair("runaway", run)
    target = trial.truth.fault_values["target"]
    assert target in (-1.0, 1.0)
    assert (trial.truth.u_valve[k0:] == target).all()
    # The computer's command (what a detector sees) fights the runaway, not equal to it.
    assert not (trial.observations.u[k0:] == target).all()
    stop = 0.11 * np.sin(np.radians(25.0))
    assert trial.truth.x[-1, 0] == pytest.approx(target * stop)  # at the end stop
    assert abs(trial.truth.x[-1, 0] - trial.observations.x_cmd[-1]) > 0.02


def test_oscillation_adds_its_frequency() -> None:
    trial, twin, k0 = _pair("oscillation")
    f = trial.truth.fault_values["frequency_hz"]
    d = (trial.observations.y - twin.observations.y)[k0:]
    spec = np.abs(np.fft.rfft(d * np.hanning(d.size)))
    freqs = np.fft.rfftfreq(d.size, 0.01)
    assert abs(freqs[np.argmax(spec[1:]) + 1] - f) < 0.3, (freqs[np.argmax(spec[1:]) + 1], f)


def test_solid_oscillation_replaces_the_command(scenario_file) -> None:
    path = scenario_file(base="addsafe-oscillation", changes={"fault": {"mode": "solid", "amplitude": 0.1,
                         "frequency_hz": 2.0}})  # fmt: skip
    trial = simulate(load_scenario(path), run=0, seed=1)
    k0 = int(np.argmax(trial.truth.fault))
    t = trial.observations.t[k0:] - trial.observations.t[k0]
    np.testing.assert_allclose(trial.truth.u_valve[k0:], 0.1 * np.sin(2 * np.pi * 2.0 * t), atol=1e-12)


def test_sensor_bias_shifts_the_reading_and_the_loop_moves_the_rod_back() -> None:
    trial, twin, k0 = _pair("sensor-bias")
    b = trial.truth.fault_values["bias_m"]
    late = slice(k0 + 100, None)  # one second after onset: the loop has settled
    err = (trial.observations.y - trial.truth.x[:, 0])[late]
    assert np.mean(err) == pytest.approx(b, abs=3e-5)
    shift = (trial.truth.x[:, 0] - twin.truth.x[:, 0])[late]
    assert np.mean(shift) == pytest.approx(-b, rel=0.1)


def test_sensor_drift_grows_linearly() -> None:
    trial, _, k0 = _pair("sensor-drift")
    rate = trial.truth.fault_values["rate_m_per_s"]
    err = trial.observations.y - trial.truth.x[:, 0]
    t = trial.observations.t
    assert err[-1] == pytest.approx(rate * (t[-1] - t[k0]), abs=1e-4)


def test_sensor_stuck_freezes_the_reading_and_the_rod_runs_off() -> None:
    trial, twin, k0 = _pair("sensor-stuck")
    y = trial.observations.y
    assert (y[k0:] == y[k0 - 1]).all()
    assert np.abs(trial.truth.x[k0:, 0] - twin.truth.x[k0:, 0]).max() > 5e-3


def test_leakage_and_pressure_loss_weaken_the_actuator() -> None:
    trial, twin, k0 = _pair("pressure-loss")
    frac = trial.truth.fault_values["fraction"]
    assert np.abs(trial.truth.x[k0 + 50 :, 2]).max() <= frac + 0.02  # the chambers cannot exceed supply
    for kind, more in (("pressure-loss", 1.05), ("leakage", 1.0)):
        # Less flow for the same command (or more of it lost): the rod lags its command more.
        trial, twin, k0 = _pair(kind)
        track = np.abs(trial.truth.x[k0:, 0] - trial.observations.x_cmd[k0:])
        track_twin = np.abs(twin.truth.x[k0:, 0] - twin.observations.x_cmd[k0:])
        # (leakage is compensated by the loop: +1-4 % tracking error at 20-50x L; a hard fault)
        assert track.mean() > more * track_twin.mean(), (kind, track.mean(), track_twin.mean())


def test_end_stops_and_fault_effects_match_the_reference_simulation() -> None:
    sc = load_scenario("addsafe-runaway")
    n, h, n_sub = 600, 1e-4, 100
    eff = Effects.healthy(n, sc.plant.actuator)
    eff.u_override[100:] = 1.0  # hard-over into the stop
    eff.leak_factor[50:] = 4.0
    eff.supply[80:] = 0.6
    eff.y_hold[400:] = True
    rng = np.random.default_rng(0)
    args = (np.array([0.0, 0.0, 0.0]), n_sub, h, np.zeros(n), 2e-5 * rng.standard_normal(n), 22e-6, 200.0)
    gain, ch, p = np.full(n, 75000.0), np.full(n, -0.12), sc.plant.vector()
    out = simulate_closed_loop(*args, eff.connection, eff.mass, eff.u_offset, eff.u_override, eff.y_bias,
                               eff.jammed, gain, ch, p, eff.leak_factor, eff.supply, eff.y_hold)  # fmt: skip
    ref = simulate_reference(*args, eff.as_dict(), gain, ch, p)
    for a, b in zip(out, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13)
    assert out[0][-1, 0] == pytest.approx(0.11 * np.sin(np.radians(25.0)))


# --- disturbances the detector does not know ---------------------------------------------


def test_gust_changes_the_hinge_moment_but_not_the_measured_alpha() -> None:
    sc = load_scenario("addsafe-nominal")
    calm = replace(sc, turbulence=replace(sc.turbulence, kind="none"))
    gusty, still = simulate(sc, run=0, seed=4), simulate(calm, run=0, seed=4)
    np.testing.assert_array_equal(gusty.observations.alpha, still.observations.alpha)
    assert np.std(gusty.truth.alpha - still.truth.alpha) > np.radians(0.05)
    assert np.abs(gusty.truth.aero_force - still.truth.aero_force).max() > 50.0  # newtons
    # The measured alpha's mean is the aircraft's, whatever the gust.
    assert np.mean(gusty.observations.alpha) == pytest.approx(np.mean(still.observations.alpha))


def test_roll_rate_follows_the_manoeuvre_and_is_measured_with_noise() -> None:
    trial = simulate(load_scenario("addsafe-nominal"), run=0, seed=4)
    p = trial.truth.p
    delta_cmd = np.arcsin(trial.observations.x_cmd / 0.11)
    assert np.std(p) > np.radians(0.5)
    assert np.corrcoef(p[50:], delta_cmd[:-50])[0, 1] > 0.5  # lags the command by ~tau
    assert 0 < np.std(trial.observations.p - p) < np.radians(0.2)


def test_envelope_draws_distinct_points_deterministically() -> None:
    sc = load_scenario("addsafe-envelope")
    a = [simulate(sc, run=r, seed=9).parameters for r in range(6)]
    b = [simulate(sc, run=r, seed=9).parameters for r in range(6)]
    assert a == b
    qbars = [x["qbar_pa"] for x in a]
    assert len(set(qbars)) == 6 and min(qbars) > 3e3 and max(qbars) < 4e4
    assert len({x["alpha_rad"] for x in a}) == 6


def test_flight_grid_cycles_through_its_points(scenario_file) -> None:
    grid = {"altitude_ft": [10000.0, 39000.0], "mach": [0.5, 0.7]}
    path = scenario_file(
        base="addsafe-nominal", changes={"flight": {"grid": grid}}, drop=["flight.rho_kg_m3", "flight.v_mps"]
    )
    sc = load_scenario(path)
    rng = np.random.default_rng(0)
    points = [sc.envelope.point(sc.flight, r, rng) for r in range(8)]
    assert len({(round(p.rho, 4), round(p.V, 2)) for p in points}) == 4
    assert points[0] == points[4]  # run i takes point i mod 4


@pytest.mark.parametrize(
    ("fault", "key", "fragment"),
    [
        ({"kind": "oscillation", "amplitude": 0.1, "frequency_hz": 40.0}, "fault.frequency_hz", "quarter"),
        ({"kind": "oscillation", "amplitude": 1.5, "frequency_hz": 4.0}, "fault.amplitude", "out of range"),
        (
            {"kind": "oscillation", "amplitude": 0.1, "frequency_hz": 4.0, "mode": "gas"},
            "fault.mode",
            "liquid",
        ),
        ({"kind": "runaway", "target": 2}, "fault.target", "-1, 1, random"),
        ({"kind": "pressure-loss", "fraction": 1.5}, "fault.fraction", "out of range"),
        ({"kind": "pressure-loss"}, "fault.fraction", "missing"),
        ({"kind": "sensor-bias", "bias_mm": 1.0}, "fault.bias_m", "missing"),
        (
            {"kind": "leakage", "factor": {"dist": "uniform", "low": -1.0, "high": 3.0}},
            "fault.factor",
            "below",
        ),
        ({"kind": "sensor-drift", "rate_m_per_s": 1e-3, "colour": "red"}, "fault.colour", "unknown"),
    ],
)
def test_each_kind_validates_its_keys(scenario_file, fault, key, fragment) -> None:
    path = scenario_file(changes={"fault": {**fault, "time_s": 10.0}}, replace_tables=["fault"])
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert key in msg and fragment in msg and "\n" not in msg, msg
