"""Monte Carlo campaigns: runs x contenders x scenarios on serial, process or Dask executors.

One task is one (scenario, run): the trial is simulated once and scored against every contender
that still lacks a row for it, so comparisons are paired and resuming recomputes nothing.
"""

from __future__ import annotations

import io
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import pandas as pd

from ..detect.registry import load_detector_class, make_detector, resolve_tuning
from ..detector import NominalModel
from ..errors import InputError
from ..score.results import (
    RUN_COLUMNS,
    SCHEMA_VERSION,
    RowWriter,
    read_rows,
    read_runs_frame,
    rows_to_csv,
    write_csv_atomic,
    write_json_atomic,
)
from ..score.scoring import score_run, validate_output
from ..score.summary import SUMMARY_COLUMNS, summarise
from ..sim.scenario import Scenario, load_scenario, parse_scenario
from ..sim.simulate import simulate

DEFAULT_SCENARIOS = ("addsafe-disconnection", "addsafe-nominal")
DEFAULT_RUNS = 50
DEFAULT_SEED = 2026
DEFAULT_TIME_LIMIT_S = 60.0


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
        if self.label:
            return self.label
        s = self.detector
        if self.tuning and self.tuning != "default":
            s += f"={self.tuning}"
        if self.overrides:
            s += "," + ",".join(f"{k}={v}" for k, v in self.overrides)
        return s

    @property
    def tuning_name(self) -> str:
        """Tuning label for the rows."""
        return self.tuning or "default"

    def make(self):
        """Construct the detector."""
        return make_detector(self.detector, self.tuning, dict(self.overrides))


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


@lru_cache(maxsize=64)
def _detector_cached(contender: Contender):
    return contender.make()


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


class RunTimeout(Exception):
    """A detector ran past the per-run time limit."""


def _run_with_limit(fn: Callable[[], Any], limit_s: float) -> tuple[Any, float]:
    """Call ``fn``; in the main thread an interval timer interrupts it at ``limit_s``.

    Elsewhere (Dask worker threads) the limit is checked after the call returns.
    """
    use_timer = (
        limit_s > 0 and threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer")
    )
    if use_timer:

        def on_alarm(signum, frame):
            raise RunTimeout(f"detector ran past the {limit_s:g} s time limit")

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, limit_s)
    t0 = time.perf_counter()
    try:
        result = fn()
    finally:
        if use_timer:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    elapsed = time.perf_counter() - t0
    if limit_s > 0 and elapsed > limit_s:
        raise RunTimeout(f"detector ran past the {limit_s:g} s time limit ({elapsed:.1f} s)")
    return result, elapsed


def execute_task(task: Task) -> list[dict[str, Any]]:
    """Simulate the task's trial once and score every contender on it; errors become rows."""
    scenario = task.scenario.load()
    base = {"scenario": scenario.id, "run": task.run, "seed": task.seed, "fault_kind": scenario.fault.kind}
    merge_gap = scenario.scoring.merge_gap_s if task.merge_gap_s is None else task.merge_gap_s
    window = scenario.scoring.post_window_s if task.post_window_s is None else task.post_window_s
    rows = []
    try:
        trial = simulate(scenario, run=task.run, seed=task.seed)
        params = trial.parameters
        model = NominalModel.from_scenario(scenario, trial.observations)
    except Exception as exc:  # a broken scenario or plant must not stop the campaign
        return [
            {
                **base,
                **_ids(c),
                "status": "error",
                "message": f"simulation failed: {type(exc).__name__}: {exc}",
            }
            for c in task.contenders
        ]
    for c in task.contenders:
        row = {**base, **params, **_ids(c)}
        try:
            det = _detector_cached(c)
            out, elapsed = _run_with_limit(
                lambda det=det: det.run(trial.observations, model), task.time_limit_s
            )
            out = validate_output(out, trial.observations.n_samples)
            epsilon = float(det.params().get("epsilon", 0.02))
            row.update(score_run(trial, out, elapsed, epsilon, merge_gap, window))
            row["status"], row["message"] = "ok", ""
            if task.keep_indicator:
                # Not a CSV column: threshold calibration re-scores runs from the raw indicator.
                row["_indicator"] = out.indicator.astype(float)
                row["_sample_period_s"] = trial.observations.sample_period
        except RunTimeout as exc:
            row["status"], row["message"] = "timeout", str(exc)
        except Exception as exc:  # any plugin failure is that run's error
            row["status"], row["message"] = "error", f"{type(exc).__name__}: {exc}".replace("\n", " ")
        rows.append(row)
    return rows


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
    cls = load_detector_class(c.detector)
    _, values, source = resolve_tuning(cls, c.tuning)
    return {
        "label": c.name,
        "detector": c.detector,
        "tuning": c.tuning_name,
        "tuning_source": source,
        "tuning_file_values": values,
        "overrides": dict(c.overrides),
        "params": c.make().params(),
    }


