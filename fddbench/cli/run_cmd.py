"""``fddbench run``: the Monte Carlo campaign, the tool's main job."""

from __future__ import annotations

import json
import math
import os
import re
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

import typer

from ..defaults import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED
from ..errors import InputError
from .app import app
from .options import Progress


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def summary_table(summary: Any) -> str:
    """Human-readable summary: rates and delays with their 95 % intervals (a rich table)."""
    import pandas as pd

    from ..study.tables import render_table

    def iv(r: dict, key: str, lo: str, hi: str, digits: int = 2) -> str:
        if pd.isna(r.get(key)):
            return "-"
        return f"{_fmt(r[key], digits)} [{_fmt(r[lo], digits)}, {_fmt(r[hi], digits)}]"

    rows = []
    for r in summary.to_dict("records"):
        fails = f" ({int(r['failed_runs'])} failed)" if r["failed_runs"] else ""
        rows.append(
            [
                str(r["scenario"]),
                str(r["contender"]),
                f"{int(r['runs'])}{fails}",
                iv(r, "detection_rate", "detection_rate_lo", "detection_rate_hi"),
                iv(r, "false_alarm_rate", "false_alarm_rate_lo", "false_alarm_rate_hi"),
                iv(r, "false_alarms_per_hour", "false_alarms_per_hour_lo", "false_alarms_per_hour_hi", 1),
                iv(r, "delay_median_s", "delay_median_lo_s", "delay_median_hi_s"),
                _fmt(r["delay_p95_s"]),
            ]
        )
    columns = ["scenario", "contender", "runs", "detection rate", "FA-run rate", "FA episodes/h",
               "delay median [s]", "p95 [s]"]  # fmt: skip
    caption = (
        "rates: share of runs, Wilson 95 % interval; FA episodes per pre-fault flight hour, 95 % "
        "interval resampling whole runs; delay: median over detected runs, bootstrap 95 %"
    )
    return render_table(columns, rows, caption, right=(2, 3, 4, 5, 6, 7))


def default_out(detectors: list[str]) -> Path:
    """``results/<local time>-<contender labels>`` (local wall-clock time, to the second)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", "+".join(Path(d.split(":")[-1]).name for d in detectors))[:60]
    return Path("results") / f"{stamp}-{slug}"


@app.command("run")
def run_command(
    detector: list[str] = typer.Option(
        ..., "--detector", "-d", help="Detector id or path/file.py:Class (repeatable)."
    ),
    tuning: list[str] = typer.Option([], "--tuning", help="DETECTOR=NAME_OR_PATH (repeatable)."),
    set_: list[str] = typer.Option([], "--set", help="DETECTOR.KEY=VALUE tuning override (repeatable)."),
    label: list[str] = typer.Option(
        [], "--label", help="Labels for the contenders in rows, tables and folder names, in --detector order."
    ),
    scenario: list[str] = typer.Option(
        list(DEFAULT_SCENARIOS), "--scenario", "-s", help="Scenario id or TOML path (repeatable)."
    ),
    runs: int = typer.Option(DEFAULT_RUNS, "--runs", "-n", min=1, help="Runs per scenario."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", min=0, help="Master seed."),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="Output folder (default: a new one under results/)."
    ),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Local processes (0: all cores)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the campaign in --out."),
    force: bool = typer.Option(False, "--force", help="Overwrite a non-empty --out."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786."
    ),
    time_limit: float = typer.Option(
        60.0, "--time-limit", min=0.0, help="Per-run detector time limit [s] (0: none)."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    fmt: str = typer.Option("table", "--format", help="Summary format: table or json."),
    plot: bool = typer.Option(False, "--plot", help="Also write the campaign figures to OUT/figures."),
    merge_gap: float | None = typer.Option(
        None, "--merge-gap", min=0.0, help="Alarm-episode merge gap in s (default: the scenario's, 1 s)."
    ),
) -> None:
    """Run a Monte Carlo campaign and write runs.csv, summary.csv and manifest.json."""
    from ..detect.sandbox import prestart_sandbox

    # fddbench.cli.main has started it already; this covers the typer app invoked directly
    # (a no-op when one runs). Its ~1 s start-up overlaps the imports and checks below.
    prestart_sandbox()
    from ..study.campaign import build_contenders, run_campaign

    if fmt not in ("table", "json"):
        raise InputError("--format", "", f"unknown format {fmt!r}", "table, json")
    if resume and out is None:
        raise InputError("--resume", "", "needs --out FOLDER of the campaign to continue")
    contenders = build_contenders(detector, tuning, set_, label)
    out = out or default_out([c.name for c in contenders])
    progress = Progress("runs", quiet)
    try:
        result = run_campaign(
            contenders,
            scenario,
            runs=runs,
            seed=seed,
            jobs=jobs or os.cpu_count(),
            scheduler=scheduler,
            out=out,
            resume=resume,
            force=force,
            time_limit_s=time_limit,
            progress=progress,
            command_line="fddbench " + " ".join(sys.argv[1:]),
            merge_gap_s=merge_gap,
        )
    finally:
        progress.close()
    if fmt == "json":
        typer.echo(json.dumps(json.loads(result.summary.to_json(orient="records")), indent=2))
    else:
        typer.echo(summary_table(result.summary))
    typer.echo(
        f"results: {result.out}  ({result.computed_tasks} runs computed, {len(result.runs)} rows)",
        err=fmt == "json",
    )
    if plot:
        from ..study.plots import plot_campaign

        paths = plot_campaign(Path(result.out or out))
        typer.echo(f"figures: {paths[0].parent} ({len(paths)} files)", err=fmt == "json")
    if result.failed:
        typer.echo(f"{result.failed} run(s) failed: see status and message in runs.csv", err=True)
        raise typer.Exit(1)
