"""``fddbench leaderboard [--check]``."""

from __future__ import annotations

import os
import time
from pathlib import Path

import typer

from .app import app
from .options import Progress


@app.command("leaderboard")
def leaderboard_command(
    check_only: bool = typer.Option(
        False, "--check", help="Fail (exit 1) when the committed files are stale."
    ),
    suite: Path = typer.Option(Path("leaderboard/suite.toml"), "--suite", help="Suite file."),
    out: Path | None = typer.Option(
        None,
        "--out",
        "-o",
        help="Folder for the files (default: the suite's folder); a file the "
        "leaderboard did not write is never overwritten.",
    ),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Local processes (0: all cores)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run the leaderboard suite; write (or check) results.csv, results.json, README.md, index.html."""
    from ..study.leaderboard import check, generate, load_suite

    s = load_suite(suite)
    board = out if out is not None else s.path.parent
    if not check_only:
        from ..study.leaderboard.check import refuse_foreign_files

        refuse_foreign_files(board)  # before the runs, not after them
    progress = Progress("leaderboard runs", quiet)
    t0 = time.perf_counter()
    try:
        if check_only:
            problems = check(s, board, jobs or os.cpu_count(), progress)
        else:
            generate(s, board, jobs or os.cpu_count(), progress=progress)
            problems = []
    finally:
        progress.close()
    elapsed = time.perf_counter() - t0
    if problems:
        typer.echo(
            f"leaderboard is stale ({len(problems)} differences); run `fddbench leaderboard` and commit:"
        )
        for p in problems[:200]:
            typer.echo(f"  {p}")
        raise typer.Exit(1)
    if check_only:
        typer.echo(
            f"{board / 'results.csv'}, results.json, README.md and index.html up to date ({elapsed:.0f} s)"
        )
    else:
        typer.echo(
            f"{board / 'results.csv'}, results.json, README.md and index.html regenerated, and cost.md "
            f"measured ({elapsed:.0f} s)"
        )