def _identity(manifest: dict[str, Any]) -> dict[str, Any]:
    """The parts of a manifest that must match for --resume."""
    return {
        "seed": manifest["seed"],
        "scenarios": [(s["id"], s["sha256"]) for s in manifest["scenarios"]],
        "contenders": [(c["label"], c["detector"], c["tuning"], c["params"]) for c in manifest["contenders"]],
        "scoring": manifest.get("scoring"),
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
    for c in contenders:
        c.make()  # unknown detector, tuning or key: one-line error before anything runs
    scen = [load_scenario(s) for s in scenarios]
    sids = [s.id for s in scen]
    if len(set(sids)) != len(sids):
        raise InputError("--scenario", "", f"scenario ids must be unique, got {sids}")

    manifest = {
        "fddbench_schema_version": SCHEMA_VERSION,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command_line": command_line or " ".join(sys.argv),
        "git_commit": _git_commit(),
        "versions": _versions(),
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
    existing: list[dict[str, str]] = []
    if out_dir is not None:
        existing = _prepare_out(out_dir, manifest, resume, force)
        write_json_atomic(out_dir / "manifest.json", manifest)

    done = {(r["scenario"], r["contender"], int(r["run"])) for r in existing}
    tasks = []
    for s in scen:
        ref = ScenarioRef.of(s)
        for run in range(first_run, first_run + runs):
            missing = tuple(c for c in contenders if (s.id, c.name, run) not in done)
            if missing:
                tasks.append(
                    Task(ref, run, seed, missing, time_limit_s, keep_indicators, merge_gap_s, post_window_s)
                )

    new_rows: list[dict[str, Any]] = []
    indicators: dict[tuple[str, str, int], tuple[Any, float]] = {}
    writer = RowWriter(out_dir / "runs.csv") if out_dir is not None else None
    try:
        for i, rows in enumerate(_execute(tasks, jobs, scheduler), start=1):
            for r in rows:
                if "_indicator" in r:
                    key = (r["scenario"], r["contender"], int(r["run"]))
                    indicators[key] = (r.pop("_indicator"), r.pop("_sample_period_s"))
            if writer is not None:
                writer.write(rows)
            new_rows.extend(rows)
            if progress is not None:
                progress(i, len(tasks))
    finally:
        if writer is not None:
            writer.close()

    order_s = {s: i for i, s in enumerate(sids)}
    order_c = {c: i for i, c in enumerate(names)}
    keyed: dict[tuple, dict[str, Any]] = {}
    for r in [*existing, *new_rows]:
        key = (r["scenario"], r["contender"], int(r["run"]))
        if key[0] in order_s and key[1] in order_c and first_run <= key[2] < first_run + runs:
            keyed[key] = r
    final = [keyed[k] for k in sorted(keyed, key=lambda k: (order_s[k[0]], k[2], order_c[k[1]]))]
    if out_dir is not None:
        write_csv_atomic(out_dir / "runs.csv", final, RUN_COLUMNS)
        frame = read_runs_frame(out_dir / "runs.csv")
    else:
        # Through the same CSV text as on disk, so the API's rows equal the CLI's.
        frame = read_runs_frame(io.StringIO(rows_to_csv(final, RUN_COLUMNS)))
    summary = summarise(frame, scenario_order=sids, contender_order=names)
    failed = int((frame["status"] != "ok").sum())
    manifest["complete"] = True
    manifest["finished_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
    manifest["rows"] = len(frame)
    manifest["failed_rows"] = failed
    if out_dir is not None:
        write_csv_atomic(out_dir / "summary.csv", summary.to_dict("records"), SUMMARY_COLUMNS)
        write_json_atomic(out_dir / "manifest.json", manifest)
    return CampaignResult(frame, summary, out_dir, failed, len(tasks), manifest, indicators)


def _prepare_out(out_dir: Path, manifest: dict[str, Any], resume: bool, force: bool) -> list[dict[str, str]]:
    """Check the output folder; return the rows already there when resuming."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "", "--out exists and is not a folder")
    non_empty = out_dir.exists() and any(out_dir.iterdir())
    if resume:
        mpath = out_dir / "manifest.json"
        if not mpath.exists():
            raise InputError(str(mpath), "", "nothing to resume: no manifest.json in --out")
        import json

        old = json.loads(mpath.read_text())
        a, b = _identity(old), _identity(manifest)
        for key in ("seed", "scenarios", "contenders", "scoring"):
            if a[key] != b[key]:
                raise InputError(
                    str(mpath),
                    key,
                    f"--resume with a different {key} than the campaign in this folder "
                    f"(there: {_short(a[key])}; now: {_short(b[key])})",
                    "the same --detector/--tuning/--set, --scenario and --seed, or a new --out",
                )
        return read_rows(out_dir / "runs.csv")
    if non_empty and not force:
        raise InputError(
            str(out_dir), "", "--out is not empty", "--resume to continue it or --force to overwrite"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    if force:
        for name in ("runs.csv", "summary.csv", "manifest.json"):
            (out_dir / name).unlink(missing_ok=True)
    return []


def _short(v: Any) -> str:
    if isinstance(v, list):
        return ", ".join(str(e[0]) if isinstance(e, (list, tuple)) else str(e) for e in v)
    return str(v)


def _execute(tasks: list[Task], jobs: int | None, scheduler: str | None) -> Iterable[list[dict[str, Any]]]:
    """Yield the rows of each task as it finishes (order of completion)."""
    if not tasks:
        return
    if scheduler:
        try:
            from distributed import Client
            from distributed import as_completed as dask_completed
        except ImportError:  # pragma: no cover - depends on the environment
            raise InputError(
                "--scheduler", "", "Dask is not installed", "pip install 'fddbench[dask]'"
            ) from None
        with Client(scheduler, timeout="30s") as client:
            futures = client.map(execute_task, tasks, pure=False)
            for fut in dask_completed(futures):
                yield fut.result()
        return
    jobs = jobs or os.cpu_count() or 1
    if jobs <= 1 or len(tasks) == 1:
        for t in tasks:
            yield execute_task(t)
        return
    ctx = get_context("fork") if sys.platform.startswith("linux") else None
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(execute_task, t) for t in tasks]
        for fut in as_completed(futures):
            yield fut.result()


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
    detectors: Sequence[str], tunings: Iterable[str] = (), sets: Iterable[str] = ()
) -> list[Contender]:
    """Contenders from CLI-style arguments (``--detector``, ``--tuning D=T``, ``--set D.k=v``)."""
    tmap, smap = parse_tuning_args(tunings), parse_scoped_sets(sets)
    for d in (*tmap, *smap):
        if d not in detectors:
            raise InputError(
                "--tuning/--set", d, "names a detector that is not in --detector", ", ".join(detectors)
            )
    return [Contender(d, tmap.get(d), tuple(sorted(smap.get(d, {}).items()))) for d in detectors]


__all__ = [
    "DEFAULT_RUNS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SEED",
    "CampaignResult",
    "Contender",
    "Task",
    "build_contenders",
    "execute_task",
    "run_campaign",
]
