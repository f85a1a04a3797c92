"""Command profiles from files, the FCC compensation offset, and the nominal model's functions."""

from __future__ import annotations

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.detector import NominalModel
from fddbench.estimation.reference import jacobian_reference
from fddbench.plant.actuator import rhs_reference


def test_csv_profile_is_interpolated(scenario_file, tmp_path) -> None:
    (tmp_path / "cmd.csv").write_text("t_s,x_cmd_m\n0,0\n5,0.01\n20,-0.005\n")
    path = scenario_file(
        changes={"command": {"kind": "csv", "path": "cmd.csv"}, "fault": {"kind": "none"}},
        drop=["command.amplitudes_m", "command.frequencies_hz", "command.ramp_s", "fault.time_s"],
    )
    trial = simulate(load_scenario(path), run=0, seed=0)
    t, x_cmd = trial.observations.t, trial.observations.x_cmd
    np.testing.assert_allclose(x_cmd, np.interp(t, [0, 5, 20], [0, 0.01, -0.005]))
    assert abs(trial.truth.x[500, 0] - 0.01) < 1e-3


def test_compensation_offset_follows_the_fault(scenario_file) -> None:
    sc = load_scenario(
        scenario_file(changes={"fcc": {"compensation_offset_m": 0.004, "compensation_delay_s": 0.5}})
    )
    base = load_scenario("addsafe-disconnection")
    a, b = simulate(sc, run=1, seed=2), simulate(base, run=1, seed=2)
    d = a.observations.x_cmd - b.observations.x_cmd
    t = a.observations.t
    assert np.all(d[t < 10.5 - 1e-9] == 0) and np.allclose(d[t >= 10.5], 0.004)


def test_nominal_model_functions_match_the_references() -> None:
    sc = load_scenario("addsafe-disconnection")
    trial = simulate(sc, run=0, seed=0)
    model = NominalModel.from_scenario(sc, trial.observations)
    x = np.array([0.01, 0.02, 0.1, 0.9])
    args = (0.3, sc.plant.actuator.M, model.gain[5], model.ch_const[5], model.vector)
    np.testing.assert_allclose(model.f(x, 0.3, 5), rhs_reference(x, *args), rtol=1e-12)
    np.testing.assert_allclose(
        model.jacobian(x, 0.3, 5), jacobian_reference(x, *args), rtol=1e-12, atol=1e-12
    )
    assert model.h(x) == 0.01
    # The model sees the measured flight data, not the run's true parameters.
    assert not np.allclose(model.gain, model.gain[0])
