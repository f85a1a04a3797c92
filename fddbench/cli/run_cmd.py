"""``fddbench run``: the Monte Carlo campaign, the tool's main job."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

from ..defaults import DEFAULT_RUNS, DEFAULT_SEED, DEFAULT_TRAIN_RUNS
from ..errors import InputError
from .app import app
from .options import (
    SCENARIOS_DEFAULT,
    Detectors,
    Force,
    Jobs,
    Labels,
    MergeGap,
    Out,
    Progress,
    Quiet,
    Scenarios,
    Seed,
    command_line,
    default_out,
    runs_option,
)


def interrupted(out: Path, resumed: bool) -> NoReturn:
    """Ctrl-C of a campaign: one line saying what is kept and how to go on; exit 130."""
    import shlex

    try:
        with (out / "runs.csv").open("rb") as fh:
            kept = max(0, sum(1 for _ in fh) - 1)
    except OSError:
        kept = 0
    again = "fddbench " + shlex.join(sys.argv[1:]) + ("" if resumed else " --resume")
    if "--out" not in sys.argv and "-o" not in sys.argv:
        again += f" --out {shlex.quote(str(out))}"
    typer.echo(f"interrupted: {kept} rows kept in {out}; continue with `{again}`", err=True)
    raise typer.Exit(130)


@app.command("run")
def run_command(
    detector: Detectors = [],  # noqa: B006  (typer copies its defaults)
    tuning: list[str] = typer.Option([], "--tuning", help="DETECTOR=NAME_OR_PATH (repeatable)."),
    set_: list[str] = typer.Option([], "--set", help="DETECTOR.KEY=VALUE tuning override (repeatable)."),
    label: Labels = [],  # noqa: B006  (typer copies its defaults)
    scenario: Scenarios = SCENARIOS_DEFAULT,
    runs: Annotated[int, runs_option("Runs per scenario.")] = DEFAULT_RUNS,
    seed: Seed = DEFAULT_SEED,
    out: Out = None,
    jobs: Jobs = 0,
    resume: bool = typer.Option(False, "--resume", help="Continue the campaign in --out."),
    force: Force = False,
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786."
    ),
    time_limit: float = typer.Option(
        60.0, "--time-limit", min=0.0, help="Per-run detector time limit [s] (0: none)."
    ),
    quiet: Quiet = False,
    fmt: str = typer.Option("table", "--format", help="Summary format: table or json."),
    plot: bool = typer.Option(False, "--plot", help="Also write the campaign figures to OUT/figures."),
    merge_gap: MergeGap = None,
    train_runs: int = typer.Option(
        DEFAULT_TRAIN_RUNS,
        "--train-runs",
        min=1,
        help="Fault-free training runs per flight condition, for detectors that learn (fit).",
    ),
    config: Path | None = typer.Option(
        None,
        "--config",
        help="Campaign file (TOML) with the same keys as these options; the command line wins over it.",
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
    record = None
    if config is not None:
        from .config_file import given_on_command_line, read_campaign_file

        values, record = read_campaign_file(config)
        given = {k for k in values if given_on_command_line(k)}
        chosen = {k: v for k, v in values.items() if k not in given}
        detector, tuning, set_ = (
            chosen.get("detector", detector),
            chosen.get("tuning", tuning),
            chosen.get("set_", set_),
        )
        label, scenario, runs = (
            chosen.get("label", label),
            chosen.get("scenario", scenario),
            chosen.get("runs", runs),
        )
        seed, out, jobs = chosen.get("seed", seed), chosen.get("out", out), chosen.get("jobs", jobs)
        scheduler, time_limit = chosen.get("scheduler", scheduler), chosen.get("time_limit", time_limit)
        merge_gap, train_runs = chosen.get("merge_gap", merge_gap), chosen.get("train_runs", train_runs)
        record["resolved"] = {
            "detector": detector, "tuning": tuning, "set": set_, "label": label, "scenario": scenario,
            "runs": runs, "seed": seed, "out": None if out is None else str(out), "jobs": jobs,
            "scheduler": scheduler, "time_limit": time_limit, "merge_gap": merge_gap,
            "train_runs": train_runs, "from_command_line": sorted(given),
        }  # fmt: skip
    if not detector:
        raise InputError(
            "--detector", "", "no detector given", "--detector ID (repeatable), or detector in --config"
        )
    if resume and out is None:
        raise InputError("--resume", "", "needs --out FOLDER of the campaign to continue")
    contenders = build_contenders(detector, tuning, set_, label)
    out = out or default_out([c.name for c in contenders])
    from ..detect.sandbox.confine import FULL, isolation_level

    if isolation_level() != FULL:  # one line, so nobody takes a weaker sandbox for the full one
        typer.echo(
            f"note: sandbox isolation on this machine: {isolation_level()} (see docs/sandbox.md)", err=True
        )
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
            command_line=command_line(),
            merge_gap_s=merge_gap,
            config=record,
            train_runs=train_runs,
        )
    except KeyboardInterrupt:
        progress.close()
        interrupted(out, resume)
    finally:
        progress.close()
    echo_summary(result, fmt, f"{result.computed_tasks} runs computed, {len(result.runs)} rows")
    if plot:
        from ..study.plots import plot_campaign

        paths = plot_campaign(Path(result.out or out))
        typer.echo(f"figures: {paths[0].parent} ({len(paths)} files)", err=fmt == "json")
    exit_if_failed(result)


def echo_summary(result: Any, fmt: str, done: str) -> None:
    """A campaign's summary (a table, or JSON on stdout) and where its results are."""
    from ..study.terminal import summary_table

    if fmt == "json":
        typer.echo(json.dumps(json.loads(result.summary.to_json(orient="records")), indent=2))
    else:
        typer.echo(summary_table(result.summary))
    typer.echo(f"results: {result.out}  ({done})", err=fmt == "json")


def exit_if_failed(result: Any) -> None:
    """Exit 1, saying where to look, when some run of the campaign failed."""
    if result.failed:
        typer.echo(f"{result.failed} run(s) failed: see status and message in runs.csv", err=True)
        raise typer.Exit(1)
