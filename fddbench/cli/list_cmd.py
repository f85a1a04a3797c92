"""``fddbench list``: what scenarios, detectors and tunings exist."""

from __future__ import annotations

import typer

from .app import app

list_app = typer.Typer(
    help="List scenarios, fault kinds, detectors or tunings.", no_args_is_help=True, rich_markup_mode=None
)
app.add_typer(list_app, name="list")


@list_app.command("scenarios")
def list_scenarios() -> None:
    """Built-in scenarios: fault kind, duration, truth (matched: the paper's model; realistic:
    with truth-only dynamics) and description."""
    from ..sim.scenario import builtin_scenarios, load_scenario

    ids = sorted(builtin_scenarios())
    width = max(map(len, ids)) + 1
    for sid in ids:
        sc = load_scenario(sid)
        truth = "realistic" if sc.truth_model.realistic else "matched"
        typer.echo(f"{sid:<{width}} {sc.fault.kind:<14} {sc.duration_s:5.1f} s  {truth:<9}  {sc.description}")


@list_app.command("faults")
def list_faults() -> None:
    """Fault kinds: summary and keys with units (every key is a number or a distribution)."""
    from ..sim.faults import FAULTS

    for kind, cls in FAULTS.items():
        typer.echo(f"{kind:<14} {cls.summary}")
        if kind == "none":
            continue
        typer.echo("    time_s [s]: onset (number or distribution), moved to the next sample")
        for line in cls.describe_keys(cls()):
            typer.echo(f"    {line}")
