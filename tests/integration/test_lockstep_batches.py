"""Detectors that run batches: the built-in filters in lockstep, and batch failures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.score.results import RUN_COLUMNS, VOLATILE_COLUMNS
from fddbench.sim.faults import FAULTS
from fddbench.study.campaign import Contender, executors, run_campaign

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "batching_detectors.py"


def _cases(ids: list[str], runs: range) -> tuple[list, list]:
    obs, models = [], []
    for sid in ids:
        sc = load_scenario(sid)
        for r in runs:
            trial = simulate(sc, run=r, seed=8)
            obs.append(trial.observations)
            models.append(NominalModel.from_scenario(sc, trial.observations))
    return obs, models


@pytest.mark.parametrize("detector", ["ekf", "aekf"])
def test_filters_in_lockstep_are_the_filters_alone_for_every_fault_kind(detector: str) -> None:
    # Mixed in one call: every fault kind, the nominal runs, the flight envelope, a shorter
    # run; more than one batch of 8.
    ids = [f"addsafe-{k}" for k in sorted(set(FAULTS) - {"none"})]
    ids += ["addsafe-nominal", "addsafe-envelope", "addsafe-nominal[duration_s=11.5]"]
    obs, models = _cases(ids, range(1))
    obs.insert(4, obs[0])  # the same trial twice in one batch
    models.insert(4, models[0])
    det = make_detector(detector)
    batched = det.run_batch(obs, models)
    assert len(batched) == len(obs) > 8
    for o, m, got in zip(obs, models, batched, strict=True):
        want = det.run(o, m).arrays()
        assert got.arrays().keys() == want.keys()
        for key, value in got.arrays().items():
            assert np.array_equal(value, want[key], equal_nan=True), (detector, key)
        assert got.threshold == det.run(o, m).threshold


def _rows(frame: pd.DataFrame) -> pd.DataFrame:
    keep = [c for c in RUN_COLUMNS if c not in VOLATILE_COLUMNS]
    return frame[keep].sort_values(["scenario", "contender", "run"]).reset_index(drop=True)


def test_a_campaign_in_lockstep_batches_gives_the_rows_of_one_trial_at_a_time(monkeypatch) -> None:
    scenarios = ["addsafe-disconnection-matched", "addsafe-sensor-bias"]
    batched = run_campaign(["ekf", "aekf"], scenarios=scenarios, runs=5, seed=4, jobs=2)
    units = executors._units
    monkeypatch.setattr(executors, "_units", lambda tasks, workers=1: units(tasks, workers, lanes=1))
    alone = run_campaign(["ekf", "aekf"], scenarios=scenarios, runs=5, seed=4, jobs=1)
    pd.testing.assert_frame_equal(_rows(batched.runs), _rows(alone.runs))


@pytest.mark.parametrize("kind", ["BatchRaises", "BatchDies"])
def test_a_failing_trial_in_a_batch_leaves_its_batch_mates_rows_unchanged(kind: str) -> None:
    # The runs with the largest first readings fail; the others share their batch of 8.
    sc = load_scenario("addsafe-nominal")
    y0 = [simulate(sc, run=r, seed=1).observations.y[0] for r in range(8)]
    cut = float(np.quantile(y0, 0.7))
    bad = {r for r, v in enumerate(y0) if v > cut}
    failing = Contender(f"{FIXTURES}:{kind}", overrides=(("y0_above", repr(cut)),), label="plugin")
    clean = Contender(f"{FIXTURES}:{kind}", label="plugin")
    res = run_campaign([failing, "ekf"], scenarios=["addsafe-nominal"], runs=8, seed=1, jobs=1)
    ref = run_campaign([clean, "ekf"], scenarios=["addsafe-nominal"], runs=8, seed=1, jobs=1)
    status = res.runs[res.runs["contender"] == "plugin"].set_index("run")["status"]
    assert 0 < len(bad) < 8 and {r: s for r, s in status.items() if s != "ok"} == dict.fromkeys(
        bad, "error" if kind == "BatchRaises" else "crashed"
    )
    if kind == "BatchRaises":
        assert "boom" in res.runs.loc[res.runs["status"] == "error", "message"].iloc[0]
    good = ~(res.runs["run"].isin(bad) & (res.runs["contender"] == "plugin"))
    drop = ["tuning"]  # the failing contender's overrides name it differently
    pd.testing.assert_frame_equal(
        _rows(res.runs[good]).drop(columns=drop), _rows(ref.runs[good.to_numpy()]).drop(columns=drop)
    )


def test_run_batch_with_a_wrong_count_is_run_one_trial_at_a_time() -> None:
    spec = f"{FIXTURES}:BatchMiscounts"
    res = run_campaign([spec], scenarios=["addsafe-nominal"], runs=6, seed=1, jobs=1)
    assert set(res.runs["status"]) == {"ok"} and len(res.runs) == 6


def test_a_subclass_with_its_own_run_gets_no_batches() -> None:
    from fddbench.detector import runs_batches

    from ..fixtures.gaming_detectors import FailsInsteadOfAlarmingEarly

    assert runs_batches(type(make_detector("ekf"))) and runs_batches(type(make_detector("aekf")))
    assert not runs_batches(FailsInsteadOfAlarmingEarly)  # its run would be bypassed
