"""``fddbench new-detector``."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import app


@app.command("new-detector")
def new_detector_command(
    name: str = typer.Argument(..., help="Detector id: lower-case letters, digits and '-'."),
    streaming: bool = typer.Option(False, "--streaming", help="Sample-by-sample (reset/step) skeleton."),
    root: Path = typer.Option(Path("."), "--root", help="Repository root to write into."),
    package: Path | None = typer.Option(
        None, "--package", help="Write an installable external package in this (new or empty) folder instead."
    ),
) -> None:
    """Write a working detector skeleton: module, tuning and test (in-tree, or an external package)."""
    from ..detect.scaffold import entry_point_line, new_detector, new_detector_package

    if package is not None:
        for p in new_detector_package(name, package, streaming):
            typer.echo(f"wrote {p}")
        typer.echo("")
        typer.echo(f"install it:   python -m pip install {package}")
        typer.echo(
            f"check it:     fddbench check-detector {name}   (tunings by name: --tuning {name}=sensitive)"
        )
        return
    written = new_detector(name, root, streaming)
    for p in written:
        typer.echo(f"wrote {p}")
    module = written[0]
    cls = "".join(part.capitalize() for part in name.split("-"))
    typer.echo("")
    typer.echo(f"try it now:   fddbench check-detector {module}:{cls}")
    typer.echo(
        'register it:  add this line under [project.entry-points."fddbench.detectors"] in pyproject.toml,'
    )
    typer.echo(f"              {entry_point_line(name)}")
    typer.echo("              then `python -m pip install -e .` and `fddbench check-detector " + name + "`")
