"""Typer application and the error boundary shared by every command."""

from __future__ import annotations

import sys

import typer

from ..errors import InputError

app = typer.Typer(
    name="fddbench",
    help="Benchmark harness for model-based fault detection of flight-control actuators.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def main() -> None:
    """Entry point: bad input is one line on stderr and exit code 2, never a traceback."""
    from . import (  # noqa: F401  (registers the commands)
        compare_cmd,
        detectors_cmd,
        leaderboard_cmd,
        list_cmd,
        plot_cmd,
        run_cmd,
        scaffold_cmd,
        simulate_cmd,
    )

    try:
        app()
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
