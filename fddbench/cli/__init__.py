"""The ``fddbench`` command line."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["app", "main"]


def main() -> None:
    """Entry point of ``fddbench`` and ``python -m fddbench`` (see :func:`.app.main`)."""
    if _starts_a_campaign(sys.argv[1:]):
        # Before typer builds the command (~0.4 s, most of it pydantic): the detector sandbox's
        # start-up and first compile overlap it. A refused command stops the sandbox with it.
        from ..detect.sandbox import prestart_sandbox

        prestart_sandbox()
    from .app import main as app_main

    app_main()


def _starts_a_campaign(args: list[str]) -> bool:
    """``run`` as the command, without ``--help``."""
    command = next((a for a in args if not a.startswith("-")), None)
    return command == "run" and "--help" not in args


def __getattr__(name: str) -> Any:
    if name == "app":  # the typer application, imported on first use
        from .app import app

        return app
    raise AttributeError(name)
