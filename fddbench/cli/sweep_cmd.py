"""``fddbench sweep``: a Cartesian grid of tuning values and its Pareto front."""

from __future__ import annotations

import os
from typing import Annotated, Any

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
    detector: list[str] = typer.Option(
        ..., "--detector", "-d", help="Detector (with --grid: one) or contenders DETECTOR[=TUNING][,K=V]."
    ),
    tuning: str | None = typer.Option(None, "--tuning", help="Base tuning name or path (with --grid)."),
    grid: list[str] = typer.Option(
        [], "--grid", help="Tuning grid: KEY=v1,v2 | KEY=linspace(a,b,n) | KEY=logspace(a,b,n)."
    ),
    scenario_grid: list[str] = typer.Option(
        [],
        "--scenario-grid",
        help="Scenario-key grid (a robustness study), e.g. sensor.position_noise_m=2e-5,4e-5.",
    ),
    scenario: Scenarios = SCENARIOS_DEFAULT,
    runs: Annotated[int, runs_option("Runs per scenario and grid point.")] = 20,
    seed: Seed = DEFAULT_SEED,
    jobs: Jobs = 0,
    out: Out = None,
    force: Force = False,
    plot: bool = typer.Option(False, "--plot", help="Write the figure (Pareto front, or metrics vs key)."),
    quiet: Quiet = False,
    max_grid: int = typer.Option(1000, "--max-grid", min=1, help="Largest number of grid points allowed."),
) -> None:
    """Sweep a grid: of tuning values (--grid: the Pareto front of delay and false alarms) or of
    scenario keys (--scenario-grid: each contender's rates and delay at every point)."""
    from ..errors import InputError

    if bool(grid) == bool(scenario_grid):
        raise InputError(
            "--grid", "", "give either --grid (tuning values) or --scenario-grid (scenario keys)"
        )
    common: dict[str, Any] = dict(
        runs=runs,
        seed=seed,
        jobs=jobs or os.cpu_count(),
        force=force,
        max_grid=max_grid,
        plot=plot,
        # A task is one trial (a scenario's run) on which every grid point's contender runs.
        progress=Progress("sweep trials", quiet),
        command_line=command_line(),
    )
    done: Any
    if scenario_grid:
        from ..study.robustness import run_scenario_grid

        done = run_scenario_grid(
            detector, scenario_grid, scenario, out=out or default_out(["robustness", *detector]), **common
        )
    else:
        from ..study.sweep import run_sweep

        if len(detector) != 1:
            raise InputError("--detector", " ".join(detector), "--grid sweeps one detector's tuning")
        done = run_sweep(
            detector[0],
            grid,
            scenario,
            tuning=tuning,
            out=out or default_out(["sweep", detector[0]]),
            **common,
        )
    typer.echo(done.text)
    points = len(done.frame.drop_duplicates(subset=list(done.keys)))
    per_point = len(done.frame) // max(1, points)  # contenders per point (one with --grid)
    bases = len(scenario)
    typer.echo(
        f"{points} grid points x {bases} scenario(s) x {runs} runs: {points * bases * runs * per_point} "
        f"detector runs on {bases * runs if not scenario_grid else points * bases * runs} trials"
    )
    for p in done.figures:
        typer.echo(f"wrote {p}")
    typer.echo(f"results: {done.out}")
