"""Run i is the same whatever else is computed, in whatever order or process."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

from fddbench import draw, load_scenario, simulate
from fddbench.sim.scenario import run_seed_sequence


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
