"""``fddbench list detectors|tunings`` and ``fddbench check-detector``."""

from __future__ import annotations

import typer

from ..defaults import DEFAULT_FAULT_FREE_RUNS
from .app import app
from .list_cmd import list_app
from .options import Progress, parse_sets


@list_app.command("detectors")
def list_detectors() -> None:
    """Registered detectors (entry-point group ``fddbench.detectors``) with their tunings."""
    from ..detect.registry import list_tunings, registered

    for did, spec in registered().items():
        cls = spec.load()
        typer.echo(f"{did:<18} {cls.summary}")
        typer.echo(
            f"{'':<18} tunings: {', '.join(list_tunings(did, cls))}   [{spec.target}, {spec.distribution}]"
        )


@list_app.command("tunings")
def list_tunings_command(detector: str | None = typer.Argument(None, help="Only this detector.")) -> None:
    """Tunings of each detector (in-tree, or beside a plugin's module), with their descriptions."""
    from ..detect.registry import load_detector_class, registered, tuning_files
    from ..detect.tuning import read_tuning_file

    ids = [detector] if detector else list(registered())
    for did in ids:
        cls = load_detector_class(did)
        typer.echo(f"{did}:")
        typer.echo(f"  {'default':<12} the {cls.Tuning.__name__} defaults")
        for name, path in sorted(tuning_files(did, cls).items()):
            _, desc, _ = read_tuning_file(path)
            typer.echo(f"  {name:<12} {desc}")


@app.command("check-detector")
def check_detector(
    detector: str = typer.Argument(..., help="Detector id or path/to/file.py:ClassName."),
    tuning: str | None = typer.Option(None, help="Tuning name or TOML path."),
    set_: list[str] | None = typer.Option(None, "--set", help="Tuning override key=value (repeatable)."),
    runs: int = typer.Option(
        DEFAULT_FAULT_FREE_RUNS, "--runs", "-n", min=1, help="Fault-free runs of the false-alarm check."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress line."),
) -> None:
    """Run the contract checks on a detector and report each; exit 1 if any fails."""
    from ..detect.checks import run_checks
    from ..detect.sandbox import DetectorRef, describe

    overrides = parse_sets(set_)
    ref = DetectorRef(detector, tuning, tuple(sorted(overrides.items())))
    describe(ref)  # bad id / tuning / key or a raising constructor: one-line error, exit 2
    progress = Progress("fault-free runs", quiet)
    try:
        results = run_checks(ref, None, runs, progress)
    finally:
        progress.close()
    for r in results:
        mark = "FAIL" if not r.passed else ("WARN" if r.warning else "PASS")
        typer.echo(f"{mark}  {r.name:<24} {r.message}")
    failed = [r.name for r in results if not r.passed]
    if failed:
        typer.echo(f"{len(failed)} of {len(results)} checks failed: {', '.join(failed)}")
        raise typer.Exit(1)
    typer.echo(f"all {len(results)} checks passed")
