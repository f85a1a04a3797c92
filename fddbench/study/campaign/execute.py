"""Executing one work unit: simulate a trial once, score it against every contender.

One task is one (scenario, run): the trial is simulated once and scored against every contender
that still lacks a row for it, so comparisons are paired and resuming recomputes nothing. Each
contender runs in its own sandboxed process (:mod:`fddbench.detect.sandbox`) that receives only
the observations and the nominal model; this process keeps the truth.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ...defaults import DEFAULT_TIME_LIMIT_S
from ...detect.sandbox import Outcome, TrialPayload, sandbox_for, trial_payload
from ...detector import NominalModel
from ...score.scoring import score_run
from ...sim.scenario import Scenario, parse_scenario
from ...sim.simulate import simulate, simulate_batch
from .contenders import Contender


@dataclass(frozen=True)
class ScenarioRef:
    """A scenario shipped to workers by content, so any process or machine can rebuild it."""

    id: str
    text: str
    source: str
    base_dir: str
    sha256: str

    @classmethod
    def of(cls, scenario: Scenario) -> ScenarioRef:
        """Reference to a loaded scenario."""
        return cls(
            scenario.id, scenario.text, scenario.source, str(Path(scenario.source).parent), scenario.sha256
        )

    def load(self) -> Scenario:
        """The scenario (cached per process); a fault-free twin's derived from its base's text."""
        from ...sim.twins import base_of, fault_free_twin, is_twin

        if is_twin(self.id):
            return fault_free_twin(_parse_cached(self.text, self.source, self.base_dir, base_of(self.id)))
        return _parse_cached(self.text, self.source, self.base_dir, self.id)


@lru_cache(maxsize=32)
def _parse_cached(text: str, source: str, base_dir: str, sid: str) -> Scenario:
    from dataclasses import replace

    from ...sim.overrides import apply_overrides, split_ref

    _, overrides = split_ref(sid)  # ID[key=value,...]: the base file's text, keys set
    data = apply_overrides(tomllib.loads(text), overrides, source)
    sc = parse_scenario(
        data, source, Path(base_dir), text, default_id=Path(source).stem if overrides else sid
    )
    return replace(sc, id=sid) if overrides else sc


@dataclass(frozen=True)
class RecordingRef:
    """A recording replayed by a task: read (and its hash checked) by whichever process runs it."""

    path: str
    sha256: str
    index: int

    def load(self) -> Any:
        """The recording, checked against the hash the campaign started with."""
        from ...sim.recording import read_recording

        rec = read_recording(self.path, self.index)
        if rec.sha256 != self.sha256:
            raise RuntimeError(f"{self.path} changed since the campaign started (its hash differs)")
        return rec


@dataclass(frozen=True)
class Task:
    """One (scenario, run) and the contenders to score on it."""

    scenario: ScenarioRef
    run: int
    seed: int
    contenders: tuple[Contender, ...]
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    keep_indicator: bool = False
    merge_gap_s: float | None = None
    post_window_s: float | None = None
    #: A recording replayed instead of a simulated run (``scenario`` is then its nominal model).
    recording: RecordingRef | None = None
    #: The rows' scenario column when it is not ``scenario.id`` (a recording's own label).
    label: str | None = None


def execute_task(task: Task) -> list[dict[str, Any]]:
    """Simulate the task's trial once and score every contender on it; failures become rows.

    Each contender runs in its own sandboxed process (:mod:`fddbench.detect.sandbox`) that
    receives only the observations and the nominal model; this process keeps the truth.
    """
    return execute_tasks((task,))[0]


def execute_tasks(tasks: Sequence[Task]) -> list[list[dict[str, Any]]]:
    """:func:`execute_task` of each task; their simulated runs are integrated in lockstep.

    The batch's trials are the ones each run alone gives, bit for bit
    (:func:`fddbench.sim.simulate.simulate_batch`), and a run whose simulation fails has its
    error as its own rows only.

    Parameters
    ----------
    tasks : sequence of Task
        A work unit: up to :data:`~fddbench.defaults.LOCKSTEP_LANES` tasks.

    Returns
    -------
    list of list of dict
        The rows of each task, in the order of ``tasks``.
    """
    return next(execute_pipeline([tasks]))


def execute_pipeline(units: Iterable[Sequence[Task]]) -> Iterator[list[list[dict[str, Any]]]]:
    """:func:`execute_tasks` of each work unit, in order, the next unit simulated while the
    detectors' children work on this one's trials (so that both a core's worth of plant and
    the children's filters run at once, even at ``--jobs 1``).

    Parameters
    ----------
    units : iterable of sequences of Task
        Work units, each of up to :data:`~fddbench.defaults.LOCKSTEP_LANES` tasks.

    Yields
    ------
    list of list of dict
        Each unit's rows, per task.
    """
    sent = None
    for unit in units:
        trials = _simulate_unit(unit)
        if sent is not None:
            yield _collect_unit(sent)
        sent = _send_unit(unit, trials)
    if sent is not None:
        yield _collect_unit(sent)


def _simulate_unit(tasks: Sequence[Task]) -> list[Any]:
    """Each task's trial (or the exception that stopped it), the simulated ones in lockstep."""
    trials: list[Any] = [None] * len(tasks)
    simulated: list[int] = []
    for i, task in enumerate(tasks):
        if task.recording is not None:
            trials[i] = _simulate_task(task)
        else:
            simulated.append(i)
    if simulated:
        try:
            items = [(tasks[i].scenario.load(), tasks[i].run, tasks[i].seed) for i in simulated]
            batch: list[Any] = list(simulate_batch(items, lockstep=LOCKSTEP))
        except Exception:  # a scenario that does not load: find which, alone
            batch = [_simulate_task(tasks[i]) for i in simulated]
        for i, trial in zip(simulated, batch, strict=True):
            trials[i] = trial
    return trials


#: False integrates every run alone and sends every trial to its detectors alone
#: (``benchmarks/bench_campaign.py``'s comparison; the same rows).
LOCKSTEP = True


def _simulate_task(task: Task) -> Any:
    """The task's Trial (simulated, or its recording), or the exception that stopped it."""
    try:
        if task.recording is not None:
            return task.recording.load()
        return simulate(task.scenario.load(), run=task.run, seed=task.seed)
    except Exception as exc:  # a broken scenario or plant must not stop the campaign
        return exc


@dataclass
class _Scoring:
    """One task's trial on its way through the sandboxes: what its rows need."""

    task: Task
    trial: Any
    base: dict[str, Any]
    merge_gap: float
    window: float
    payload: TrialPayload = TrialPayload((), 0)
    rows: list[dict[str, Any]] = field(default_factory=list)
    #: A recording without a truth file: no estimation error to score.
    truthless: bool = False


def _send_unit(tasks: Sequence[Task], trials: Sequence[Any]) -> tuple[list[list[Any]], list[_Scoring]]:
    """Send every contender of each task its trial (or note its simulation error); see
    :func:`_collect_unit`, which gives the rows.

    Every trial goes to every sandbox before any is waited for: a run's contenders work side
    by side, and each child has the unit's next trial queued when it answers one (no round trip
    to this process in between); a detector that batches gets the unit's trials as one batch.
    """
    jobs: list[list[Any]] = []  # [scoring, contender, sandbox, early outcome]
    done: list[_Scoring] = []
    failed: set[int] = set()  # sandboxes that hold no queued trial of this unit's any more
    batches: dict[int, tuple[Any, list[int]]] = {}  # per batching sandbox: its jobs
    for task, trial in zip(tasks, trials, strict=True):
        s = _start_scoring(task, trial)
        done.append(s)
        if s.rows:  # the simulation failed: one error row per contender
            continue
        for c in task.contenders:
            box = sandbox_for(c.ref)
            if _batches(box):  # the unit's trials go to it together, below
                batches.setdefault(id(box), (box, []))[1].append(len(jobs))
                jobs.append([s, c, box, None])
                continue
            queue = id(box) not in failed and box.can_queue(s.payload.nbytes)
            early = box.submit(s.payload, scoring_only=True) if queue else _DEFERRED
            if early is not None:  # deferred, or its send failed: nothing more goes there now
                failed.add(id(box))
            jobs.append([s, c, box, early])
    for box, members in batches.values():
        sent = box.submit_batch([jobs[i][0].payload for i in members], scoring_only=True)
        for i, early in zip(members, sent, strict=True):
            jobs[i][3] = early
    return jobs, done


def _collect_unit(sent: tuple[list[list[Any]], list[_Scoring]]) -> list[list[dict[str, Any]]]:
    """The rows of a unit sent by :func:`_send_unit`, its outcomes collected in the order sent.

    A trial queued in a child that died or was killed on the one before is sent again, to a
    new child; one whose batch died or ran out of time as a whole is run again alone.
    """
    jobs, done = sent
    for s, c, box, early in jobs:
        # Deferred, not delivered (its send failed: "crashed"), or queued in a child that died
        # or was killed since: this trial never ran, so it is sent now, to a new child. The
        # box then holds no other trial of this unit, so the replies stay in order.
        unsent = early is not None and early.status == "crashed"  # _DEFERRED included
        if unsent or (early is None and not box.pending):
            early = box.submit(s.payload, scoring_only=True)
        n, limit = s.trial.observations.n_samples, s.task.time_limit_s
        outcome = early or box.collect(n, limit)
        if outcome.retry:  # its batch died or ran out of time as a whole: this trial alone
            outcome = box.submit(s.payload, scoring_only=True) or box.collect(n, limit)
        s.rows.append(_row(s, c, box, outcome))
    return [s.rows for s in done]


def _batches(box: Any) -> bool:
    """Whether the sandbox's detector runs batches (``Detector.batches``); False if it cannot
    start (its submit then gives the error), or with :data:`LOCKSTEP` off."""
    if not LOCKSTEP:
        return False
    try:
        return bool(box.start().get("batches"))
    except Exception:
        return False


#: A job not sent yet: it could not be queued in its sandbox (see Sandbox.can_queue), or an
#: earlier send there failed.
_DEFERRED = Outcome("crashed", None, "not sent yet", 0.0)


def _start_scoring(task: Task, trial: Any) -> _Scoring:
    """The task's scoring context with its trial's payload, or with its error rows."""
    scenario = task.scenario.load()
    base = {"scenario": scenario.id, "run": task.run, "seed": task.seed, "fault_kind": scenario.fault.kind}
    truthless = False
    if task.recording is not None:
        base.update(_recording_ids(task))
        if not isinstance(trial, Exception):
            base["fault_kind"] = trial.fault_kind
            truthless = trial.truth_x is None
            trial = trial.trial()
    merge_gap = scenario.scoring.merge_gap_s if task.merge_gap_s is None else task.merge_gap_s
    window = scenario.scoring.post_window_s if task.post_window_s is None else task.post_window_s
    s = _Scoring(task, trial, base, merge_gap, window, truthless=truthless)
    try:
        if isinstance(trial, Exception):
            raise trial
        model = NominalModel.from_scenario(scenario, trial.observations)
        s.payload = trial_payload(trial.observations, model)
    except Exception as exc:  # a broken scenario or plant must not stop the campaign
        what = "recording" if task.recording is not None else "simulation"
        message = f"{what} failed: {type(exc).__name__}: {exc}"
        s.rows = [{**base, **_ids(c), "status": "error", "message": message} for c in task.contenders]
    return s


def _row(s: _Scoring, c: Contender, box: Any, outcome: Any) -> dict[str, Any]:
    """The result row of contender ``c`` on the trial of ``s``."""
    trial = s.trial
    row = {**s.base, **trial.parameters, **_ids(c)}
    row["status"], row["message"] = outcome.status, outcome.message
    out = outcome.output
    if out is None or len(out.alarm) < 2:
        # Unscored: its pre-fault flight time is still the exposure of the false alarm it
        # counts as (fddbench.score.summary.failure_counts).
        obs = trial.observations
        row["pre_fault_s"] = (
            obs.n_samples * obs.sample_period_s if trial.fault_time is None else trial.fault_time
        )
    if outcome.status in ("ok", "diverged") and out is not None:
        epsilon = float((box.info or {}).get("params", {}).get("epsilon", 0.02))
        n = len(out.alarm)
        scored = trial if n == trial.observations.n_samples else trial.head(n)
        if outcome.status == "diverged":
            row["diverged_at_s"] = n * trial.observations.sample_period_s
        if s.truthless:  # a recording with no truth: its estimate cannot be scored
            out = dataclasses.replace(out, estimate=None, variance=None)
        if n >= 2:  # a sample period needs two samples
            row.update(score_run(scored, out, outcome.seconds, epsilon, s.merge_gap, s.window))
            row["step_s_median"], row["step_s_p999"] = outcome.step_s
        bound = out.traces.get("estimate_at_bound")
        if bound is not None and n >= 2:
            row["estimate_at_bound_share"] = float(np.count_nonzero(bound)) / n
        if s.task.keep_indicator:
            # Not a CSV column: threshold calibration re-scores runs from the raw indicator.
            row["_indicator"] = outcome.output.indicator.astype(float)
            row["_sample_period_s"] = trial.observations.sample_period_s
            # ... and its isolation at the new detection time from the labels (or the class).
            row["_isolation"] = (out.fault_labels, out.fault_class)
    return row


def _ids(c: Contender) -> dict[str, Any]:
    return {"contender": c.name, "detector": c.detector, "tuning": c.tuning_name}


def _recording_ids(task: Task) -> dict[str, Any]:
    """A replayed recording's row identifiers: its own scenario label, run and seed."""
    return {"scenario": task.label or task.scenario.id, "run": task.run, "seed": task.seed}


def _crashed_rows(task: Task, message: str) -> list[dict[str, Any]]:
    base = {"scenario": task.label or task.scenario.id, "run": task.run, "seed": task.seed}
    return [{**base, **_ids(c), "status": "crashed", "message": message} for c in task.contenders]
