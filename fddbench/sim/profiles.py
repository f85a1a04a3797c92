"""Rod-position command profiles sent by the flight-control computer.

Each profile is read from the ``[command]`` table of a scenario and turns a sample-time vector
into a commanded rod position ``x_cmd`` [m]. Profiles may draw random phases from the run's
command stream, so a Monte Carlo campaign does not replay a single manoeuvre.
"""

from __future__ import annotations

import csv
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..aot import compiled_unchecked
from .toml_tables import Table


class CommandProfile(ABC):
    """A commanded rod position as a function of time."""

    kind: ClassVar[str]

    @classmethod
    @abstractmethod
    def from_table(cls, t: Table, base_dir: Path) -> CommandProfile:
        """Read and validate the profile's keys."""

    @abstractmethod
    def generate(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Commanded rod position [m] at the sample times ``t`` [s]."""

    def generate_rows(self, t: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        """:meth:`generate` of several runs (each its own generator), one row each."""
        return np.array([self.generate(t, rng) for rng in rngs], dtype=float).reshape(len(rngs), t.size)

    @abstractmethod
    def peak_m(self) -> float:
        """An upper bound of ``|x_cmd|`` [m], used to check the stroke."""


#: The last fade-in computed: (its key, the read-only fade), replaced whole. Every run of a
#: scenario has the same sample times, and the fade took a third of a multisine's time.
_LAST_FADE: list[Any] = [None]


def _fade_in(t: np.ndarray, ramp_s: float) -> np.ndarray:
    """The command's fade-in factor at times ``t`` (read-only; equal for equal times)."""
    key = (ramp_s, t.dtype.str, t.shape, t.tobytes())
    last = _LAST_FADE[0]
    if last is not None and last[0] == key:
        return last[1]
    # A raised-cosine fade-in avoids a valve-saturating step at t = 0.
    if ramp_s <= 0.0:
        fade = np.ones_like(t)
    else:
        s = np.clip(t / ramp_s, 0.0, 1.0)
        fade = 0.5 - 0.5 * np.cos(np.pi * s)
    fade.flags.writeable = False
    _LAST_FADE[0] = (key, fade)
    return fade


#: The last carriers computed: (their key, the read-only sines and cosines), replaced whole.
_LAST_CARRIERS: list[Any] = [None]


def _carriers(t: np.ndarray, frequencies_hz: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``sin(2 pi f t)`` and ``cos(2 pi f t)`` of each frequency, one row each (read-only)."""
    key = (frequencies_hz, t.dtype.str, t.shape, t.tobytes())
    last = _LAST_CARRIERS[0]
    if last is not None and last[0] == key:
        return last[1]
    arg = np.array([2 * np.pi * f * t for f in frequencies_hz]).reshape(len(frequencies_hz), t.size)
    sines, cosines = np.sin(arg), np.cos(arg)
    sines.flags.writeable = cosines.flags.writeable = False
    _LAST_CARRIERS[0] = (key, (sines, cosines))
    return sines, cosines


@dataclass(frozen=True)
class Multisine(CommandProfile):
    """Sum of sines, the default roll-manoeuvre command."""

    kind: ClassVar[str] = "multisine"
    amplitudes_m: tuple[float, ...] = (6e-3, 4e-3, 2.5e-3, 1.5e-3)
    frequencies_hz: tuple[float, ...] = (0.15, 0.4, 0.9, 1.7)
    offset_m: float = 0.0
    random_phase: bool = True
    ramp_s: float = 0.5

    @classmethod
    def from_table(cls, t: Table, base_dir: Path) -> Multisine:
        d = cls()
        amps = tuple(t.numbers("amplitudes_m", list(d.amplitudes_m)))
        freqs = tuple(t.numbers("frequencies_hz", list(d.frequencies_hz)))
        if len(amps) != len(freqs) or not amps:
            raise t.fail("frequencies_hz", "must have as many entries as amplitudes_m (at least one)")
        if any(a < 0 for a in amps):
            raise t.fail("amplitudes_m", "amplitudes must be non-negative", ">= 0")
        if any(f <= 0 for f in freqs):
            raise t.fail("frequencies_hz", "frequencies must be positive", "> 0")
        return cls(
            amps,
            freqs,
            t.number("offset_m", d.offset_m),
            t.boolean("random_phase", d.random_phase),
            t.number("ramp_s", d.ramp_s, min=0.0),
        )

    def generate(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.generate_rows(t, [rng])[0]

    def generate_rows(self, t: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        """:meth:`generate` of several runs at once, one row each (the same numbers).

        ``sin(w t + phase) = sin(w t) cos(phase) + cos(w t) sin(phase)``: the carriers
        ``sin(w t)`` and ``cos(w t)`` are every run's (computed once for the sample times),
        so a run costs multiplications and additions, not a sine per sample and frequency.
        """
        m = len(self.amplitudes_m)
        draws = [rng.uniform(0.0, 2 * np.pi, m) if self.random_phase else np.zeros(m) for rng in rngs]
        phases = np.array(draws).reshape(len(rngs), m)
        sines, cosines = _carriers(t, self.frequencies_hz)
        fade = _fade_in(t, self.ramp_s)
        rows = compiled_unchecked("multisine_rows")
        if rows is not None and t.dtype == np.float64 and t.ndim == 1:
            # The same sum in one pass (its arguments are float64 and C-contiguous; it only
            # reads the cached read-only carriers and fade).
            amps = np.array(self.amplitudes_m, dtype=float)
            return rows(
                float(self.offset_m), fade, amps * np.cos(phases), amps * np.sin(phases), sines, cosines
            )
        x = np.zeros((len(rngs), t.size))
        for j, a in enumerate(self.amplitudes_m):
            x += (a * np.cos(phases[:, j : j + 1])) * sines[j]
            x += (a * np.sin(phases[:, j : j + 1])) * cosines[j]
        return self.offset_m + fade * x

    def peak_m(self) -> float:
        return abs(self.offset_m) + sum(self.amplitudes_m)


@dataclass(frozen=True)
class Doublet(CommandProfile):
    """Repeated doublets: +amplitude for half a period, -amplitude for the other half."""

    kind: ClassVar[str] = "doublet"
    amplitude_m: float = 8e-3
    period_s: float = 2.0
    start_s: float = 1.0
    repeat_s: float = 4.0
    offset_m: float = 0.0

    @classmethod
    def from_table(cls, t: Table, base_dir: Path) -> Doublet:
        d = cls()
        return cls(
            t.number("amplitude_m", d.amplitude_m),
            t.number("period_s", d.period_s, min=0.0, strict_min=True),
            t.number("start_s", d.start_s, min=0.0),
            t.number("repeat_s", d.repeat_s, min=0.0),
            t.number("offset_m", d.offset_m),
        )

    def generate(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        tau = t - self.start_s
        if self.repeat_s > 0:
            tau = np.where(tau >= 0, np.mod(tau, self.repeat_s), tau)
        half = 0.5 * self.period_s
        shape = np.where((tau >= 0) & (tau < half), 1.0, 0.0) - np.where(
            (tau >= half) & (tau < self.period_s), 1.0, 0.0
        )
        return self.offset_m + self.amplitude_m * shape

    def peak_m(self) -> float:
        return abs(self.offset_m) + abs(self.amplitude_m)


@dataclass(frozen=True)
class Hold(CommandProfile):
    """Hold a position, with an optional small dither: the quiet-rod case."""

    kind: ClassVar[str] = "hold"
    position_m: float = 0.0
    dither_m: float = 0.0
    dither_hz: float = 0.5

    @classmethod
    def from_table(cls, t: Table, base_dir: Path) -> Hold:
        d = cls()
        return cls(
            t.number("position_m", d.position_m),
            t.number("dither_m", d.dither_m, min=0.0),
            t.number("dither_hz", d.dither_hz, min=0.0, strict_min=True),
        )

    def generate(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        phase = rng.uniform(0.0, 2 * np.pi)
        return self.position_m + self.dither_m * np.sin(2 * np.pi * self.dither_hz * t + phase)

    def peak_m(self) -> float:
        return abs(self.position_m) + self.dither_m


@dataclass(frozen=True)
class CsvProfile(CommandProfile):
    """A profile read from a CSV file with columns ``t_s`` and ``x_cmd_m``, linearly interpolated."""

    kind: ClassVar[str] = "csv"
    path: str = ""
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def from_table(cls, t: Table, base_dir: Path) -> CsvProfile:
        rel = t.string("path")
        path = (base_dir / rel).resolve()
        if not path.is_file():
            raise t.fail("path", f"file not found: {path}")
        try:
            with path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
            ts = np.array([float(r["t_s"]) for r in rows])
            xs = np.array([float(r["x_cmd_m"]) for r in rows])
        except (KeyError, ValueError, TypeError) as exc:
            raise t.fail("path", f"{path.name} needs numeric columns t_s and x_cmd_m ({exc})") from None
        for column, values in (("t_s", ts), ("x_cmd_m", xs)):
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:  # row numbers as a spreadsheet shows them (the header is row 1)
                raise t.fail("path", f"{path.name}: {column} is not a finite number at row {bad[0] + 2}")
        if len(ts) < 2 or np.any(np.diff(ts) <= 0):
            raise t.fail("path", f"{path.name}: t_s must be increasing with at least two rows")
        return cls(str(path), ts, xs)

    def generate(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return np.interp(t, self.t_s, self.x_m)

    def peak_m(self) -> float:
        return float(np.max(np.abs(self.x_m)))


PROFILES: dict[str, type[CommandProfile]] = {p.kind: p for p in (Multisine, Doublet, Hold, CsvProfile)}


def parse_profile(t: Table, base_dir: Path) -> CommandProfile:
    """Read the ``[command]`` table."""
    kind = t.string("kind", "multisine", choices=PROFILES)
    profile = PROFILES[kind].from_table(t, base_dir)
    t.check_unknown()
    return profile
