"""The ``[flight]`` table: one flight point, or an envelope drawn per run (distributions or a grid).

Altitude gives density and speed of sound through the ISA troposphere/tropopause model, so an
envelope can be written as flight levels and Mach numbers::

    [flight]
    altitude_ft = { dist = "uniform", low = 10000, high = 39000 }
    mach = { dist = "uniform", low = 0.45, high = 0.78 }
    alpha_deg = 2.5

or as a grid whose points the runs take in turn (run ``i`` uses point ``i mod N``)::

    [flight.grid]
    altitude_ft = [10000, 25000, 39000]
    mach = [0.5, 0.78]
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..plant.params import FlightPoint
from .distributions import Distribution, parse_distribution
from .toml_tables import Table

FT = 0.3048
_G, _R, _GAMMA = 9.80665, 287.05287, 1.4
_T0, _P0, _LAPSE, _H_TROPO = 288.15, 101325.0, 0.0065, 11000.0
ENVELOPE_KEYS = ("altitude_ft", "mach", "v_mps", "alpha_deg")
#: ISA below 20 km (troposphere and the isothermal layer above it).
MAX_ALTITUDE_FT = 65000.0


def isa(altitude_m: float) -> tuple[float, float]:
    """ISA density [kg/m^3] and speed of sound [m/s] at a geopotential altitude below 20 km."""
    if altitude_m <= _H_TROPO:
        temp = _T0 - _LAPSE * altitude_m
        pressure = _P0 * (temp / _T0) ** (_G / (_LAPSE * _R))
    else:
        temp = _T0 - _LAPSE * _H_TROPO
        p11 = _P0 * (temp / _T0) ** (_G / (_LAPSE * _R))
        pressure = p11 * math.exp(-_G * (altitude_m - _H_TROPO) / (_R * temp))
    return pressure / (_R * temp), math.sqrt(_GAMMA * _R * temp)


@dataclass(frozen=True)
class FlightEnvelope:
    """Flight points drawn per run: each key a distribution, or a grid of points.

    Keys are ``altitude_ft`` (density by ISA), ``mach`` (needs an altitude for the speed of
    sound) or ``v_mps``, and ``alpha_deg``; a key that is absent keeps the reference point's value.
    """

    values: dict[str, Distribution]
    grid: tuple[dict[str, float], ...] = ()

    def point(self, base: FlightPoint, run: int, rng: np.random.Generator) -> FlightPoint:
        """The flight point of run ``run`` (the grid's point ``run mod N``, or a draw)."""
        v = dict(self.grid[run % len(self.grid)]) if self.grid else {}
        for key in ENVELOPE_KEYS:  # a fixed order, so adding a key changes only its own draw
            if key in self.values:
                v[key] = float(self.values[key].sample(rng))
        return flight_point(v, base)


def flight_point(v: dict[str, float], base: FlightPoint) -> FlightPoint:
    """A flight point from envelope values over ``base``."""
    rho, V = base.rho, base.V
    if "altitude_ft" in v:
        rho, sound = isa(v["altitude_ft"] * FT)
        if "mach" in v:
            V = v["mach"] * sound
    if "v_mps" in v:
        V = v["v_mps"]
    alpha = math.radians(v["alpha_deg"]) if "alpha_deg" in v else base.alpha
    return FlightPoint(rho=rho, V=V, alpha=alpha, p=base.p)


_BOUNDS = {"altitude_ft": (0.0, MAX_ALTITUDE_FT), "mach": (0.05, 0.95), "v_mps": (10.0, 340.0),
           "alpha_deg": (-30.0, 30.0)}  # fmt: skip


#: Most points a ``[flight.grid]`` may have (the runs take them in turn).
MAX_GRID_POINTS = 10_000


def parse_flight(t: Table) -> tuple[FlightPoint, FlightEnvelope | None]:
    """The reference flight point and, when any key varies per run, the envelope."""
    d = FlightPoint()
    varying = {k for k in ENVELOPE_KEYS if isinstance(t.data.get(k), dict)}
    grid_t = t.table("grid", {}) if t.has("grid") else None
    if t.has("altitude_ft") and t.has("rho_kg_m3"):
        raise t.fail("rho_kg_m3", "both altitude_ft and rho_kg_m3 are given", "one of them (ISA gives rho)")
    if t.has("mach") and t.has("v_mps"):
        raise t.fail("v_mps", "both mach and v_mps are given", "one of them")
    fixed: dict[str, float] = {}
    values: dict[str, Distribution] = {}
    for key in ENVELOPE_KEYS:
        if not t.has(key):
            continue
        lo, hi = _BOUNDS[key]
        if key in varying:
            values[key] = parse_distribution(t, key, min=lo, max=hi)
        else:
            fixed[key] = t.number(key, min=lo, max=hi)
    grid: tuple[dict[str, float], ...] = ()
    if grid_t is not None:
        axes = {}
        for key in list(grid_t.data):
            if key not in ENVELOPE_KEYS:
                raise grid_t.fail(key, "unknown grid axis", ", ".join(ENVELOPE_KEYS))
            if t.has(key):
                raise grid_t.fail(key, "given both in [flight] and in its grid", "one of them")
            lo, hi = _BOUNDS[key]
            pts = grid_t.numbers(key)
            if not pts or any(not lo <= x <= hi for x in pts):
                raise grid_t.fail(
                    key, f"grid values {pts} out of range", f"1 or more values in [{lo:g}, {hi:g}]"
                )
            axes[key] = pts
        grid_t.check_unknown()
        size = math.prod(len(v) for v in axes.values())
        if size > MAX_GRID_POINTS:  # counted before a point is made
            shape = " x ".join(str(len(v)) for v in axes.values())
            raise grid_t.fail(next(iter(axes)), f"{shape} = {size} grid points", f"<= {MAX_GRID_POINTS}")
        grid = tuple(dict(zip(axes, combo, strict=True)) for combo in itertools.product(*axes.values()))
    keys_used = set(fixed) | set(values) | {k for g in grid[:1] for k in g}
    if "mach" in keys_used and "altitude_ft" not in keys_used:
        raise t.fail("mach", "mach needs altitude_ft for the speed of sound", "add altitude_ft, or use v_mps")
    rho = t.number("rho_kg_m3", d.rho, min=0.0, strict_min=True)
    p = math.radians(t.number("p_deg_s", math.degrees(d.p), min=-90.0, max=90.0))
    base = FlightPoint(rho=rho, V=d.V, alpha=math.radians(fixed.get("alpha_deg", math.degrees(d.alpha))), p=p)
    # Fixed altitude, Mach or speed define the reference point itself.
    base = flight_point({k: v for k, v in fixed.items() if k != "alpha_deg"}, base)
    t.check_unknown()
    envelope = FlightEnvelope(values, grid) if values or grid else None
    return base, envelope
