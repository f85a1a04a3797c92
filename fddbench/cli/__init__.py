"""The ``fddbench`` command line."""

from __future__ import annotations

from .app import app, main

__all__ = ["app", "main"]
