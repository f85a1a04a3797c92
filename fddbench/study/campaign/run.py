"""``run_campaign``: a Monte Carlo campaign as a sequence of named steps.

check the arguments -> load the scenarios and describe the contenders -> write the manifest
(or check the one being resumed) -> plan the missing (scenario, run) tasks -> stream their rows
to ``runs.csv`` -> sort it on disk -> summarise.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ...defaults import (
    DEFAULT_RUNS,
    DEFAULT_SCENARIOS,
    DEFAULT_SEED,
    DEFAULT_TIME_LIMIT_S,
    DEFAULT_TRAIN_RUNS,
    MAX_RUNS,
)
from ...detect.sandbox.confine import protect_self
from ...errors import InputError
from ...score.results import (
    RUN_COLUMNS,
    Results,
    RowWriter,
    read_runs_frame,
    rows_to_csv,
    sort_rows_file,
    write_csv_atomic,
    write_json_atomic,
)
from ...sim.scenario import Scenario, load_scenario
from ...sim.simulate import simulate, simulate_batch
from .contenders import Contender
from .execute import ScenarioRef, Task
from .executors import execute_all
from .manifest import build_manifest, mark_complete, prepare_out, write_error
from .training import check_disjoint, fit_contenders

#: Indicator series kept by ``keep_indicators``: (scenario, contender, run) -> (series, dt [s]).
Indicators = dict[tuple[str, str, int], tuple[Any, float]]
#: The isolation output kept with them: (scenario, contender, run) -> (labels, fault class).
Isolations = dict[tuple[str, str, int], tuple[Any, "str | None"]]


@dataclass(frozen=True)
class CampaignResult(Results):
    """What a campaign produced: its :class:`~fddbench.score.results.Results` and how it ran.

    Attributes
    ----------
    failed : int
        Rows whose status is not ``ok``.
    computed_tasks : int
        (scenario, run) tasks computed by this call (fewer than the rows when resuming).
    indicators : dict
        With ``keep_indicators``: (scenario, contender, run) -> (indicator, sample period [s]).
    isolations : dict
        With ``keep_indicators``: (scenario, contender, run) -> (per-sample labels or None, the
        one-string fault class or None), to re-score the isolation at a calibrated threshold.
    """

    failed: int = 0
    computed_tasks: int = 0
    indicators: Indicators = field(default_factory=dict)
    isolations: Isolations = field(default_factory=dict)

    @property
    def out(self) -> Path | None:
        """The results folder (None when the campaign was kept in memory); as :attr:`path`."""
        return self.path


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
    progress: Callable[[int, int], None] | bool | None = None,
    command_line: str | None = None,
    first_run: int = 0,
    keep_indicators: bool = False,
    merge_gap_s: float | None = None,
    post_window_s: float | None = None,
    config: dict[str, Any] | None = None,
    train_runs: int = DEFAULT_TRAIN_RUNS,
) -> CampaignResult:
    """Run a Monte Carlo campaign and return its run rows (also written to ``out``).

    Parameters
    ----------
    detectors : sequence of str or Contender
        Contenders as ``DETECTOR[=TUNING][,KEY=VALUE...]`` (a detector id or a
        ``path/to/file.py:Class`` reference), or :class:`Contender` objects.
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
        Per-run, per-detector time limit [s]; a run past it is recorded as ``timeout``.
    progress : callable or bool, optional
        Called as ``progress(done_tasks, total_tasks)``; True: a progress bar on stderr.
    command_line : str, optional
        Recorded in the manifest (default: ``sys.argv``).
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
    config : dict, optional
        The campaign file it came from (path, hash, text, resolved values), for the manifest.
    train_runs : int
        Fault-free training runs per flight condition for contenders that learn (:mod:`.training`).

    Returns
    -------
    CampaignResult
        ``runs`` has exactly the rows of ``runs.csv`` (sorted by scenario, run, contender), typed
        as :func:`fddbench.load_results` reads them.
    """
    contenders = _check_arguments(detectors, runs, merge_gap_s, post_window_s)
    protect_self()  # this process will hold truths and rows: out of the detectors' reach
    progress = progress_callback(progress)
    if not (isinstance(time_limit_s, int | float) and math.isfinite(time_limit_s) and time_limit_s >= 0):
        raise InputError("--time-limit", "", f"expected a finite number of seconds >= 0, got {time_limit_s}")
    scen = _load_scenarios(scenarios, contenders, jobs, scheduler)
    contenders, training = fit_contenders(contenders, scen, seed, train_runs, time_limit_s)
    manifest = build_manifest(
        scen,
        contenders,
        seed=seed,
        runs=runs,
        first_run=first_run,
        time_limit_s=time_limit_s,
        merge_gap_s=merge_gap_s,
        post_window_s=post_window_s,
        command_line=command_line,
    )
    if config is not None:
        manifest["config"] = config
    if training is not None:
        check_disjoint(first_run, runs)
        manifest["training"] = training
    out_dir = Path(out) if out is not None else None
    done, key = open_results(out_dir, manifest, resume, force)
    settings = (time_limit_s, keep_indicators, merge_gap_s, post_window_s)
    tasks = _plan_tasks(scen, contenders, range(first_run, first_run + runs), seed, done, settings)
    del done
    kept, indicators, isolations = _stream_rows(tasks, jobs, scheduler, out_dir, progress, key)
    order = _row_order([s.id for s in scen], [c.name for c in contenders], first_run, runs)
    frame = _final_frame(out_dir, kept, order)
    del kept
    return _summarise(frame, scen, contenders, manifest, out_dir, len(tasks), indicators, isolations)


def progress_callback(
    progress: Callable[[int, int], None] | bool | None,
) -> Callable[[int, int], None] | None:
    """``progress`` as a callback: True is a progress bar on stderr, False or None none."""
    if progress is True:
        from ..progress import Progress

        return Progress("runs")
    if progress is False or progress is None:
        return None
    if not callable(progress):
        raise InputError(
            "progress", "", f"{type(progress).__name__} is not callable", "True, or progress(done, total)"
        )
    return progress


def _check_arguments(
    detectors: Sequence[str | Contender], runs: int, merge_gap_s: float | None, post_window_s: float | None
) -> tuple[Contender, ...]:
    """The contenders, once every argument that needs no file or process is valid."""
    contenders = tuple(d if isinstance(d, Contender) else Contender.parse(d) for d in detectors)
    names = [c.name for c in contenders]
    if len(set(names)) != len(names):
        raise InputError("--detector", "", f"contender labels must be unique, got {names}")
    if not 1 <= runs <= MAX_RUNS:
        raise InputError("--runs", "", f"runs must be between 1 and {MAX_RUNS:,}, got {runs}")
    if merge_gap_s is not None and not (math.isfinite(merge_gap_s) and merge_gap_s >= 0):
        raise InputError("--merge-gap", "", f"expected a finite number of seconds >= 0, got {merge_gap_s}")
    if post_window_s is not None and not (math.isfinite(post_window_s) and post_window_s > 0):
        raise InputError("post_window_s", "", f"expected a finite number of seconds > 0, got {post_window_s}")
    return contenders


def _load_scenarios(
    scenarios: Sequence[str], contenders: tuple[Contender, ...], jobs: int | None, scheduler: str | None
) -> list[Scenario]:
    """The scenarios, loaded; every contender built once in its sandbox (a bad detector, tuning,
    key or a raising constructor is one line before any run)."""
    scen = [load_scenario(s) for s in scenarios]
    if scheduler is None and (jobs or os.cpu_count() or 1) > 1:
        _warm_simulation(scen[0])  # only worth it when workers are forked from this process
    for c in contenders:
        c.describe()
    sids = [s.id for s in scen]
    if len(set(sids)) != len(sids):
        raise InputError("--scenario", "", f"scenario ids must be unique, got {sids}")
    return scen


def _warm_simulation(scenario: Scenario) -> None:
    """Load the simulation kernels (numba's, without compiled extensions) here, once, before the
    workers are forked.

    Every worker inherits them instead of spending its first run on it, and this runs while the
    detector sandbox (started by the CLI) is still starting on the other core. Two runs of a
    few samples load both kernels a campaign uses (one run alone, and its lockstep batches).
    """
    try:
        short = replace(scenario, duration_s=WARM_SAMPLES * scenario.sample_period_s)
        simulate_batch([(short, 0, 0), (short, 1, 0)])
        simulate(short, run=0, seed=0)
    except Exception:  # an optimisation only: a broken scenario is reported by its own runs
        pass


#: Samples of the runs that load the simulation kernels before the workers are forked.
WARM_SAMPLES = 8


def _plan_tasks(
    scenarios: list[Scenario],
    contenders: tuple[Contender, ...],
    run_indices: range,
    seed: int,
    done: set[tuple[str, str, int]],
    settings: tuple[float, bool, float | None, float | None],
) -> list[Task]:
    """One task per (scenario, run) that some contender still lacks a row for."""
    tasks = []
    for s in scenarios:
        ref = ScenarioRef.of(s)
        for run in run_indices:
            missing = tuple(c for c in contenders if (s.id, c.name, run) not in done)
            if missing:
                tasks.append(Task(ref, run, seed, missing, *settings))
    return tasks


def open_results(
    out_dir: Path | None, manifest: dict[str, Any], resume: bool, force: bool
) -> tuple[set[tuple[str, str, int]], bytes | None]:
    """Ready the results folder of a campaign (or a replay) about to run: the plugins' logs go
    there, its row key is made (or found, when resuming), the folder is checked and its manifest
    written. Returns the (scenario, contender, run) of the rows already there and the row key."""
    from ...detect.sandbox import logs as sandbox_logs

    # Plugins' stdout and stderr: logs/<detector>.log in the results folder (workers forked
    # from now on inherit it), never the terminal's stdout; without a folder, stderr, cut.
    sandbox_logs.LOG_DIR = None if out_dir is None else out_dir / "logs"
    if out_dir is None:
        return set(), None
    manifest["row_key_id"], key = _row_key(out_dir, resume)
    done = prepare_out(out_dir, manifest, resume, force)
    write_json_atomic(out_dir / "manifest.json", manifest)
    return done, key


def _row_key(out_dir: Path, resume: bool) -> tuple[str, bytes]:
    """The key that signs this campaign's rows: the folder's own when resuming it, else new."""
    import json

    from ...score.digest import load_key, new_key

    path = out_dir / "manifest.json"
    if resume and path.exists():
        try:
            key_id = json.loads(path.read_text()).get("row_key_id")
        except (OSError, ValueError, AttributeError):
            key_id = None  # a corrupt manifest: prepare_out names it
        if key_id:
            key = load_key(key_id)
            if key is None:
                raise InputError(
                    str(path), "row_key_id", "cannot resume: the key signing its rows is not on this machine",
                    "resume where the campaign started, or a new --out",
                )  # fmt: skip
            return key_id, key
    return new_key()


def _stream_rows(
    tasks: list[Task],
    jobs: int | None,
    scheduler: str | None,
    out_dir: Path | None,
    progress: Callable[[int, int], None] | None,
    row_key: bytes | None = None,
) -> tuple[list[dict[str, Any]], Indicators, Isolations]:
    """Compute the tasks; rows go to ``runs.csv`` as they come (memory flat in the number of
    runs) or, without a folder, are returned. Kept indicator series are returned apart."""
    kept: list[dict[str, Any]] = []
    indicators: Indicators = {}
    isolations: Isolations = {}
    writer = RowWriter(out_dir / "runs.csv", key=row_key) if out_dir is not None else None
    try:
        for i, rows in enumerate(execute_all(tasks, jobs, scheduler), start=1):
            for r in rows:
                if "_indicator" in r:
                    key = (r["scenario"], r["contender"], int(r["run"]))
                    indicators[key] = (r.pop("_indicator"), r.pop("_sample_period_s"))
                    isolations[key] = r.pop("_isolation", (None, None))
            if writer is not None:
                try:
                    writer.write(rows)
                except OSError as exc:
                    raise write_error(Path(out_dir or ".") / "runs.csv", exc) from None
            else:
                kept.extend(rows)
            if progress is not None:
                progress(i, len(tasks))
    finally:
        if writer is not None:
            try:
                writer.close()
            except OSError as exc:  # the last flush on a full disk: the same one line
                raise write_error(Path(out_dir or ".") / "runs.csv", exc) from None
    return kept, indicators, isolations


RowOrder = Callable[[str, str, "str | int"], "tuple[int, int, int] | None"]


def _row_order(sids: list[str], names: list[str], first_run: int, runs: int) -> RowOrder:
    """The sort key of a row, (scenario, run, contender); None for a row outside this campaign."""
    order_s = {s: i for i, s in enumerate(sids)}
    order_c = {c: i for i, c in enumerate(names)}

    def order(scenario: str, contender: str, run: str | int) -> tuple[int, int, int] | None:
        r = int(run)
        if scenario in order_s and contender in order_c and first_run <= r < first_run + runs:
            return (order_s[scenario], r, order_c[contender])
        return None

    return order


def _final_frame(out_dir: Path | None, kept: list[dict[str, Any]], order: RowOrder) -> Any:
    """The campaign's rows in order, read back as ``runs.csv`` is read (one typing for both)."""
    if out_dir is not None:
        path = out_dir / "runs.csv"
        cols = [RUN_COLUMNS.index(c) for c in ("scenario", "contender", "run")]
        try:
            sort_rows_file(path, lambda cells: order(*(cells[j] for j in cols)))
        except OSError as exc:
            raise write_error(path, exc) from None
        return read_runs_frame(path)
    keyed = {k: r for r in kept if (k := order(r["scenario"], r["contender"], r["run"])) is not None}
    final = [keyed[k] for k in sorted(keyed)]
    # Through the same CSV text as on disk, so the API's rows equal the CLI's.
    return read_runs_frame(io.StringIO(rows_to_csv(final, RUN_COLUMNS)))


def _summarise(
    frame: Any,
    scenarios: list[Scenario],
    contenders: tuple[Contender, ...],
    manifest: dict[str, Any],
    out_dir: Path | None,
    computed: int,
    indicators: Indicators,
    isolations: Isolations | None = None,
) -> CampaignResult:
    """The summary of ``frame``, written with the final manifest when there is a folder."""
    # Imported here: pandas' and scipy.stats' import time is not spent before the first run.
    from ...score.load import typed_confusion, typed_runs, typed_summary
    from ...score.summary import SUMMARY_COLUMNS, confusion_matrix, summarise

    summary = summarise(
        frame, scenario_order=[s.id for s in scenarios], contender_order=[c.name for c in contenders]
    )
    failed = int((frame["status"] != "ok").sum())
    mark_complete(manifest, len(frame), failed)
    confusion = confusion_matrix(frame)
    if out_dir is not None:
        try:
            write_csv_atomic(out_dir / "summary.csv", summary.to_dict("records"), SUMMARY_COLUMNS)
            if len(confusion):  # only when some contender names fault kinds
                write_csv_atomic(out_dir / "confusion.csv", confusion.to_dict("records"), tuple(confusion))
            write_json_atomic(out_dir / "manifest.json", manifest)
        except OSError as exc:
            raise write_error(out_dir, exc) from None
    return CampaignResult(
        runs=typed_runs(frame),
        summary=typed_summary(summary),
        manifest=manifest,
        confusion=typed_confusion(confusion) if len(confusion) else None,
        path=out_dir,
        failed=failed,
        computed_tasks=computed,
        indicators=indicators,
        isolations=isolations or {},
    )
