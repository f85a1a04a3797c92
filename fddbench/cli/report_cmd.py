"""``fddbench report RESULTS [--out report.html]``."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import app


@app.command("report")
def report_command(
    results: Path = typer.Argument(..., help="A results folder (of run, compare, sweep or replay)."),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="The page to write (default: RESULTS/report.html)."
    ),
) -> None:
    """Write one self-contained HTML page of a results folder: summary, figures, manifest, failures."""
    from ..report.folder import write_report

    target = write_report(results, out)
    typer.echo(f"report: {target}")
