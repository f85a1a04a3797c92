"""Monte Carlo campaigns: runs x contenders x scenarios on serial, process or Dask executors.

One task is one (scenario, run): the trial is simulated once and scored against every contender
that still lacks a row for it, so comparisons are paired and resuming recomputes nothing.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import subprocess
import sys
import tomllib
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import aot
from ..defaults import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED, DEFAULT_TIME_LIMIT_S
from ..detect.sandbox import (
    DetectorRef,
    Outcome,
    TrialPayload,
    describe,
    sandbox_for,
    trial_payload,
    watch_parent,
)
from ..detector import NominalModel
from ..errors import InputError
from ..score.results import (
    RUN_COLUMNS,
    SCHEMA_VERSION,
    RowWriter,
    iter_records,
    parse_record,
    read_runs_frame,
    rows_to_csv,
    sort_rows_file,
    write_csv_atomic,
    write_json_atomic,
)
from ..score.scoring import score_run
from ..sim.scenario import Scenario, load_scenario, parse_scenario
from ..sim.simulate import simulate, simulate_pair
from ..sim.tables import read_text_file

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Contender:
    """A detector with a tuning and overrides, under a label used in the result rows."""

    detector: str
    tuning: str | None = None
    overrides: tuple[tuple[str, str], ...] = ()
    label: str = ""

    @property
    def name(self) -> str:
        """The label, or ``detector[=tuning][,key=value...]``."""
        return self.label or self.spec(self.detector)

    def spec(self, head: str) -> str:
        """``head[=tuning][,key=value...]``: this contender's tuning and overrides after ``head``."""
        s = head
        if self.tuning and self.tuning != "default":
            s += f"={self.tuning}"
        if self.overrides:
            s += "," + ",".join(f"{k}={v}" for k, v in self.overrides)
        return s

    @property
    def tuning_name(self) -> str:
        """Tuning label for the rows."""
        return self.tuning or "default"

    @property
    def ref(self) -> DetectorRef:
        """What a sandbox builds for this contender."""
        return DetectorRef(self.detector, self.tuning, self.overrides)

    def describe(self) -> dict[str, Any]:
        """Parameters, tuning source and code identity, reported by the contender's sandbox.

        Raises
        ------
        SandboxError
            (an InputError) when the detector cannot be built.
        """
        return describe(self.ref)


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
        """The scenario (cached per process)."""
        return _parse_cached(self.text, self.source, self.base_dir, self.id)


@lru_cache(maxsize=32)
def _parse_cached(text: str, source: str, base_dir: str, sid: str) -> Scenario:
    return parse_scenario(tomllib.loads(text), source, Path(base_dir), text, default_id=sid)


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


def execute_task(task: Task) -> list[dict[str, Any]]:
    """Simulate the task's trial once and score every contender on it; failures become rows.

    Each contender runs in its own sandboxed process (:mod:`fddbench.detect.sandbox`) that
    receives only the observations and the nominal model; this process keeps the truth.
    """
    return execute_tasks((task,))[0]


def execute_tasks(tasks: Sequence[Task]) -> list[list[dict[str, Any]]]:
    """:func:`execute_task` of each task; two runs of one scenario share one plant integration.

    The pair's trials are the ones each run alone gives, bit for bit
    (:func:`fddbench.sim.simulate.simulate_pair`); if the pair fails, each run is simulated
    alone, so that a failing run's error is its own rows only.

    Parameters
    ----------
    tasks : sequence of Task
        One task, or two (paired when they share scenario and seed).

    Returns
    -------
    list of list of dict
        The rows of each task, in the order of ``tasks``.
    """
    trials: list[Any] = []
    if len(tasks) == 2 and _pairable(tasks[0], tasks[1]):
        try:
            scenario = tasks[0].scenario.load()
            trials = list(simulate_pair(scenario, (tasks[0].run, tasks[1].run), tasks[0].seed))
        except Exception:  # one of them is broken: find which, alone
            trials = []
    if not trials:
        trials = [_simulate_task(t) for t in tasks]
    return _score_tasks(tasks, trials)


def _pairable(a: Task, b: Task) -> bool:
    return a.scenario == b.scenario and a.seed == b.seed


