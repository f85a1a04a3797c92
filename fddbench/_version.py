"""The package's version: the one source of it (``pyproject.toml`` reads it at build time).

A constant rather than ``importlib.metadata.version("fddbench")``, which scanned the installed
distributions at every import of the package (~30 ms of each CLI call and process start).
"""

__version__ = "0.1.0"
