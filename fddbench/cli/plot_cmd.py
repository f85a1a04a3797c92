"""``fddbench plot run`` and ``fddbench plot campaign``."""

from __future__ import annotations

from pathlib import Path

import typer

from ..defaults import DEFAULT_SEED
from ..errors import InputError
from .app import app

plot_app = typer.Typer(
    help="Figures: one run (the paper's Fig. 1-5) or a campaign.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(plot_app, name="plot")


@plot_app.command("run")
def plot_run_command(
    scenario: str = typer.Option(
        "addsafe-disconnection", "--scenario", "-s", help="Scenario id or TOML path."
    ),
    run: int = typer.Option(0, "--run", min=0, help="Run index."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", min=0, help="Master seed."),
    detector: list[str] = typer.Option(
        ["ekf", "aekf"],
        "--detector",
        "-d",
        help="Detector, or ID=TUNING[,KEY=VALUE...] as in compare (repeatable).",
    ),
    tuning: list[str] = typer.Option([], "--tuning", help="DETECTOR=NAME_OR_PATH (repeatable)."),
    set_: list[str] = typer.Option([], "--set", help="DETECTOR.KEY=VALUE (repeatable)."),
    aekf_q: bool = typer.Option(
        True, "--aekf-q/--no-aekf-q", help="Fig. 3: the EKF run with each A-EKF's Q (default: drawn)."
    ),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="Output folder (default results/figures/SCENARIO-runR-seedS)."
    ),
    svg: bool = typer.Option(False, "--svg", help="Also write SVG."),
    recording: Path | None = typer.Option(
        None,
        "--recording",
        help="A recorded run (see replay) instead of a simulated one; its model: "
        "--scenario when given, else its sidecar's.",
    ),
) -> None:
    """Simulate one trial (or read a recording), run the detectors, write the figures and their data."""
    from ..study.campaign import build_contenders
    from ..study.plots import plot_run

    notes: list[str] = []
    if recording is not None:
        from .config_file import given_on_command_line

        model = scenario if given_on_command_line("scenario") else ""
        if out is None:
            out = Path("results") / "figures" / f"recording-{recording.stem}"
        paths = plot_run(
            model, 0, 0, build_contenders(detector, tuning, set_), out, svg, aekf_q, notes, recording
        )
    else:
        paths = plot_run(
            scenario, run, seed, build_contenders(detector, tuning, set_), out, svg, aekf_q, notes
        )
    for p in paths:
        typer.echo(f"wrote {p}")
    for line in notes:
        typer.echo(f"note: {line}", err=True)


@plot_app.command("campaign")
def plot_campaign_command(
    results: Path = typer.Argument(..., help="Results folder of `fddbench run`."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Output folder (default RESULTS/figures)."),
    param: list[str] = typer.Option(
        ["E_pa"], "--param", help="Sampled parameter for the delay scatter; give two for a delay map."
    ),
    svg: bool = typer.Option(False, "--svg", help="Also write SVG."),
) -> None:
    """Delay distributions, rates with intervals, delay vs a sampled parameter."""
    from ..score.results import PARAMETER_COLUMNS
    from ..study.plots import plot_campaign

    if not (results / "runs.csv").exists() or not (results / "summary.csv").exists():
        raise InputError(str(results), "", "not a results folder (needs runs.csv and summary.csv)")
    allowed = ", ".join(c for c in PARAMETER_COLUMNS if c != "fault_kind")
    if len(param) > 2:
        raise InputError("--param", " ".join(param), "give one or two parameters", allowed)
    for name in param:
        if name not in PARAMETER_COLUMNS or name == "fault_kind":
            raise InputError("--param", name, "not a sampled parameter column", allowed)
    for p in plot_campaign(results, out, param[0], svg, param[1] if len(param) == 2 else None):
        typer.echo(f"wrote {p}")