def _simulate_task(task: Task) -> Any:
    """The task's Trial, or the exception that stopped its simulation."""
    try:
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


def _score_tasks(tasks: Sequence[Task], trials: Sequence[Any]) -> list[list[dict[str, Any]]]:
    """Score every contender of each task on its simulated trial (or its simulation error).

    Every trial goes to every sandbox before any is waited for: a run's contenders work side
    by side, and each child has the unit's next trial queued when it answers one (no round trip
    to this process in between). The outcomes are then collected in the order sent. A trial
    queued in a child that died or was killed on the one before is sent again, to a new child.
    """
    jobs: list[tuple[_Scoring, Contender, Any, Any]] = []
    done: list[_Scoring] = []
    failed: set[int] = set()  # sandboxes that hold no queued trial of this unit's any more
    for task, trial in zip(tasks, trials, strict=True):
        s = _start_scoring(task, trial)
        done.append(s)
        if s.rows:  # the simulation failed: one error row per contender
            continue
        for c in task.contenders:
            box = sandbox_for(c.ref)
            queue = id(box) not in failed and box.can_queue(s.payload.nbytes)
            early = box.submit(s.payload, scoring_only=True) if queue else _DEFERRED
            if early is not None:  # deferred, or its send failed: nothing more goes there now
                failed.add(id(box))
            jobs.append((s, c, box, early))
    for s, c, box, early in jobs:
        # Deferred, not delivered (its send failed: "crashed"), or queued in a child that died
        # or was killed since: this trial never ran, so it is sent now, to a new child. The
        # box then holds no other trial of this unit, so the replies stay in order.
        unsent = early is not None and early.status == "crashed"  # _DEFERRED included
        if unsent or (early is None and not box.pending):
            early = box.submit(s.payload, scoring_only=True)
        outcome = early or box.collect(s.trial.observations.n_samples, s.task.time_limit_s)
        s.rows.append(_row(s, c, box, outcome))
    return [s.rows for s in done]


#: A job not sent yet: it could not be queued in its sandbox (see Sandbox.can_queue), or an
#: earlier send there failed.
_DEFERRED = Outcome("crashed", None, "not sent yet", 0.0)


def _start_scoring(task: Task, trial: Any) -> _Scoring:
    """The task's scoring context with its trial's payload, or with its error rows."""
    scenario = task.scenario.load()
    base = {"scenario": scenario.id, "run": task.run, "seed": task.seed, "fault_kind": scenario.fault.kind}
    merge_gap = scenario.scoring.merge_gap_s if task.merge_gap_s is None else task.merge_gap_s
    window = scenario.scoring.post_window_s if task.post_window_s is None else task.post_window_s
    s = _Scoring(task, trial, base, merge_gap, window)
    try:
        if isinstance(trial, Exception):
            raise trial
        model = NominalModel.from_scenario(scenario, trial.observations)
        s.payload = trial_payload(trial.observations, model)
    except Exception as exc:  # a broken scenario or plant must not stop the campaign
        message = f"simulation failed: {type(exc).__name__}: {exc}"
        s.rows = [{**base, **_ids(c), "status": "error", "message": message} for c in task.contenders]
    return s


def _row(s: _Scoring, c: Contender, box: Any, outcome: Any) -> dict[str, Any]:
    """The result row of contender ``c`` on the trial of ``s``."""
    trial = s.trial
    row = {**s.base, **trial.parameters, **_ids(c)}
    row["status"], row["message"] = outcome.status, outcome.message
    if outcome.status == "ok" and outcome.output is not None:
        epsilon = float((box.info or {}).get("params", {}).get("epsilon", 0.02))
        row.update(score_run(trial, outcome.output, outcome.seconds, epsilon, s.merge_gap, s.window))
        if s.task.keep_indicator:
            # Not a CSV column: threshold calibration re-scores runs from the raw indicator.
            row["_indicator"] = outcome.output.indicator.astype(float)
            row["_sample_period_s"] = trial.observations.sample_period
    return row


def _ids(c: Contender) -> dict[str, Any]:
    return {"contender": c.name, "detector": c.detector, "tuning": c.tuning_name}


# --------------------------------------------------------------------------------------------


