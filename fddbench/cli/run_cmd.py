"""``fddbench run``: the Monte Carlo campaign, the tool's main job."""

from __future__ import annotations

import json
import math
import os
import re
import sys
from datetime import datetime
from pathlib import Path

import pandas as pd
import typer

from ..errors import InputError
from ..study.campaign import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED, build_contenders, run_campaign
from .app import app
from .options import Progress


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def summary_table(summary: pd.DataFrame) -> str:
    """Human-readable summary: rates and delays with their 95 % intervals."""
    lines = []
    header = (
        f"{'scenario':<24} {'contender':<22} {'runs':>4}  {'detection rate':<20} {'FA-run rate':<20} "
        f"{'FA episodes/h':<20} {'delay median [s]':<20} {'p95 [s]':>7}"
    )
    lines.append(header)
    lines.append("-" * len(header))
    for r in summary.to_dict("records"):
        det = (
            f"{_fmt(r['detection_rate'])} [{_fmt(r['detection_rate_lo'])}, {_fmt(r['detection_rate_hi'])}]"
            if not pd.isna(r["detection_rate"])
            else "-"
        )
        lo, hi = _fmt(r["false_alarm_rate_lo"]), _fmt(r["false_alarm_rate_hi"])
        fa = f"{_fmt(r['false_alarm_rate'])} [{lo}, {hi}]"
        fah = (
            f"{_fmt(r['false_alarms_per_hour'], 1)} [{_fmt(r['false_alarms_per_hour_lo'], 1)}, "
            f"{_fmt(r['false_alarms_per_hour_hi'], 1)}]"
            if not pd.isna(r["false_alarms_per_hour"])
            else "-"
        )
        dm = (
            f"{_fmt(r['delay_median_s'])} [{_fmt(r['delay_median_lo_s'])}, {_fmt(r['delay_median_hi_s'])}]"
            if not pd.isna(r["delay_median_s"])
            else "-"
        )
        fails = f" ({int(r['failed_runs'])} failed)" if r["failed_runs"] else ""
        lines.append(
            f"{r['scenario']:<24} {r['contender']:<22} {int(r['runs']):>4}  {det:<20} {fa:<20} "
            f"{fah:<20} {dm:<20} {_fmt(r['delay_p95_s']):>7}{fails}"
        )
    lines.append(
        "rates: share of runs, Wilson 95 % interval; FA episodes per pre-fault flight hour, 95 % "
        "interval resampling whole runs; delay: median over detected runs, bootstrap 95 %"
    )
    return "\n".join(lines)


def default_out(detectors: list[str]) -> Path:
    """``results/<UTC time>-<detectors>``."""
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
    if fmt not in ("table", "json"):
        raise InputError("--format", "", f"unknown format {fmt!r}", "table, json")
    if resume and out is None:
        raise InputError("--resume", "", "needs --out FOLDER of the campaign to continue")
    contenders = build_contenders(detector, tuning, set_)
    out = out or default_out(detector)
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

        paths = plot_campaign(result.out)
        typer.echo(f"figures: {paths[0].parent} ({len(paths)} files)", err=fmt == "json")
    if result.failed:
        typer.echo(f"{result.failed} run(s) failed: see status and message in runs.csv", err=True)
        raise typer.Exit(1)
