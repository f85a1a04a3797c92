"""``replay``: recorded data through the same sandboxed detectors and the same scoring as ``run``.

check the arguments -> read and check every recording (one line for the first bad one, before
any run) -> write the manifest with the recordings' hashes (or check the one being resumed) ->
plan the missing (recording, contender) rows -> stream them to ``runs.csv`` -> sort -> summarise.
Each recording is one task: its rows carry its own ``scenario`` label, ``run`` and ``seed`` (a
recording written by ``fddbench simulate`` keeps its scenario's, so a replay of it gives the
rows ``run`` gives).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from ...defaults import DEFAULT_SEED, DEFAULT_TIME_LIMIT_S, DEFAULT_TRAIN_RUNS
from ...detect.sandbox.confine import protect_self
from ...errors import InputError
from ...sim.recording import Recording, find_recordings, read_recording
from ...sim.scenario import Scenario, load_scenario
from .contenders import Contender
from .execute import RecordingRef, ScenarioRef, Task
from .manifest import build_manifest
from .run import (
    CampaignResult,
    _check_arguments,
    _final_frame,
    _stream_rows,
    _summarise,
    open_results,
    progress_callback,
)
from .training import fit_contenders


def replay(
    recordings: Sequence[str | Path],
    detectors: Sequence[str | Contender] = ("aekf",),
    model: str | None = None,
    out: str | Path | None = None,
    jobs: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    time_limit_s: float = DEFAULT_TIME_LIMIT_S,
    progress: Callable[[int, int], None] | bool | None = None,
    command_line: str | None = None,
    merge_gap_s: float | None = None,
    post_window_s: float | None = None,
    train_runs: int = DEFAULT_TRAIN_RUNS,
) -> CampaignResult:
    """Score detectors on recorded data (see :mod:`fddbench.sim.recording` for the format).

    Parameters
    ----------
    recordings : sequence of path
        Data files (``.csv``, ``.parquet``) or folders of them.
    detectors : sequence of str or Contender
        Contenders, as for :func:`~fddbench.run_campaign`.
    model : str, optional
        The scenario (id or TOML file) whose nominal model the detectors get; default: the one
        each recording's sidecar names.
    out, jobs, scheduler, resume, force, time_limit_s, progress, command_line, merge_gap_s, post_window_s
        As :func:`~fddbench.run_campaign`.
    train_runs : int
        For a detector that learns: simulated fault-free training runs of each model's scenario
        (its twins), at the training indices, with the recordings' seed (else the default).

    Returns
    -------
    CampaignResult
        One row per recording and contender. A labelled recording has the detection metrics; an
        unlabelled one (``fault_kind = unlabelled``) its alarms and false-alarm statistics only.

    Raises
    ------
    InputError
        One line for the first bad recording (file, column, row), a missing model, two
        recordings with the same scenario and run, or a sample rate that is not the model's.
    """
    contenders = _check_arguments(detectors, 1, merge_gap_s, post_window_s)
    if not (isinstance(time_limit_s, int | float) and math.isfinite(time_limit_s) and time_limit_s >= 0):
        raise InputError("--time-limit", "", f"expected a finite number of seconds >= 0, got {time_limit_s}")
    protect_self()
    recs = [read_recording(p, i) for i, p in enumerate(find_recordings(list(recordings)))]
    models = _models(recs, model)
    seen: dict[tuple[str, int], Path] = {}
    for r in recs:
        other = seen.setdefault((r.scenario, r.run), r.path)
        if other != r.path:
            raise InputError(
                str(r.path), "run", f"scenario {r.scenario!r} run {r.run} is also {other}",
                "one recording per scenario and run (set 'run' in the sidecars)",
            )  # fmt: skip
    scen = list({sc.sha256 + sc.id: sc for sc in models.values()}.values())
    seeds = {r.seed for r in recs}
    seed = seeds.pop() if len(seeds) == 1 else -1  # the recordings' common seed (compare pairs on it)
    # A detector that learns is fitted on simulated fault-free runs of the models' scenarios.
    contenders, training = fit_contenders(contenders, scen, seed if seed >= 0 else DEFAULT_SEED, train_runs,
                                          time_limit_s)  # fmt: skip
    manifest = build_manifest(
        scen, contenders, seed=seed, runs=len(recs), first_run=0, time_limit_s=time_limit_s,
        merge_gap_s=merge_gap_s, post_window_s=post_window_s, command_line=command_line,
    )  # fmt: skip
    if training is not None:
        manifest["training"] = training
    manifest["recordings"] = [
        {"path": str(r.path), "sha256": r.sha256, "scenario": r.scenario, "run": r.run, "seed": r.seed,
         "fault_kind": r.fault_kind, "fault_time_s": r.fault_time, "truth": r.truth_x is not None,
         "model": models[r.path].id}
        for r in recs
    ]  # fmt: skip
    out_dir = Path(out) if out is not None else None
    done, key = open_results(out_dir, manifest, resume, force)
    settings = (time_limit_s, False, merge_gap_s, post_window_s)
    tasks = []
    for i, r in enumerate(recs):
        missing = tuple(c for c in contenders if (r.scenario, c.name, r.run) not in done)
        if missing:
            ref = RecordingRef(str(r.path), r.sha256, i)
            tasks.append(Task(ScenarioRef.of(models[r.path]), r.run, r.seed, missing, *settings,
                              recording=ref, label=r.scenario))  # fmt: skip
    bar = progress_callback(progress)
    kept, indicators, isolations = _stream_rows(tasks, jobs, scheduler, out_dir, bar, key)
    labels = list(dict.fromkeys(r.scenario for r in recs))
    frame = _final_frame(out_dir, kept, _order(recs, labels, [c.name for c in contenders]))
    del kept
    named = [SimpleNamespace(id=label) for label in labels]
    return _summarise(frame, named, contenders, manifest, out_dir, len(tasks), indicators, isolations)  # type: ignore[arg-type]


def _models(recs: list[Recording], model: str | None) -> dict[Path, Scenario]:
    """Each recording's nominal-model scenario (``model``, else its sidecar's), checked against
    its sample rate."""
    loaded: dict[str, Scenario] = {}
    out: dict[Path, Scenario] = {}
    for r in recs:
        ref = model or r.model
        if ref is None:
            raise InputError(
                str(r.path), "model", "no nominal model: the sidecar names none",
                "--model SCENARIO, or \"model\" in the recording's .json",
            )  # fmt: skip
        if ref not in loaded:
            loaded[ref] = load_scenario(ref)
        sc = loaded[ref]
        period = r.observations.sample_period_s
        if abs(period - sc.sample_period_s) > 1e-6 * sc.sample_period_s:
            raise InputError(
                str(r.path), "t_s", f"sampled every {period:.6g} s; the model {sc.id} expects "
                f"{sc.sample_period_s:.6g} s", "a recording at the model scenario's sample_rate_hz",
            )  # fmt: skip
        out[r.path] = sc
    return out


def _order(recs: list[Recording], labels: list[str], names: list[str]) -> Callable[[str, str, Any], Any]:
    """Rows in the recordings' order, then by contender; None for a row of no recording here."""
    place = {(r.scenario, r.run): (labels.index(r.scenario), r.run) for r in recs}
    order_c = {c: i for i, c in enumerate(names)}

    def order(scenario: str, contender: str, run: str | int) -> tuple[int, int, int] | None:
        at = place.get((scenario, int(run)))
        if at is None or contender not in order_c:
            return None
        return (at[0], at[1], order_c[contender])

    return order