@dataclass
class CampaignResult:
    """What a campaign produced."""

    runs: pd.DataFrame
    summary: pd.DataFrame
    out: Path | None
    failed: int
    computed_tasks: int
    manifest: dict[str, Any] = field(default_factory=dict)
    indicators: dict[tuple[str, str, int], tuple[Any, float]] = field(default_factory=dict)


def _git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        res = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        return res.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("fddbench", "numpy", "scipy", "numba", "control", "pandas", "typer", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def _contender_record(c: Contender) -> dict[str, Any]:
    info = c.describe()
    return {
        "label": c.name,
        "detector": c.detector,
        "tuning": c.tuning_name,
        "tuning_source": info["tuning_source"],
        "tuning_file_values": info["tuning_file_values"],
        "overrides": dict(c.overrides),
        "params": info["params"],
        "code": info["code"],
    }


def _identity(manifest: dict[str, Any]) -> dict[str, Any]:
    """The parts of a manifest that must match for --resume."""
    return {
        "seed": manifest["seed"],
        "scenarios": [(s["id"], s["sha256"]) for s in manifest["scenarios"]],
        "contenders": [(c["label"], c["detector"], c["tuning"], c["params"]) for c in manifest["contenders"]],
        "code": [(c["label"], c.get("code", {}).get("sha256")) for c in manifest["contenders"]],
        "scoring": manifest.get("scoring"),
        "first_run": manifest.get("first_run", 0),
    }


def _json_roundtrip(obj: Any) -> Any:
    import json

    return json.loads(json.dumps(obj, default=str))


def run_campaign(
    detectors: Sequence[str | Contender] = ("aekf",),
    scenarios: Sequence[str] = DEFAULT_SCENARIOS,
    runs: int = DEFAULT_RUNS,
    seed: int = DEFAULT_SEED,
    jobs: int | None = None,
    scheduler: str | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    force: bool = False,
    time_limit_s: float = DEFAULT_TIME_LIMIT_S,
    progress: Callable[[int, int], None] | None = None,
    command_line: str | None = None,
    first_run: int = 0,
    keep_indicators: bool = False,
    merge_gap_s: float | None = None,
    post_window_s: float | None = None,
) -> CampaignResult:
    """Run a Monte Carlo campaign and return its run rows (also written to ``out``).

    Parameters
    ----------
    detectors : sequence of str or Contender
        Detector ids, ``path/to/file.py:Class`` references, or Contenders (tuning, overrides).
    scenarios : sequence of str
        Scenario ids or TOML paths.
    runs : int
        Runs per scenario; run i uses child i of ``SeedSequence(seed)``.
    seed : int
        Master seed.
    jobs : int, optional
        Local worker processes (default: all cores); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask ``distributed`` scheduler (``tcp://host:port``); overrides ``jobs``.
    out : path, optional
        Folder for ``runs.csv``, ``summary.csv`` and ``manifest.json``; None keeps results in memory.
    resume : bool
        Continue a campaign in ``out``: compute only the missing rows.
    force : bool
        Overwrite a non-empty ``out``.
    time_limit_s : float
        Per-run, per-detector time limit; a run past it is recorded as ``timeout``.
    progress : callable, optional
        Called as ``progress(done_tasks, total_tasks)``.
    first_run : int
        Index of the first run: runs ``first_run .. first_run + runs - 1`` (calibration sets use
        indices past the evaluation's, so their seeds are disjoint).
    keep_indicators : bool
        Keep each computed run's indicator series in ``CampaignResult.indicators``.
    merge_gap_s : float, optional
        Alarm-episode merge gap [s] for every scenario (default: each scenario's
        ``[scoring] merge_gap_s``, itself 1 s by default).
    post_window_s : float, optional
        Post-fault consistency window [s] for every scenario (default: each scenario's, 2 s).

    Returns
    -------
    CampaignResult
        ``runs`` has exactly the rows of ``runs.csv`` (sorted by scenario, run, contender).
    """
    contenders = tuple(d if isinstance(d, Contender) else Contender(d) for d in detectors)
    names = [c.name for c in contenders]
    if len(set(names)) != len(names):
        raise InputError("--detector", "", f"contender labels must be unique, got {names}")
    if runs < 1:
        raise InputError("--runs", "", f"runs must be >= 1, got {runs}")
    if merge_gap_s is not None and not (math.isfinite(merge_gap_s) and merge_gap_s >= 0):
        raise InputError("--merge-gap", "", f"expected a finite number of seconds >= 0, got {merge_gap_s}")
    if post_window_s is not None and not (math.isfinite(post_window_s) and post_window_s > 0):
        raise InputError("post_window_s", "", f"expected a finite number of seconds > 0, got {post_window_s}")
    scen = [load_scenario(s) for s in scenarios]
    if scheduler is None and (jobs or os.cpu_count() or 1) > 1:
        _warm_simulation(scen[0])  # only worth it when workers are forked from this process
    for c in contenders:
        c.describe()  # unknown detector, tuning, key or a raising constructor: one line, before any run
    sids = [s.id for s in scen]
    if len(set(sids)) != len(sids):
        raise InputError("--scenario", "", f"scenario ids must be unique, got {sids}")

    manifest = {
        "fddbench_schema_version": SCHEMA_VERSION,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command_line": command_line or " ".join(sys.argv),
        "git_commit": _git_commit(),
        "versions": _versions(),
        # Which kernels this process runs (compiled at install or numba's JIT): the same numbers
        # either way, but not the same start-up time.
        "kernels": aot.status(),
        "seed": seed,
        "runs": runs,
        "first_run": first_run,
        "seed_derivation": "run i of every scenario: numpy.random.SeedSequence(seed).spawn(...)[i]",
        "scenarios": [{"id": s.id, "source": s.source, "sha256": s.sha256, "text": s.text} for s in scen],
        "contenders": [_contender_record(c) for c in contenders],
        "time_limit_s": time_limit_s,
        "scoring": {
            s.id: {
                "merge_gap_s": s.scoring.merge_gap_s if merge_gap_s is None else merge_gap_s,
                "post_window_s": s.scoring.post_window_s if post_window_s is None else post_window_s,
            }
            for s in scen
        },
        "columns": list(RUN_COLUMNS),
        "complete": False,
    }
    manifest = _json_roundtrip(manifest)

    out_dir = Path(out) if out is not None else None
    done: set[tuple[str, str, int]] = set()
    if out_dir is not None:
        done = _prepare_out(out_dir, manifest, resume, force)
        write_json_atomic(out_dir / "manifest.json", manifest)

    tasks = []
    for s in scen:
        ref = ScenarioRef.of(s)
        for run in range(first_run, first_run + runs):
            missing = tuple(c for c in contenders if (s.id, c.name, run) not in done)
            if missing:
                tasks.append(
                    Task(ref, run, seed, missing, time_limit_s, keep_indicators, merge_gap_s, post_window_s)
                )
    del done

    # With an output folder the rows go to runs.csv as they come and are not kept here: the
    # parent's memory stays flat in the number of runs.
    kept: list[dict[str, Any]] = []
    indicators: dict[tuple[str, str, int], tuple[Any, float]] = {}
    writer = RowWriter(out_dir / "runs.csv") if out_dir is not None else None
    try:
        for i, rows in enumerate(_execute(tasks, jobs, scheduler), start=1):
            for r in rows:
                if "_indicator" in r:
                    key = (r["scenario"], r["contender"], int(r["run"]))
                    indicators[key] = (r.pop("_indicator"), r.pop("_sample_period_s"))
            if writer is not None:
                try:
                    writer.write(rows)
                except OSError as exc:
                    raise _write_error(Path(out_dir or ".") / "runs.csv", exc) from None
            else:
                kept.extend(rows)
            if progress is not None:
                progress(i, len(tasks))
    finally:
        if writer is not None:
            writer.close()

    order_s = {s: i for i, s in enumerate(sids)}
    order_c = {c: i for i, c in enumerate(names)}

    def order(scenario: str, contender: str, run: str | int) -> tuple[int, int, int] | None:
        """Row order (scenario, run, contender); None for a row outside this campaign."""
        r = int(run)
        if scenario in order_s and contender in order_c and first_run <= r < first_run + runs:
            return (order_s[scenario], r, order_c[contender])
        return None

    if out_dir is not None:
        path = out_dir / "runs.csv"
        cols = [RUN_COLUMNS.index(c) for c in ("scenario", "contender", "run")]
        try:
            sort_rows_file(path, lambda cells: order(*(cells[j] for j in cols)))
        except OSError as exc:
            raise _write_error(path, exc) from None
        frame = read_runs_frame(path)
    else:
        keyed = {k: r for r in kept if (k := order(r["scenario"], r["contender"], r["run"])) is not None}
        final = [keyed[k] for k in sorted(keyed)]
        # Through the same CSV text as on disk, so the API's rows equal the CLI's.
        frame = read_runs_frame(io.StringIO(rows_to_csv(final, RUN_COLUMNS)))
        del kept, keyed, final
    # Imported here: pandas' and scipy.stats' import time is not spent before the first run.
    from ..score.summary import SUMMARY_COLUMNS, confusion_matrix, summarise

    summary = summarise(frame, scenario_order=sids, contender_order=names)
    failed = int((frame["status"] != "ok").sum())
    manifest["complete"] = True
    manifest["finished_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
    manifest["rows"] = len(frame)
    manifest["failed_rows"] = failed
    if out_dir is not None:
        try:
            write_csv_atomic(out_dir / "summary.csv", summary.to_dict("records"), SUMMARY_COLUMNS)
            confusion = confusion_matrix(frame)
            if len(confusion):  # only when some contender names fault kinds
                write_csv_atomic(out_dir / "confusion.csv", confusion.to_dict("records"), tuple(confusion))
            write_json_atomic(out_dir / "manifest.json", manifest)
        except OSError as exc:
            raise _write_error(out_dir, exc) from None
    return CampaignResult(frame, summary, out_dir, failed, len(tasks), manifest, indicators)


def _warm_simulation(scenario: Scenario) -> None:
    """Load numba and the simulation kernels here, once, before the workers are forked.

    Every worker inherits them instead of spending its first run on it (~0.7 s), and this runs
    while the detector sandbox (started by the CLI) is still starting on the other core.
    """
    try:
        simulate(scenario, run=0, seed=0)
    except Exception:  # an optimisation only: a broken scenario is reported by its own runs
        pass


def _write_error(path: Path, exc: OSError) -> InputError:
    """One line for a failed write (disk full, permissions): what was written stays."""
    return InputError(
        str(path),
        "",
        f"cannot write: {exc.strerror or exc}; the rows already written are kept",
        "free space or fix permissions, then run the same command with --resume",
    )


def _prepare_out(
    out_dir: Path, manifest: dict[str, Any], resume: bool, force: bool
) -> set[tuple[str, str, int]]:
    """Check the output folder; return the (scenario, contender, run) of the rows already
    there when resuming.

    Resume refuses (one line, naming what differs) a campaign whose seed, scenarios, contenders
    (labels, tunings, resolved parameters, code hashes), scoring settings or first run differ,
    and a smaller ``runs``: rows are never deleted.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "", "--out exists and is not a folder")
    non_empty = out_dir.exists() and any(out_dir.iterdir())
    if resume:
        mpath = out_dir / "manifest.json"
        if not mpath.exists():
            raise InputError(str(mpath), "", "nothing to resume: no manifest.json in --out")
        try:
            old = json.loads(read_text_file(mpath, "manifest"))
            a = _identity(old)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(
                str(mpath), "", f"corrupt manifest, cannot resume ({type(exc).__name__})"
            ) from None
        b = _identity(manifest)
        for key in ("seed", "first_run", "scenarios", "contenders", "code", "scoring"):
            if a[key] != b[key]:
                what = "contender code (a plugin file or package changed)" if key == "code" else key
                raise InputError(
                    str(mpath),
                    key,
                    f"--resume with a different {what} than the campaign in this folder "
                    f"(there: {_short(a[key])}; now: {_short(b[key])})",
                    "the same --detector/--tuning/--set, --scenario, --seed and plugin code, or a new --out",
                )
        if manifest["runs"] < old.get("runs", 0):
            raise InputError(
                "--runs",
                str(manifest["runs"]),
                f"smaller than the {old['runs']} runs of the campaign in {out_dir} "
                "(resume never deletes rows)",
                f">= {old['runs']}",
            )
        return _existing_keys(out_dir / "runs.csv", manifest)
    if non_empty and not force:
        raise InputError(
            str(out_dir), "", "--out is not empty", "--resume to continue it or --force to overwrite"
        )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        if force:
            for name in ("runs.csv", "summary.csv", "manifest.json"):
                (out_dir / name).unlink(missing_ok=True)
        probe = out_dir / ".fddbench-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(str(out_dir), "", f"cannot write the output folder: {exc.strerror or exc}") from None
    return set()


def _existing_keys(path: Path, manifest: dict[str, Any]) -> set[tuple[str, str, int]]:
    """(scenario, contender, run) of the rows of a ``runs.csv`` being resumed, read as a stream;
    a corrupt one is refused, never silently dropped."""
    columns = manifest["columns"]
    labels = {c["label"] for c in manifest["contenders"]}
    scenarios = {s["id"] for s in manifest["scenarios"]}
    at = {c: columns.index(c) for c in ("scenario", "contender", "run", "seed")}
    keys: set[tuple[str, str, int]] = set()
    if not path.exists():
        return keys
    try:
        # A record cut by a kill is not yielded here, and RowWriter drops it before appending.
        for i, (_, raw) in enumerate(iter_records(path), start=1):
            cells = parse_record(raw)
            if i == 1:
                if cells != columns:
                    raise InputError(str(path), "line 1", "corrupt header (not the manifest's columns)")
                continue
            if len(cells) != len(columns):
                raise InputError(str(path), f"line {i}", "corrupt row (wrong number of cells or header)")
            r = {c: cells[j] for c, j in at.items()}
            try:
                run = int(r["run"])
            except ValueError:
                raise InputError(
                    str(path), f"line {i}", f"corrupt row: run {r['run']!r} is not an integer"
                ) from None
            if r["contender"] not in labels or r["scenario"] not in scenarios:
                raise InputError(str(path), f"line {i}", "row of a contender or scenario not in the manifest")
            if r["seed"] != str(manifest["seed"]):
                raise InputError(
                    str(path),
                    f"line {i}",
                    f"row computed with seed {r['seed']}, the manifest says {manifest['seed']}",
                )
            keys.add((r["scenario"], r["contender"], run))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(str(path), "", f"cannot read the rows to resume: {exc}") from None
    return keys


def _short(v: Any) -> str:
    if isinstance(v, list) and v and isinstance(v[0], list | tuple) and len(v[0]) == 2:
        return ", ".join(f"{e[0]} {str(e[1])[:12]}" for e in v)  # (label, code hash)
    if isinstance(v, list):
        return ", ".join(str(e[0]) if isinstance(e, (list, tuple)) else str(e) for e in v)
    return str(v)


def _crashed_rows(task: Task, message: str) -> list[dict[str, Any]]:
    base = {"scenario": task.scenario.id, "run": task.run, "seed": task.seed}
    return [{**base, **_ids(c), "status": "crashed", "message": message} for c in task.contenders]


#: A campaign worker that dies (not a detector: those are sandboxed) is replaced this often.
MAX_POOL_RESTARTS = 3
#: Tasks queued per worker: enough that no worker waits for the parent, few enough that the
#: parent holds a handful of results at a time.
IN_FLIGHT_PER_WORKER = 4
#: Work units a pool worker receives in one message: each message to a worker and back costs
#: the parent ~0.3 ms of CPU (the pool's threads, pipes and wake-ups), as much as a few rows.
UNITS_PER_BATCH = 4
#: Seconds to reach a Dask scheduler before giving up with one line.
SCHEDULER_TIMEOUT_S = 10


def _units(tasks: Sequence[Task], pair: bool = True) -> list[tuple[Task, ...]]:
    """The tasks in order, consecutive runs of one scenario and seed paired (see execute_tasks)."""
    units: list[tuple[Task, ...]] = []
    for t in tasks:
        last = units[-1] if units else ()
        if pair and len(last) == 1 and _pairable(last[0], t):
            units[-1] = (last[0], t)
        else:
            units.append((t,))
    return units


def _execute(tasks: list[Task], jobs: int | None, scheduler: str | None) -> Iterable[list[dict[str, Any]]]:
    """Yield the rows of each task as it finishes (order of completion)."""
    if not tasks:
        return
    if scheduler:
        yield from _execute_dask(tasks, scheduler)
        return
    jobs = min(jobs or os.cpu_count() or 1, len(tasks))  # never more workers than tasks
    # Pairs only when they still keep every worker busy: a small campaign on many cores runs
    # faster one run per worker.
    units = _units(tasks, pair=len(tasks) >= 2 * jobs)
    jobs = min(jobs, len(units))
    if jobs <= 1:
        for unit in units:
            yield from execute_tasks(unit)
        return
    ctx = get_context("fork") if sys.platform.startswith("linux") else None
    pending = dict(enumerate(units))
    restarts = 0
    while pending:
        broken = False
        # watch_parent: workers exit with the main process, even after kill -9 of it.
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=watch_parent) as pool:
            # A bounded number in flight: 100 000 runs do not become 100 000 futures holding
            # their rows (memory flat in the number of runs).
            limit = IN_FLIGHT_PER_WORKER * jobs
            # After a worker died, one unit per message too: its batch-mates are not lost with it.
            queue = _batches(list(pending), limit, UNITS_PER_BATCH if not restarts else 1)
            futures: dict[Any, list[int]] = {}
            submitted_all = _top_up(pool, futures, queue, pending, limit)
            while futures:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in done:
                    batch = futures.pop(fut)
                    try:
                        results = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    for i, rows in zip(batch, results, strict=True):
                        del pending[i]
                        yield from rows
                if broken:
                    break
                if submitted_all:
                    # Rows have been written; the workers have the last batches: this process
                    # would only wait, so it imports what the summary needs now.
                    _import_summary_modules()
                submitted_all = _top_up(pool, futures, queue, pending, limit)
        if broken:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                for unit in pending.values():
                    for t in unit:
                        yield _crashed_rows(t, "campaign worker process died repeatedly on this run")
                return
            # Alone from now on: a run that kills its worker must not take its partner with it.
            singles = [(t,) for unit in pending.values() for t in unit]
            pending = dict(enumerate(singles))


def _batches(indices: list[int], in_flight: int, most: int = UNITS_PER_BATCH) -> Iterator[list[int]]:
    """The work units' indices in consecutive batches of up to ``most``, fewer when the
    campaign is too small to keep ``in_flight`` batches of that size going."""
    size = max(1, min(most, len(indices) // max(1, 2 * in_flight)))
    for k in range(0, len(indices), size):
        yield indices[k : k + size]


def execute_units(units: Sequence[Sequence[Task]]) -> list[list[list[dict[str, Any]]]]:
    """:func:`execute_tasks` of each work unit, in one call (one message to and from a worker)."""
    return [execute_tasks(unit) for unit in units]


def _top_up(
    pool: Any,
    futures: dict[Any, list[int]],
    queue: Iterator[list[int]],
    pending: dict[int, tuple[Task, ...]],
    limit: int,
) -> bool:
    """Submit queued batches of work units until ``limit`` are in flight; True once the queue
    is empty."""
    while len(futures) < limit:
        batch = next(queue, None)
        if batch is None:
            return True
        futures[pool.submit(execute_units, [pending[i] for i in batch])] = batch
    return False


def _import_summary_modules() -> None:
    """Import pandas and scipy.stats (~1.1 s together), which the summary needs once the runs
    are done, while the pool workers run the last of them (once per process: later calls find
    them imported)."""
    from ..score import stats, summary  # noqa: F401  (summary imports pandas)

    stats._scipy_stats()


def _execute_dask(tasks: list[Task], scheduler: str) -> Iterable[list[dict[str, Any]]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("--scheduler", "", "Dask is not installed", "pip install 'fddbench[dask]'") from None
    if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")):
        raise InputError("--scheduler", scheduler, "not a scheduler address", "tcp://HOST:PORT")
    try:
        client = Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
    except (OSError, TimeoutError) as exc:
        raise InputError(
            "--scheduler",
            scheduler,
            f"cannot reach the Dask scheduler within {SCHEDULER_TIMEOUT_S} s ({exc})",
        ) from None
    except ValueError as exc:
        raise InputError(
            "--scheduler", scheduler, f"bad scheduler address ({exc})", "tcp://HOST:PORT"
        ) from None
    with client:
        # As many in flight as the cluster has threads (times IN_FLIGHT_PER_WORKER), topped up
        # as tasks finish: the scheduler and this process hold a bounded number of results.
        threads = max(1, sum(client.nthreads().values()))
        limit = IN_FLIGHT_PER_WORKER * threads
        queue = iter(_units(tasks, pair=len(tasks) >= 2 * threads))
        index: dict[Any, tuple[Task, ...]] = {}

        def submit() -> Any:
            unit = next(queue, None)
            if unit is None:
                return None
            fut = client.submit(execute_tasks, unit, pure=False)
            index[fut.key] = unit
            return fut

        first = [f for f in (submit() for _ in range(limit)) if f is not None]
        running = dask_completed(first)
        for fut in running:
            unit = index.pop(fut.key)
            try:
                yield from fut.result()
            except Exception as exc:  # a Dask worker that died on this unit
                for t in unit:
                    yield _crashed_rows(t, f"Dask task failed: {type(exc).__name__}: {exc}")
            fut.release()
            nxt = submit()
            if nxt is not None:
                running.add(nxt)


def parse_tuning_args(items: Iterable[str]) -> dict[str, str]:
    """``["aekf=paper", "ekf=path.toml"]`` -> ``{"aekf": "paper", "ekf": "path.toml"}``."""
    out = {}
    for item in items:
        det, sep, tun = item.partition("=")
        if not sep or not det or not tun:
            raise InputError("--tuning", item, "expected DETECTOR=TUNING", "e.g. aekf=paper or aekf=my.toml")
        out[det] = tun
    return out


def parse_scoped_sets(items: Iterable[str]) -> dict[str, dict[str, str]]:
    """``["aekf.gamma0=4"]`` -> ``{"aekf": {"gamma0": "4"}}``."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        det, dot, field_ = key.rpartition(".")
        if not sep or not dot or not det or not field_:
            raise InputError("--set", item, "expected DETECTOR.KEY=VALUE", "e.g. aekf.gamma0=4")
        out.setdefault(det, {})[field_] = value
    return out


def build_contenders(
    detectors: Sequence[str],
    tunings: Iterable[str] = (),
    sets: Iterable[str] = (),
    labels: Sequence[str] = (),
) -> list[Contender]:
    """Contenders from CLI-style arguments (``--detector``, ``--tuning D=T``, ``--set D.k=v``, ``--label``).

    A file plugin (``path/file.py:Class``) without a label is shown by its ``id`` (its class
    name when it has none), not by its path; two that would share a label keep their paths.
    """
    tmap, smap = parse_tuning_args(tunings), parse_scoped_sets(sets)
    for d in (*tmap, *smap):
        if d not in detectors:
            raise InputError(
                "--tuning/--set", d, "names a detector that is not in --detector", ", ".join(detectors)
            )
    if labels and len(labels) != len(detectors):
        raise InputError("--label", " ".join(labels), f"{len(labels)} labels for {len(detectors)} detectors",
                         "one --label per --detector, in order")  # fmt: skip
    out = [Contender(d, tmap.get(d), tuple(sorted(smap.get(d, {}).items()))) for d in detectors]
    if labels:
        return [replace(c, label=lab) for c, lab in zip(out, labels, strict=True)]
    short = {i: _file_plugin_label(c) for i, c in enumerate(out) if ":" in c.detector}
    counts = Counter(short.values())
    return [
        replace(c, label=c.spec(short[i])) if i in short and counts[short[i]] == 1 else c
        for i, c in enumerate(out)
    ]


def _file_plugin_label(c: Contender) -> str:
    """The plugin's ``id`` (or class name); a plugin that cannot be described keeps its path."""
    try:
        return str(c.describe().get("id") or c.detector.rsplit(":", 1)[-1])
    except InputError:
        return c.detector


__all__ = [
    "DEFAULT_RUNS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SEED",
    "CampaignResult",
    "Contender",
    "Task",
    "build_contenders",
    "execute_task",
    "execute_tasks",
    "run_campaign",
]
