"""Run i is the same whatever else is computed, in whatever order or process."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from fddbench import draw, load_scenario, simulate
from fddbench.sim.simulate import simulate_batch
from fddbench.sim.streams import run_seed_sequence


def _y(run: int) -> np.ndarray:
    trial = simulate("addsafe-disconnection", run=run, seed=42)
    return np.concatenate([trial.observations.y, trial.observations.alpha, trial.truth.x[:, 2]])


def test_run_seed_is_child_of_master_spawn() -> None:
    children = np.random.SeedSequence(42).spawn(6)
    for i, child in enumerate(children):
        assert run_seed_sequence(42, i).generate_state(4).tolist() == child.generate_state(4).tolist()


def test_same_run_same_result_in_any_order_and_process() -> None:
    here = {run: _y(run) for run in (4, 1, 3)}
    with ProcessPoolExecutor(max_workers=2) as pool:
        there = dict(zip((3, 1, 4), pool.map(_y, (3, 1, 4)), strict=True))
    for run, y in here.items():
        np.testing.assert_array_equal(y, there[run])
    assert not np.array_equal(here[1], here[3])


def test_different_seeds_differ_and_draws_are_stable() -> None:
    sc = load_scenario("addsafe-disconnection")
    a, b = draw(sc, 0, 1), draw(sc, 0, 2)
    assert a.parameters() != b.parameters()
    assert draw(sc, 0, 1).parameters() == a.parameters()


def _arrays(trial) -> dict:
    out = {f"obs.{k}": v for k, v in vars(trial.observations).items()}
    truth = trial.truth  # its fields as read (a deferred series computed)
    out.update({f"truth.{f.name}": getattr(truth, f.name) for f in dataclasses.fields(truth)})
    out["fault_time"], out["parameters"] = trial.fault_time, trial.parameters
    return out


@pytest.mark.parametrize(
    "scenario",
    ["addsafe-disconnection", "addsafe-nominal", "addsafe-jamming", "addsafe-runaway", "addsafe-sensor-stuck",
     "addsafe-pressure-loss", "addsafe-leakage", "addsafe-envelope"],
)  # fmt: skip
def test_runs_simulated_together_are_the_runs_alone(scenario: str) -> None:
    # Campaigns integrate a unit's runs in lockstep; each must be its own run bit for bit.
    sc = load_scenario(scenario)
    for runs in ((0, 1), (6, 3, 2)):
        for trial, run in zip(simulate_batch([(sc, r, 11) for r in runs]), runs, strict=True):
            alone = _arrays(simulate(sc, run=run, seed=11))
            for key, value in _arrays(trial).items():
                if isinstance(value, np.ndarray):
                    assert np.array_equal(value, alone[key], equal_nan=True), (scenario, run, key)
                else:
                    assert value == alone[key], (scenario, run, key)
