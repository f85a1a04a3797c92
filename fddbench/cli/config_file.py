"""Campaign files: ``fddbench run --config campaign.toml``, the command line's keys in a file.

A campaign file holds the same keys as the command line, named as its long options (``-`` as
``_``): ``detector``, ``tuning``, ``set`` and ``label`` (lists of strings, as the repeated
options), ``scenario`` (a list), ``runs``, ``seed``, ``jobs`` (integers), ``out`` and
``scheduler`` (strings), ``time_limit`` and ``merge_gap`` (seconds), ``train_runs`` (an
integer). An option given on the
command line wins over the file. Every problem is one line naming the file and the key.

Example::

    detector = ["aekf", "ekf=paper", "aekf=boizot,gamma0=4"]
    scenario = ["addsafe-disconnection", "addsafe-nominal"]
    runs = 200
    seed = 7
    out = "results/my-campaign"
    jobs = 2
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..sim.toml_tables import read_toml_file

#: Key -> (the run command's parameter, the kind of value).
KEYS: dict[str, tuple[str, str]] = {
    "detector": ("detector", "strings"), "tuning": ("tuning", "strings"), "set": ("set_", "strings"),
    "label": ("label", "strings"), "scenario": ("scenario", "strings"), "runs": ("runs", "int"),
    "seed": ("seed", "int"), "jobs": ("jobs", "int"), "out": ("out", "path"),
    "scheduler": ("scheduler", "string"), "time_limit": ("time_limit", "seconds"),
    "merge_gap": ("merge_gap", "seconds"), "train_runs": ("train_runs", "int"),
}  # fmt: skip
_ALLOWED = {"strings": "a list of strings", "int": "an integer >= 0", "path": "a folder name",
            "string": "a string", "seconds": "a number of seconds >= 0"}  # fmt: skip


def read_campaign_file(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run command's parameters a campaign file sets, and its record for the manifest.

    Raises
    ------
    InputError
        An unknown key or a value of the wrong kind (one line naming the file and the key).
    """
    import math

    text, data = read_toml_file(path, "campaign file")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key not in KEYS:
            raise InputError(str(path), key, "unknown key", ", ".join(KEYS))
        param, kind = KEYS[key]
        ok = {
            "strings": isinstance(value, list) and bool(value) and all(isinstance(v, str) for v in value),
            "int": isinstance(value, int) and not isinstance(value, bool) and value >= 0,
            "path": isinstance(value, str) and value != "",
            "string": isinstance(value, str),
            "seconds": isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            and value >= 0,
        }[kind]  # fmt: skip
        if not ok:
            raise InputError(str(path), key, f"{value!r}", _ALLOWED[kind])
        values[param] = Path(value) if kind == "path" else (float(value) if kind == "seconds" else value)
    record = {"path": str(path), "sha256": hashlib.sha256(text.encode()).hexdigest(), "text": text}
    return values, record


def given_on_command_line(param: str) -> bool:
    """Whether the running command's parameter ``param`` was typed on the command line."""
    ctx = None
    # By name, from either click: typer may bring its own copy, with its own ParameterSource.
    for module in ("typer._click.globals", "click.globals"):
        try:
            import importlib

            ctx = importlib.import_module(module).get_current_context(silent=True)
        except ImportError:
            continue
        if ctx is not None:
            break
    return ctx is not None and getattr(ctx.get_parameter_source(param), "name", "") == "COMMANDLINE"
