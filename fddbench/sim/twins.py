"""Fault-free twins: a scenario without its fault, for false-alarm budgets over its whole envelope.

A fault scenario's twin (``ID:fault-free``) is the same scenario (plant, flight envelope,
command, sensor, turbulence and every Monte Carlo draw, run by run) with its ``[fault]`` table
removed. Thresholds calibrated on the pooled twins of the scenarios a study evaluates meet their
false-alarm budget over every flight condition those scenarios fly, not only the nominal one.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .scenario import Scenario

#: Appended to a scenario's id (or path) to name its fault-free twin.
TWIN_SUFFIX = ":fault-free"


def is_twin(ref: str) -> bool:
    """Whether a scenario reference names a fault-free twin."""
    return str(ref).endswith(TWIN_SUFFIX)


def base_of(ref: str) -> str:
    """The scenario a twin reference derives from (``ref`` itself when it names no twin)."""
    s = str(ref)
    return s[: -len(TWIN_SUFFIX)] if is_twin(s) else s


def fault_free_twin(scenario: Scenario) -> Scenario:
    """``scenario`` without its fault, as ``ID:fault-free`` (a fault-free one is its own twin).

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    Scenario
        The same scenario with a :class:`~fddbench.sim.faults.NoFault`; each run draws the same
        plant, flight point, noise and turbulence as the scenario's run of the same index.
    """
    from .faults import NoFault

    if scenario.fault.kind == "none" or is_twin(scenario.id):
        return scenario
    return replace(
        scenario,
        id=scenario.id + TWIN_SUFFIX,
        description=f"{scenario.description} (fault-free twin: no fault)",
        fault=NoFault(),
    )


def twin_ref(ref: str, scenario: Scenario) -> str:
    """The reference of ``scenario``'s twin: ``ref`` itself when it is fault-free already."""
    return str(ref) if scenario.fault.kind == "none" else base_of(str(ref)) + TWIN_SUFFIX


def condition_key(scenario: Scenario) -> str:
    """What a fault-free run of ``scenario`` depends on: everything but its names and its fault.

    Two scenarios with one key fly the same fault-free runs, draw for draw (the run's streams
    come from the seed and the run index, not from the id): as calibration or held-out
    scenarios they are one, and counting both would count each run twice.
    """
    from .faults import NoFault

    blank = replace(scenario, id="", description="", source="", text="", fault=NoFault())
    return repr(blank)


def distinct_twins(refs: list[str]) -> list[str]:
    """The fault-free twins of ``refs``, one per distinct flight condition (:func:`condition_key`).

    A fault-free scenario of ``refs`` represents its condition before a derived twin of the
    same condition does, so that its evaluation runs also serve as held-out runs.
    """
    from .scenario import load_scenario

    loaded = [(r, load_scenario(r)) for r in refs]
    ordered = [x for x in loaded if x[1].fault.kind == "none"] + [
        x for x in loaded if x[1].fault.kind != "none"
    ]
    chosen: dict[str, str] = {}
    for ref, sc in ordered:
        chosen.setdefault(condition_key(fault_free_twin(sc)), twin_ref(ref, sc))
    return list(chosen.values())
