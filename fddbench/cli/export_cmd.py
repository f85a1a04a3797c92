"""``fddbench export``: a results folder as Parquet (typed columns) for large campaigns."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import app


@app.command("export")
def export_command(
    results: Path = typer.Argument(..., help="Results folder of `fddbench run`."),
    fmt: str = typer.Option("parquet", "--format", help="Output format: parquet (needs pyarrow)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Output folder (default: RESULTS)."),
) -> None:
    """Write runs and summary with their types (boolean, nullable float, categories)."""
    from ..score.load import export_results

    for p in export_results(results, fmt, out):
        typer.echo(f"wrote {p}")
