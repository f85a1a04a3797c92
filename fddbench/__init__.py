"""fddbench: benchmark harness for model-based fault detection of flight-control actuators."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .scenario import Scenario, draw, load_scenario
from .simulate import simulate
from .trial import Observations, Trial, Truth

try:
    __version__ = version("fddbench")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"

__all__ = [
    "Observations",
    "Scenario",
    "Trial",
    "Truth",
    "__version__",
    "draw",
    "load_scenario",
    "simulate",
]
