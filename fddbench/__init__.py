"""fddbench: benchmark harness for model-based fault detection of flight-control actuators.

The pipeline is one stage per sub-package, each importing only the stages below it::

    sim (scenario -> Trial)  ->  detect (plugins)  ->  score (metrics, summaries)  ->  study (campaigns)

Plugins import :mod:`fddbench.detector` only. This namespace is the user API; its names are
imported on first use so that ``import fddbench`` (and the command line's start-up) stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from .detect.checks import run_checks
    from .detect.registry import list_tunings, make_detector
    from .plant.params import TruthDynamics
    from .score.load import export_results, load_results
    from .score.results import Results
    from .sim.recording import Recording, read_recording
    from .sim.scenario import Scenario, draw, load_scenario
    from .sim.simulate import simulate
    from .sim.trial import Observations, Trial, Truth
    from .study.campaign import CampaignResult, Contender, run_campaign
    from .study.campaign.replay import replay
    from .study.compare import compare
    from .study.comparison import compare_contenders, compare_folders
    from .study.robustness import run_scenario_grid
    from .study.sweep import run_sweep

_EXPORTS: dict[str, str] = {
    "Observations": "fddbench.sim.trial",
    "Trial": "fddbench.sim.trial",
    "Truth": "fddbench.sim.trial",
    "TruthDynamics": "fddbench.plant.params",
    "Scenario": "fddbench.sim.scenario",
    "draw": "fddbench.sim.scenario",
    "load_scenario": "fddbench.sim.scenario",
    "simulate": "fddbench.sim.simulate",
    "make_detector": "fddbench.detect.registry",
    "list_tunings": "fddbench.detect.registry",
    "run_checks": "fddbench.detect.checks",
    "compare_contenders": "fddbench.study.comparison",
    "compare_folders": "fddbench.study.comparison",
    "run_sweep": "fddbench.study.sweep",
    "run_scenario_grid": "fddbench.study.robustness",
    "CampaignResult": "fddbench.study.campaign",
    "Contender": "fddbench.study.campaign",
    "run_campaign": "fddbench.study.campaign",
    "compare": "fddbench.study.compare",
    "load_results": "fddbench.score.load",
    "export_results": "fddbench.score.load",
    "Results": "fddbench.score.results",
    "replay": "fddbench.study.campaign.replay",
    "Recording": "fddbench.sim.recording",
    "read_recording": "fddbench.sim.recording",
}

__all__ = [
    "CampaignResult",
    "Contender",
    "Observations",
    "Recording",
    "Results",
    "Scenario",
    "Trial",
    "Truth",
    "TruthDynamics",
    "__version__",
    "compare",
    "compare_contenders",
    "compare_folders",
    "draw",
    "export_results",
    "list_tunings",
    "load_results",
    "load_scenario",
    "make_detector",
    "read_recording",
    "replay",
    "run_campaign",
    "run_checks",
    "run_scenario_grid",
    "run_sweep",
    "simulate",
]


def __getattr__(name: str) -> Any:
    """Import a user-API name from its stage on first access (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'fddbench' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
