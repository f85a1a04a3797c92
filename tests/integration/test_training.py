"""Detectors that learn: the fit in the sandbox, the training runs, resume and workers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import fddbench
from fddbench.detect.sandbox.confine import FULL, isolation_level
from fddbench.detect.sandbox.supervisor import SandboxedFactory
from fddbench.detector import NominalModel
from fddbench.errors import InputError
from fddbench.study.campaign import Contender
from fddbench.study.campaign.training import TRAIN_FIRST_RUN, fit_contenders

FIXTURE = str(Path(__file__).resolve().parents[1] / "fixtures" / "learning_detector.py")
LEVEL = f"{FIXTURE}:TrainedLevel"


def _training_runs(manifest: dict) -> set[int]:
    t = manifest["training"]
    return set(range(t["first_run"], t["first_run"] + t["runs"]))


def test_training_runs_are_disjoint_from_evaluation_and_calibration(tmp_path: Path) -> None:
    ev = fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=3, seed=4, jobs=1, train_runs=4,
                               out=tmp_path / "ev")  # fmt: skip
    cal = fddbench.run_campaign([LEVEL], ["addsafe-runaway:fault-free"], runs=5, first_run=3, seed=4, jobs=1,
                                train_runs=4, out=tmp_path / "cal")  # fmt: skip
    for res in (ev, cal):
        m = fddbench.load_results(res.out).manifest
        assert m["training"]["runs"] == 4 and m["training"]["seed"] == 4
        assert [s["id"] for s in m["training"]["scenarios"]] == ["addsafe-runaway:fault-free"]
        assert _training_runs(m).isdisjoint(set(res.runs["run"].astype(int)))
        assert m["training"]["fitted"][LEVEL]["sha256"] == ev.manifest["training"]["fitted"][LEVEL]["sha256"]
    assert min(_training_runs(ev.manifest)) == TRAIN_FIRST_RUN
    with pytest.raises(InputError, match="reach the training runs"):
        fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=3, first_run=TRAIN_FIRST_RUN - 1, jobs=1)


def test_the_fit_runs_in_the_sandbox_and_every_run_gets_its_state() -> None:
    res = fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=2, seed=4, jobs=2, train_runs=3)
    assert (res.runs["status"] == "ok").all() and res.runs["detected"].all()
    sc = fddbench.load_scenario("addsafe-runaway")
    (contender,), record = fit_contenders([Contender(LEVEL)], [sc], seed=4, train_runs=3)
    assert contender.fitted is not None and record is not None
    trial = fddbench.simulate(sc, 0, 4)
    det = SandboxedFactory(contender.ref)()
    out = det.run(trial.observations, NominalModel.from_scenario(sc, trial.observations))
    uid, pid, trials = out.traces["fit"][:3]
    assert trials == 3  # one flight condition, 3 runs
    if isolation_level() == FULL:  # fitted by a child of its own uid, process 1 of its namespace
        assert uid != os.getuid() and pid == 1


def test_resume_refuses_a_changed_training_set(tmp_path: Path) -> None:
    out = tmp_path / "c"
    fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=2, seed=4, jobs=1, train_runs=3, out=out)
    again = fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=2, seed=4, jobs=1, train_runs=3, out=out,
                                  resume=True)  # fmt: skip
    assert again.computed_tasks == 0
    with pytest.raises(InputError, match="training set or fitted state"):
        fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=2, seed=4, jobs=1, train_runs=4, out=out,
                              resume=True)  # fmt: skip


def test_rows_of_a_fitted_contender_do_not_depend_on_jobs() -> None:
    a = fddbench.run_campaign(["pca-t2spe"], ["addsafe-sensor-bias"], runs=4, seed=9, jobs=1, train_runs=5)
    b = fddbench.run_campaign(["pca-t2spe"], ["addsafe-sensor-bias"], runs=4, seed=9, jobs=2, train_runs=5)
    cols = ["run", "detected", "detection_time_s", "false_alarm_episodes"]
    assert a.runs[cols].equals(b.runs[cols])
    assert a.manifest["training"]["fitted"] == {
        k: {**v, "fit_seconds": a.manifest["training"]["fitted"][k]["fit_seconds"]}
        for k, v in b.manifest["training"]["fitted"].items()
    }


def test_a_failing_fit_is_one_line_naming_the_detector() -> None:
    with pytest.raises(InputError, match="FailingFit: fit: ValueError: cannot learn from this"):
        fddbench.run_campaign([f"{FIXTURE}:FailingFit"], ["addsafe-runaway"], runs=1, jobs=1, train_runs=2)


def test_replay_fits_a_learning_detector_on_the_models_scenario(tmp_path: Path) -> None:
    logs = Path(__file__).resolve().parents[2] / "examples" / "replay" / "logs"
    res = fddbench.replay([logs], [LEVEL], out=tmp_path / "r", jobs=1, train_runs=2)
    assert (res.runs["status"] == "ok").all()
    m = fddbench.load_results(tmp_path / "r").manifest
    assert m["training"]["runs"] == 2 and min(_training_runs(m)) == TRAIN_FIRST_RUN


def test_plot_run_fits_a_learning_detector_first() -> None:
    from fddbench.study.plots.run_figures import run_detectors

    out = run_detectors("addsafe-runaway", 0, 4, [Contender(LEVEL)])
    assert out.outputs[LEVEL].alarm.any() and out.outputs[LEVEL].traces["fit"][2] == 20  # default runs


def test_calibration_refuses_a_fit_that_is_not_deterministic() -> None:
    from fddbench.study.calibration import calibrate_contenders

    random = f"{FIXTURE}:RandomFit"
    common = dict(seed=4, jobs=1, train_runs=2, keep_indicators=True)
    ev = fddbench.run_campaign([random], ["addsafe-runaway"], runs=2, **common)
    cal = fddbench.run_campaign([random], ["addsafe-runaway:fault-free"], runs=20, first_run=2, **common)
    with pytest.raises(InputError, match="different states on the same training runs"):
        calibrate_contenders([Contender(random)], ev, cal, 0.1)
    # A deterministic fit calibrates.
    ev = fddbench.run_campaign([LEVEL], ["addsafe-runaway"], runs=2, **common)
    cal = fddbench.run_campaign([LEVEL], ["addsafe-runaway:fault-free"], runs=20, first_run=2, **common)
    rows, _ = calibrate_contenders([Contender(LEVEL)], ev, cal, 0.1)
    assert len(rows) == 2
