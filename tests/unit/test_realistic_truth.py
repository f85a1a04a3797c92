"""The realistic truth: kernel against its readable reference, and each effect's physics."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from fddbench import simulate
from fddbench.errors import ScenarioError
from fddbench.plant.realistic_reference import simulate_realistic_reference
from fddbench.sim.scenario import Scenario, load_scenario, parse_scenario
from fddbench.sim.simulate import _prepare
from tests.conftest import builtin_data

QUIET = {
    "uncertainty": {},
    "turbulence": {"kind": "none"},
    "sensor": {"position_noise_m": 0.0, "quantisation_bits": 0},
    "fault": {"kind": "none"},
}
ALL_ON = {"servo_valve": {}, "friction": {}, "lvdt": {}, "attachment": {}}


def scenario(changes: dict, base: str = "addsafe-disconnection-matched") -> Scenario:
    """``base`` with tables merged (``command`` and ``fault`` replaced whole)."""
    data = copy.deepcopy(builtin_data(base))
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict) and k not in ("command", "fault"):
            data[k].update(v)
        else:
            data[k] = v
    return parse_scenario(data, "test.toml", Path("."))


@pytest.mark.parametrize(
    "effects, fault",
    [
        ({"servo_valve": {}}, "disconnection"),
        ({"friction": {"stiction_n": 600.0}}, "jamming"),
        ({"lvdt": {}}, "sensor-stuck"),
        ({"attachment": {}}, "disconnection"),
        (ALL_ON, "disconnection"),
        (ALL_ON, "runaway"),
    ],
)
def test_kernel_matches_reference(effects: dict, fault: str) -> None:
    sc = scenario({**effects, "duration_s": 0.6, "fault": {"kind": fault, "time_s": 0.3}})
    setup = _prepare(sc, 3, 5, None)
    assert setup.realistic
    got = simulate(sc, 3, 5)
    a = setup.kernel_args
    spec = setup.spec
    effects_now = {
        "connection": a[7], "mass": a[8], "u_offset": a[9], "u_override": a[10], "y_bias": a[11],
        "jammed": a[12], "leak_factor": a[16], "supply": a[17], "y_hold": a[18],
    }  # fmt: skip
    act = spec.plant.actuator
    X, y, u, ua, H = simulate_realistic_reference(
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], effects_now, a[13], a[14], a[15], spec.truth,
        act.m_rod, act.M - act.m_rod,
    )  # fmt: skip
    np.testing.assert_allclose(got.truth.x, X, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.truth.hidden, H, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.observations.y, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.observations.u, u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.truth.u_valve, ua, rtol=0, atol=1e-9)


def test_tables_validate_and_switch_off() -> None:
    with pytest.raises(ScenarioError, match=r"servo_valve\.bandwidth_hz.*out of range"):
        scenario({"servo_valve": {"bandwidth_hz": -5.0}})
    with pytest.raises(ScenarioError, match=r"friction\.coulom: unknown key"):
        scenario({"friction": {"coulom": 5.0}})
    with pytest.raises(ScenarioError, match=r"smoothing_velocity_m_s.*> 0"):
        scenario({"friction": {"smoothing_velocity_m_s": {"dist": "uniform", "low": 0.0, "high": 1e-2}}})
    # Friction too steep near zero speed for the 0.1 ms step: refused on load, with the limit.
    with pytest.raises(ScenarioError, match=r"integrator_dt_s.*fastest truth mode"):
        scenario({"friction": {"coulomb_n": 5000.0}, "attachment": {}})
    off = scenario({"servo_valve": {"enabled": False}})
    assert not off.truth_model.realistic
    # An override switches an effect on or off like a table in the file.
    assert load_scenario("addsafe-paper[servo_valve.bandwidth_hz=40]").truth_model.realistic


def test_every_effect_off_is_the_matched_truth() -> None:
    matched = simulate(scenario({}), 1, 2)
    off = simulate(scenario({"servo_valve": {"enabled": False}, "lvdt": {"enabled": False}}), 1, 2)
    np.testing.assert_array_equal(matched.observations.y, off.observations.y)
    assert matched.truth.hidden is None


def _runaway_lag(damping: float, bandwidth_hz: float) -> float:
    run = {**QUIET, "fault": {"kind": "runaway", "time_s": 0.5}, "duration_s": 1.0}
    a = simulate(scenario(run), 0, 0)
    b = simulate(scenario({**run, "servo_valve": {"bandwidth_hz": bandwidth_hz, "damping": damping}}), 0, 0)
    t = a.observations.t
    m = (t > 0.6) & (t < 0.7)
    # During the runaway the rod moves at a steady rate: the valve's lag is the position gap
    # over the speed.
    return float(np.median((a.truth.x[m, 0] - b.truth.x[m, 0]) / a.truth.x[m, 1]))


def test_servo_valve_delays_the_response_by_about_one_over_its_bandwidth() -> None:
    w = 2 * math.pi * 60.0
    # A second-order lag delays a ramp by 2 zeta / omega: 1/omega at zeta = 0.5.
    lag = _runaway_lag(0.5, 60.0)
    assert 0.6 / w < lag < 1.4 / w, lag * w
    assert _runaway_lag(0.5, 120.0) < 0.6 * lag  # twice the bandwidth, about half the delay


def test_friction_makes_a_pressure_band_at_velocity_reversals() -> None:
    fast = {**QUIET, "command": {"kind": "multisine", "amplitudes_m": [3e-3], "frequencies_hz": [1.5]}}
    a = simulate(scenario(fast), 0, 0)
    b = simulate(scenario({**fast, "friction": {"coulomb_n": 400.0}}), 0, 0)
    v = b.truth.x[:, 1]
    moving = np.abs(v) > 20e-3  # four smoothing widths: the smooth sign is within 3 % of +-1
    stall = load_scenario("addsafe-disconnection").plant.actuator.stall_force_n
    extra = (b.truth.x[:, 2] - a.truth.x[:, 2]) * stall * np.sign(v)
    # The stiff oil column carries the friction: the chamber pressure jumps by 2 Fc at each
    # reversal (a band of +-Fc around the frictionless pressure) and the rod barely moves.
    assert 360.0 < np.median(extra[moving]) < 420.0
    assert np.abs(b.truth.x[:, 0] - a.truth.x[:, 0]).max() < 5e-6


def test_gain_error_scales_the_reading() -> None:
    g = simulate(scenario({**QUIET, "lvdt": {"gain_error": 0.01, "offset_m": 0.0, "lag_s": 0.0,
                                              "nonlinearity": 0.0}}), 0, 0)  # fmt: skip
    x, y = g.truth.x[:, 0], g.observations.y
    np.testing.assert_allclose(y, 1.01 * x, rtol=0, atol=1e-15)
    lag_only = {"gain_error": 0.0, "offset_m": 0.0, "nonlinearity": 0.0}
    lag = simulate(scenario({**QUIET, "lvdt": lag_only}), 0, 0)
    # The demodulator's lag: the reading trails the rod by about lag_s (1 ms) in its motion.
    t, x1, y1 = lag.observations.t, lag.truth.x[:, 0], lag.observations.y
    v = np.gradient(x1, t)
    m = np.abs(v) > 2e-3
    assert 0.5e-3 < np.median((x1[m] - y1[m]) / v[m]) < 1.5e-3


def test_attachment_mode_at_its_natural_frequency() -> None:
    k, damping = 1.0e7, 2.0e3
    c = simulate(scenario({**QUIET, "attachment": {"stiffness_n_m": k, "damping_n_s_m": damping},
                            "sample_rate_hz": 500.0}), 0, 0)  # fmt: skip
    stretch = c.truth.hidden[:, 2] - c.truth.x[:, 0]
    stretch = (stretch - np.convolve(stretch, np.ones(51) / 51, "same"))[100:-100]
    f = np.fft.rfftfreq(stretch.size, 1 / 500.0)
    power = np.abs(np.fft.rfft(stretch * np.hanning(stretch.size)))
    peak = f[f > 5][np.argmax(power[f > 5])]
    surface_mass = 421.0 - 8.0
    assert abs(peak - math.sqrt(k / surface_mass) / (2 * math.pi)) < 1.5


def test_disconnection_with_compliance_drops_the_load() -> None:
    fault = {"kind": "disconnection", "time_s": 10.0}
    e = simulate(scenario({**QUIET, "attachment": {}, "fault": fault}), 0, 0)
    t, x3 = e.observations.t, e.truth.x[:, 2]
    before, after = np.abs(x3[(t > 8) & (t < 10)]).mean(), np.abs(x3[t > 11]).mean()
    assert after < 0.15 * before
    assert np.all(e.truth.aero_force[t >= 10.0] == 0.0)


def test_faults_compose_with_the_new_states() -> None:
    from fddbench.plant.realistic_reference import lvdt_reading

    onset = {"time_s": 1.0}
    # A jam locks the rod; the surface still swings on its spring, loaded by the hinge moment.
    jam = simulate(scenario({**ALL_ON, "duration_s": 3.0, "fault": {"kind": "jamming", **onset}}), 0, 0)
    after = jam.observations.t > 1.05
    assert np.ptp(jam.truth.x[after, 0]) == 0.0
    assert np.ptp(jam.truth.hidden[after, 2]) > 1e-6
    # A runaway drives the valve's input: the spool follows it through its dynamics.
    run = simulate(scenario({**ALL_ON, "duration_s": 2.0, "fault": {"kind": "runaway", **onset}}), 0, 0)
    t, spool, u_valve = run.observations.t, run.truth.hidden[:, 0], run.truth.u_valve
    assert np.max(np.abs(spool[t > 1.5] - u_valve[t > 1.5])) < 0.02
    assert np.max(np.abs(spool - run.observations.u)[t > 1.5]) > 0.1  # not the computer's command
    # A sensor bias adds to the LVDT's own errors.
    bias = 2e-4
    fault = {"kind": "sensor-bias", "bias_m": bias, **onset}
    sb = simulate(scenario({**QUIET, **ALL_ON, "duration_s": 2.0, "fault": fault}), 0, 0)
    spec = sb.truth.dynamics
    stroke = load_scenario("addsafe-disconnection").plant.actuator.stroke_m
    reading = np.array([lvdt_reading(z, spec, stroke) for z in sb.truth.hidden[:, 4]])
    extra = sb.observations.y - reading
    np.testing.assert_allclose(extra[sb.observations.t >= 1.0], bias, atol=1e-15)
    np.testing.assert_allclose(extra[sb.observations.t < 1.0], 0.0, atol=1e-15)
