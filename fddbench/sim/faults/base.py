"""What a fault kind is: keys with units and distributions, a draw per run, generic plant effects.

The simulator core knows only :class:`Effects`. A kind fills them from its drawn values, so a new
kind is one new module in this package and the core does not change.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from ..distributions import Distribution, parse_distribution
from ..toml_tables import Table


@dataclass
class Effects:
    """Per-sample modifiers of the plant and sensor, applied over ``[t_k, t_k+1)``.

    Attributes
    ----------
    connection : ndarray of float
        x4 of the truth: 1 connected, 0 disconnected.
    mass : ndarray of float
        Moving mass [kg].
    u_offset : ndarray of float
        Added to the FCC's valve command before saturation.
    u_override : ndarray of float
        Replaces the valve command where not NaN (runaway, solid oscillation).
    y_bias : ndarray of float
        Added to the measured rod position [m].
    jammed : ndarray of bool
        Rod mechanically locked.
    leak_factor : ndarray of float
        Multiplies the internal leakage L.
    supply : ndarray of float
        Supply pressure as a fraction of the nominal Ps.
    y_hold : ndarray of bool
        The position sensor is stuck: it repeats its previous reading.
    """

    connection: np.ndarray
    mass: np.ndarray
    u_offset: np.ndarray
    u_override: np.ndarray
    y_bias: np.ndarray
    jammed: np.ndarray
    leak_factor: np.ndarray
    supply: np.ndarray
    y_hold: np.ndarray

    @classmethod
    def healthy(cls, n: int, actuator: ActuatorParams) -> Effects:
        """No fault: connected, full moving mass, nothing added."""
        return cls(**{name: block[0] for name, block in cls.healthy_rows(n, [actuator]).items()})

    @staticmethod
    def healthy_rows(n: int, actuators: list[ActuatorParams]) -> dict[str, np.ndarray]:
        """:meth:`healthy` of several runs, each field a ``(runs, n)`` block (a row per run)."""
        k = len(actuators)
        mass = np.empty((k, n))
        mass[:] = np.array([a.M for a in actuators], dtype=float)[:, None]
        return {
            "connection": np.ones((k, n)),
            "mass": mass,
            "u_offset": np.zeros((k, n)),
            "u_override": np.full((k, n), np.nan),
            "y_bias": np.zeros((k, n)),
            "jammed": np.zeros((k, n), dtype=np.bool_),
            "leak_factor": np.ones((k, n)),
            "supply": np.ones((k, n)),
            "y_hold": np.zeros((k, n), dtype=np.bool_),
        }

    def as_dict(self) -> dict[str, np.ndarray]:
        """Mapping used by the readable reference simulation."""
        return dict(vars(self))


@dataclass(frozen=True)
class Key:
    """A numeric key of a fault kind: its unit, meaning, default and bounds."""

    name: str
    unit: str
    summary: str
    default: float | None = None
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class FaultDraw:
    """One run's fault: onset on the sample grid (None: fault-free) and the drawn values."""

    kind: str
    time_s: float | None
    values: dict[str, float] = field(default_factory=dict)

    @property
    def magnitude(self) -> float | None:
        """The kind's main value (its first key), for the ``fault_magnitude`` column."""
        return next(iter(self.values.values()), None)


@dataclass(frozen=True)
class Fault(ABC):
    """A fault kind read from the ``[fault]`` table of a scenario.

    Subclasses declare ``kind``, ``summary`` and ``keys`` (each a number or a distribution in
    the file) and implement :meth:`apply`. ``time_s`` (the onset) is common to every kind.
    """

    kind: ClassVar[str]
    summary: ClassVar[str]
    keys: ClassVar[tuple[Key, ...]] = ()
    time_s: Distribution = Distribution("fixed", 10.0)
    values: dict[str, Distribution] = field(default_factory=dict)

    @classmethod
    def from_table(cls, t: Table) -> Fault:
        """Read the onset and every numeric key; kinds with text keys extend this."""
        time_s = parse_distribution(t, "time_s", min=0.0)
        values = {
            k.name: parse_distribution(t, k.name, min=k.min, max=k.max, default=k.default) for k in cls.keys
        }
        return cls(time_s=time_s, values=values, **cls._text_keys(t))

    @classmethod
    def _text_keys(cls, t: Table) -> dict:
        return {}

    def draw(self, rng: np.random.Generator, sample_rate_hz: float, n_samples: int) -> FaultDraw:
        """Onset (moved to the first sample at or after the drawn time) and values of one run."""
        t_f = self.time_s.sample(rng)
        k = math.ceil(t_f * sample_rate_hz - 1e-9)
        t_f = min(k, n_samples - 1) / sample_rate_hz
        values = {k.name: float(self.values[k.name].sample(rng)) for k in self.keys}
        return FaultDraw(self.kind, t_f, {**values, **self.draw_extra(rng)})

    def draw_extra(self, rng: np.random.Generator) -> dict[str, float]:
        """Values drawn from text keys (e.g. a random runaway direction); none by default."""
        return {}

    @abstractmethod
    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        """Modify ``effects`` in place from sample ``k0`` (the onset) on, with drawn values ``v``."""

    def time_support(self) -> tuple[float, float] | None:
        """Interval of possible onset times, for validation; None when there is no onset."""
        return self.time_s.support

    def check(self, sample_rate_hz: float) -> tuple[str, str, str] | None:
        """(key, problem, allowed) when a value does not suit the scenario's sampling, else None."""
        return None

    def describe_keys(self) -> list[str]:
        """``name [unit]: summary`` of each key, for ``fddbench list faults``."""
        return [f"{k.name} [{k.unit}]: {k.summary}" for k in self.keys]


@dataclass(frozen=True)
class NoFault(Fault):
    """Fault-free run (for false-alarm statistics)."""

    kind: ClassVar[str] = "none"
    summary: ClassVar[str] = "fault-free"

    @classmethod
    def from_table(cls, t: Table) -> NoFault:
        return cls()

    def draw(self, rng: np.random.Generator, sample_rate_hz: float, n_samples: int) -> FaultDraw:
        return FaultDraw(self.kind, None)

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        return None

    def time_support(self) -> tuple[float, float] | None:
        return None
