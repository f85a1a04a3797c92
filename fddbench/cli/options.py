"""What commands share: the campaign options, ``--set key=value``, progress, the output folder.

The options of a campaign (``--scenario``, ``--runs``, ``--seed``, ``--jobs``, ``--out``,
``--force``, ``--quiet``, ``--merge-gap``) are declared once here, as annotated types, so that
``run``, ``compare`` and ``sweep`` spell and document them alike.
"""

from __future__ import annotations

import re
import sys
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from ..defaults import DEFAULT_SCENARIOS
from ..errors import InputError
from ..study.progress import Progress  # noqa: F401  (the commands import it from here)

CONTENDER_HELP = "Contender DETECTOR[=TUNING][,KEY=VALUE...]: an id or path/file.py:Class (repeatable)."

Detectors = Annotated[list[str], typer.Option("--detector", "-d", help=CONTENDER_HELP)]
Labels = Annotated[
    list[str],
    typer.Option("--label", help="Labels for the contenders in rows and tables, in --detector order."),
]
Scenarios = Annotated[
    list[str], typer.Option("--scenario", "-s", help="Scenario id or TOML path (repeatable).")
]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Master seed.")]
Jobs = Annotated[int, typer.Option("--jobs", "-j", min=0, help="Local processes (0: all cores).")]
Out = Annotated[
    Path | None, typer.Option("--out", "-o", help="Output folder (default: a new one under results/).")
]
Force = Annotated[bool, typer.Option("--force", help="Overwrite a non-empty --out.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
MergeGap = Annotated[
    float | None,
    typer.Option("--merge-gap", min=0.0, help="Alarm-episode merge gap in s (default: the scenario's, 1 s)."),
]
#: The default of ``--scenario``.
SCENARIOS_DEFAULT = list(DEFAULT_SCENARIOS)


def runs_option(help_text: str) -> Any:
    """``--runs / -n`` (at least 1) with its own help text per command."""
    from ..defaults import MAX_RUNS

    return typer.Option("--runs", "-n", min=1, max=MAX_RUNS, help=help_text)


def command_line() -> str:
    """The command as typed, for the manifest."""
    return "fddbench " + " ".join(sys.argv[1:])


def default_out(labels: list[str]) -> Path:
    """``results/<local time>-<labels>`` (local wall-clock time, to the second).

    Parameters
    ----------
    labels : list of str
        The command and its contenders' labels, joined with ``+`` (file paths by their name).

    Returns
    -------
    Path
    """
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", "+".join(Path(d.split(":")[-1]).name for d in labels))[:60]
    return Path("results") / f"{stamp}-{slug}"


def parse_sets(items: list[str] | None, option: str = "--set") -> dict[str, str]:
    """``["key=value", ...]`` -> ``{key: value}`` (values stay strings; the tuning coerces them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(option, item, "expected key=value")
        out[key.strip()] = value.strip()
    return out
