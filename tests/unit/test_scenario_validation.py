"""Every scenario validation error is one line naming file, key and what is allowed."""

from __future__ import annotations

import pytest

from fddbench import load_scenario
from fddbench.errors import ScenarioError
from fddbench.sim.scenario import builtin_scenarios


@pytest.mark.parametrize("sid", sorted(builtin_scenarios()))
def test_builtin_scenarios_load(sid: str) -> None:
    sc = load_scenario(sid)
    assert sc.id == sid and sc.description


CASES = [
    # (changes, drop, key in message, fragment of the message)
    ({"sensor": {"position_noise_mm": 1e-5}}, [], "sensor.position_noise_mm", "unknown key"),
    ({"colour": "red"}, [], "colour", "unknown key"),
    ({"scoring": {"merge_gap_s": -1.0}}, [], "scoring.merge_gap_s", "out of range"),
    ({"scoring": {"post_window_s": 0.0}}, [], "scoring.post_window_s", "out of range"),
    ({"scoring": {"gap": 1.0}}, [], "scoring.gap", "unknown key"),
    ({"sensor": {"position_noise_m": "small"}}, [], "sensor.position_noise_m", "expected a number"),
    (
        {"sensor": {"quantisation_bits": 12.5}},
        [],
        "sensor.quantisation_bits",
        "expected an integer",
    ),
    ({"sensor": {"position_noise_m": -1e-6}}, [], "sensor.position_noise_m", "out of range"),
    ({"sensor": {"qbar_noise_pa": -1.0}}, [], "sensor.qbar_noise_pa", "out of range"),
    ({"fault": {"time_s": 25.0}}, [], "fault.time_s", "outside the run"),
    (
        {"fault": {"time_s": {"dist": "uniform", "low": 15.0, "high": 21.0}}},
        [],
        "fault.time_s",
        "outside the run",
    ),
    ({"fault": {"time_s": -1.0}}, [], "fault.time_s", "out of range"),
    ({"fault": {"kind": "meteor"}}, [], "fault.kind", "unknown value"),
    ({"sample_rate_hz": 300.0}, [], "sample_rate_hz", "not a whole multiple"),
    ({"integrator_dt_s": 1e-3}, [], "integrator_dt_s", "stability limit"),
    ({"command": {"kind": "wiggle"}}, [], "command.kind", "unknown value"),
    ({"command": {"amplitudes_m": [0.03, 0.03, 0.0, 0.0]}}, [], "command", "beyond the rod stroke"),
    ({"uncertainty": {"gravity": 1.0}}, [], "uncertainty.gravity", "unknown uncertain parameter"),
    ({"uncertainty": {"E": {"dist": "normal", "mean": 1.0}}}, [], "uncertainty.E.std", "missing"),
    (
        {"uncertainty": {"E": {"dist": "gamma", "k": 1.0}}},
        [],
        "uncertainty.E.dist",
        "unknown value",
    ),
    ({}, ["description"], "description", "missing required key"),
    ({"turbulence": {"kind": "dryden-ish"}}, [], "turbulence.kind", "unknown value"),
]


@pytest.mark.parametrize(("changes", "drop", "key", "fragment"), CASES)
def test_validation_errors(scenario_file, changes, drop, key, fragment) -> None:
    path = scenario_file(changes=changes, drop=drop)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert f": {key}:" in msg, msg
    assert fragment in msg, msg


def test_unknown_key_lists_allowed_keys(scenario_file) -> None:
    with pytest.raises(ScenarioError, match=r"allowed: .*position_noise_m"):
        load_scenario(scenario_file(changes={"sensor": {"position_noise_mm": 1e-5}}))


def test_invalid_toml(tmp_path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("duration_s = = 3\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(path)


def test_unknown_id_lists_builtins() -> None:
    with pytest.raises(ScenarioError, match="addsafe-nominal"):
        load_scenario("addsafe-nope")
