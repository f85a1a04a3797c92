"""``fddbench replay LOG_OR_DIR... -d aekf [-d ...] [--model SCENARIO]``."""

from __future__ import annotations

import os
from pathlib import Path

import typer

from ..defaults import DEFAULT_TRAIN_RUNS
from .app import app
from .options import Detectors, Force, Jobs, Labels, MergeGap, Out, Progress, Quiet, command_line, default_out


@app.command("replay")
def replay_command(
    recordings: list[Path] = typer.Argument(..., help="Recordings (.csv, .parquet) or folders of them."),
    detector: Detectors = ["aekf"],  # noqa: B006  (typer copies its defaults)
    tuning: list[str] = typer.Option([], "--tuning", help="DETECTOR=NAME_OR_PATH (repeatable)."),
    set_: list[str] = typer.Option([], "--set", help="DETECTOR.KEY=VALUE tuning override (repeatable)."),
    label: Labels = [],  # noqa: B006
    model: str | None = typer.Option(
        None, "--model", "-m", help="Scenario (id or TOML) of the nominal model (default: each sidecar's)."
    ),
    out: Out = None,
    jobs: Jobs = 0,
    resume: bool = typer.Option(False, "--resume", help="Continue the replay in --out."),
    force: Force = False,
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
    time_limit: float = typer.Option(60.0, "--time-limit", min=0.0, help="Per run and detector [s]."),
    merge_gap: MergeGap = None,
    train_runs: int = typer.Option(
        DEFAULT_TRAIN_RUNS,
        "--train-runs",
        min=1,
        help="Simulated fault-free training runs per model scenario, for detectors that learn.",
    ),
    fmt: str = typer.Option("table", "--format", help="Summary as a table or json."),
    quiet: Quiet = False,
) -> None:
    """Score detectors on recorded data: the same sandbox, rows and summary as run."""
    from ..errors import InputError
    from ..study.campaign import build_contenders
    from ..study.campaign.replay import replay
    from .run_cmd import echo_summary, exit_if_failed, interrupted

    if fmt not in ("table", "json"):
        raise InputError("--format", "", f"unknown format {fmt!r}", "table, json")
    if resume and out is None:
        raise InputError("--resume", "", "needs --out FOLDER of the replay to continue")
    contenders = build_contenders(detector, tuning, set_, label)
    out = out or default_out(["replay", *[c.name for c in contenders]])
    progress = Progress("recordings", quiet)
    try:
        result = replay(
            [str(p) for p in recordings], contenders, model=model, out=out, jobs=jobs or os.cpu_count(),
            scheduler=scheduler, resume=resume, force=force, time_limit_s=time_limit, progress=progress,
            command_line=command_line(), merge_gap_s=merge_gap, train_runs=train_runs,
        )  # fmt: skip
    except KeyboardInterrupt:
        progress.close()
        interrupted(out, resume)
    finally:
        progress.close()
    unlabelled = int((result.runs["fault_kind"].astype(str) == "unlabelled").sum())
    note = f", {unlabelled} rows of unlabelled recordings (alarms only)" if unlabelled else ""
    echo_summary(result, fmt, f"{result.computed_tasks} recordings computed, {len(result.runs)} rows{note}")
    exit_if_failed(result)
