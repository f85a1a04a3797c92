"""``fddbench compare``: paired differences of contenders on the same seeds, or of result folders."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from ..defaults import DEFAULT_RUNS, DEFAULT_SEED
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


@app.command("compare")
def compare_command(
    results: list[Path] = typer.Argument(
        None, help="Existing result folders to compare (instead of --detector)."
    ),
    detector: Detectors = [],  # noqa: B006  (typer copies its defaults)
    label: Labels = [],  # noqa: B006
    scenario: Scenarios = SCENARIOS_DEFAULT,
    runs: Annotated[int, runs_option("Evaluation runs per scenario.")] = DEFAULT_RUNS,
    seed: Seed = DEFAULT_SEED,
    jobs: Jobs = 0,
    out: Out = None,
    force: Force = False,
    calibrate_far: float | None = typer.Option(
        None,
        "--calibrate-far",
        min=0.0,
        max=1.0,
        help="Calibrate each contender's threshold to this false-alarm run rate.",
    ),
    calibration_runs: int = typer.Option(
        100, "--calibration-runs", min=1, help="Fault-free calibration runs."
    ),
    calibration_scenario: str = typer.Option(
        "addsafe-nominal", "--calibration-scenario", help="Fault-free scenario."
    ),
    plot: bool = typer.Option(False, "--plot", help="Write trade-off curves (with --calibrate-far)."),
    merge_gap: MergeGap = None,
    quiet: Quiet = False,
) -> None:
    """Run contenders on the same seeds (or read result folders) and test their paired differences."""
    from ..study.calibration import CalibrationError
    from ..study.campaign import build_contenders
    from ..study.compare import format_compare
    from ..study.comparison import compare_contenders, compare_folders
    from ..study.terminal import summary_table

    if results and detector:
        raise InputError("compare", "", "give result folders or --detector contenders, not both")
    if results:
        if calibrate_far is not None:
            raise InputError(
                "--calibrate-far", "", "needs the indicators: run the contenders with --detector"
            )
        done = compare_folders(results, out or default_out(["compare"]))
    else:
        contenders = build_contenders(detector, labels=label)
        try:
            done = compare_contenders(
                contenders,
                scenario,
                out=out or default_out(["compare", *(c.name for c in contenders)]),
                runs=runs,
                seed=seed,
                jobs=jobs or os.cpu_count(),
                force=force,
                calibrate_far=calibrate_far,
                calibration_runs=calibration_runs,
                calibration_scenario=calibration_scenario,
                merge_gap_s=merge_gap,
                plot=plot,
                progress=lambda what: Progress(what, quiet),
                command_line=command_line(),
            )
        except CalibrationError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(1) from None
    for p in done.figures:
        typer.echo(f"wrote {p}")
    typer.echo(summary_table(done.summary))
    typer.echo("")
    typer.echo(format_compare(done.table))
    typer.echo(f"results: {done.out}")
