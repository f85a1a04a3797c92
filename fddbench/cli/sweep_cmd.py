"""``fddbench sweep``: a Cartesian grid of tuning values and its Pareto front."""

from __future__ import annotations

import os
from typing import Annotated

import typer

from ..defaults import DEFAULT_SEED
from .app import app
from .options import (
    SCENARIOS_DEFAULT,
    Force,
    Jobs,
    Out,
    Progress,
    Quiet,
    Scenarios,
    Seed,
    command_line,
    default_out,
    runs_option,
)


@app.command("sweep")
def sweep_command(
    detector: str = typer.Option(..., "--detector", "-d", help="Detector id or path."),
    tuning: str | None = typer.Option(None, "--tuning", help="Base tuning name or path."),
    grid: list[str] = typer.Option(
        ..., "--grid", help="KEY=v1,v2 | KEY=linspace(a,b,n) | KEY=logspace(a,b,n)."
    ),
    scenario: Scenarios = SCENARIOS_DEFAULT,
    runs: Annotated[int, runs_option("Runs per scenario and grid point.")] = 20,
    seed: Seed = DEFAULT_SEED,
    jobs: Jobs = 0,
    out: Out = None,
    force: Force = False,
    plot: bool = typer.Option(False, "--plot", help="Write the Pareto-front figure."),
    quiet: Quiet = False,
    max_grid: int = typer.Option(1000, "--max-grid", min=1, help="Largest number of grid points allowed."),
) -> None:
    """Run the Cartesian product of tuning values; mark the Pareto front of (delay p50, FA rate)."""
    from ..study.sweep import run_sweep

    done = run_sweep(
        detector,
        grid,
        scenario,
        tuning=tuning,
        out=out or default_out(["sweep", detector]),
        runs=runs,
        seed=seed,
        jobs=jobs or os.cpu_count(),
        force=force,
        max_grid=max_grid,
        plot=plot,
        progress=Progress("sweep runs", quiet),
        command_line=command_line(),
    )
    typer.echo(done.text)
    for p in done.figures:
        typer.echo(f"wrote {p}")
    typer.echo(f"results: {done.out}")
