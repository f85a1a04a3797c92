"""Fault injection: a registry of fault kinds that act on the plant through generic effects.

The simulator core knows only :class:`Effects` (per-sample connection, moving mass, valve
command offset or override, sensor bias, rod jam). A fault kind is a class that fills them, so
new kinds (jamming, runaway, oscillatory, sensor bias) are added here, not in the core.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..plant.params import ActuatorParams
from .distributions import Distribution, parse_distribution
from .tables import Table


@dataclass
class Effects:
    """Per-sample modifiers of the plant, applied over ``[t_k, t_k+1)``.

    Attributes
    ----------
    connection : ndarray of float
        x4 of the truth: 1 connected, 0 disconnected.
    mass : ndarray of float
        Moving mass [kg].
    u_offset : ndarray of float
        Added to the FCC's valve command before saturation.
    u_override : ndarray of float
        Replaces the valve command where not NaN (runaway, hard-over).
    y_bias : ndarray of float
        Added to the measured rod position [m].
    jammed : ndarray of bool
        Rod mechanically locked.
    """

    connection: np.ndarray
    mass: np.ndarray
    u_offset: np.ndarray
    u_override: np.ndarray
    y_bias: np.ndarray
    jammed: np.ndarray

    @classmethod
    def healthy(cls, n: int, actuator: ActuatorParams) -> Effects:
        """No fault: connected, full moving mass, nothing added."""
        return cls(
            connection=np.ones(n),
            mass=np.full(n, actuator.M),
            u_offset=np.zeros(n),
            u_override=np.full(n, np.nan),
            y_bias=np.zeros(n),
            jammed=np.zeros(n, dtype=np.bool_),
        )

    def as_dict(self) -> dict[str, np.ndarray]:
        """Mapping used by the readable reference simulation."""
        return dict(vars(self))


class Fault(ABC):
    """A fault kind read from the ``[fault]`` table of a scenario."""

    kind: ClassVar[str]
    summary: ClassVar[str]

    @classmethod
    @abstractmethod
    def from_table(cls, t: Table) -> Fault:
        """Read and validate the kind's keys."""

    @abstractmethod
    def draw_time(self, rng: np.random.Generator) -> float | None:
        """Onset time [s] for one run, or None for a fault-free run."""

    @abstractmethod
    def apply(self, effects: Effects, active: np.ndarray, actuator: ActuatorParams) -> None:
        """Modify ``effects`` in place on the samples where ``active`` is true."""

    def time_support(self) -> tuple[float, float] | None:
        """Interval of possible onset times, for validation; None when there is no onset."""
        return None


class NoFault(Fault):
    """Fault-free run (for false-alarm statistics)."""

    kind: ClassVar[str] = "none"
    summary: ClassVar[str] = "fault-free"

    @classmethod
    def from_table(cls, t: Table) -> NoFault:
        return cls()

    def draw_time(self, rng: np.random.Generator) -> float | None:
        return None

    def apply(self, effects: Effects, active: np.ndarray, actuator: ActuatorParams) -> None:
        return None


@dataclass(frozen=True)
class Disconnection(Fault):
    """The surface breaks away from the rod: the aero load leaves and the mass drops to the rod's."""

    kind: ClassVar[str] = "disconnection"
    summary: ClassVar[str] = "surface disconnected from the rod (x4: 1 -> 0)"
    time_s: Distribution = Distribution("fixed", 10.0)

    @classmethod
    def from_table(cls, t: Table) -> Disconnection:
        return cls(parse_distribution(t, "time_s", min=0.0))

    def draw_time(self, rng: np.random.Generator) -> float | None:
        return self.time_s.sample(rng)

    def apply(self, effects: Effects, active: np.ndarray, actuator: ActuatorParams) -> None:
        effects.connection[active] = 0.0
        effects.mass[active] = actuator.m_rod

    def time_support(self) -> tuple[float, float] | None:
        return self.time_s.support


FAULTS: dict[str, type[Fault]] = {}


def register_fault(cls: type[Fault]) -> type[Fault]:
    """Add a fault kind to the registry (usable as a class decorator)."""
    if cls.kind in FAULTS:
        raise ValueError(f"fault kind {cls.kind!r} is already registered")
    FAULTS[cls.kind] = cls
    return cls


register_fault(NoFault)
register_fault(Disconnection)


def parse_fault(t: Table) -> Fault:
    """Read the ``[fault]`` table."""
    kind = t.string("kind", choices=FAULTS)
    fault = FAULTS[kind].from_table(t)
    t.check_unknown()
    return fault
