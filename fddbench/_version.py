"""The installed distribution's version, without importing the rest of the package."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fddbench")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"
