"""The truth-only dynamics of a scenario: ``[servo_valve]``, ``[friction]``, ``[lvdt]``, ``[attachment]``.

A table switches its effect on (``enabled = false`` switches it off again, e.g. in an
``ID[servo_valve.enabled=false]`` reference); a scenario without any of them has the matched
truth, the paper's model. Every numeric key is a number or a distribution (drawn per run from
the run's ``truth`` stream); absent keys take the defaults of :mod:`fddbench.plant.params`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..plant.params import TRUTH_EFFECTS, ActuatorParams, PlantParams, TruthDynamics
from .distributions import Distribution, parse_distribution
from .toml_tables import Table

#: Bounds of every key: (min, max, min exclusive). Outside them the physics stops making sense
#: (a negative bandwidth) or the numbers leave what the effect is meant to represent.
_BOUNDS: dict[str, dict[str, tuple[float | None, float | None, bool]]] = {
    "servo_valve": {
        "bandwidth_hz": (0.0, 2000.0, True),
        "damping": (0.0, 5.0, True),
        "spool_limit": (0.0, 2.0, True),
    },
    "friction": {
        "coulomb_n": (0.0, None, False),
        "stiction_n": (0.0, None, False),
        "stribeck_velocity_m_s": (0.0, None, True),
        "smoothing_velocity_m_s": (0.0, None, True),
        "viscous_n_s_m": (0.0, None, False),
    },
    "lvdt": {
        "gain_error": (-0.5, 0.5, False),
        "offset_m": (-0.01, 0.01, False),
        "lag_s": (0.0, 1.0, False),
        "nonlinearity": (-0.2, 0.2, False),
    },
    "attachment": {
        "stiffness_n_m": (0.0, None, True),
        "damping_n_s_m": (0.0, None, False),
    },
}


@dataclass(frozen=True)
class TruthModel:
    """The scenario's truth-only effects: which are on and each key's distribution."""

    effects: dict[str, dict[str, Distribution]] = field(default_factory=dict)

    @property
    def realistic(self) -> bool:
        """Whether any effect is on."""
        return bool(self.effects)

    def draw(self, rng: np.random.Generator, actuator: ActuatorParams) -> TruthDynamics:
        """One run's values, drawn in a fixed order (effect by effect, key by key)."""
        out = TruthDynamics()
        for name, cls in TRUTH_EFFECTS.items():
            keys = self.effects.get(name)
            if keys is None:
                continue
            values = {k: float(d.sample(rng)) for k, d in keys.items()}
            if name == "friction" and "stiction_n" not in keys:
                values["stiction_n"] = values.get("coulomb_n", cls().coulomb_n)
            out = replace(out, **{name: cls(enabled=True, **values)})
        return out

    def describe(self) -> str:
        """One line for listings: the effects that are on, or ``matched``."""
        return "realistic: " + ", ".join(self.effects) if self.effects else "matched (the paper's model)"


def parse_truth_tables(top: Table) -> TruthModel:
    """Read the four truth tables of a scenario (each optional)."""
    effects: dict[str, dict[str, Distribution]] = {}
    for name, cls in TRUTH_EFFECTS.items():
        if not top.has(name):
            top.raw(name, None)
            continue
        t = top.table(name)
        enabled = t.boolean("enabled", True)
        defaults = cls()
        keys: dict[str, Distribution] = {}
        for f in fields(cls):
            if f.name == "enabled":
                continue
            low, high, strict = _BOUNDS[name][f.name]
            if f.name == "stiction_n" and not t.has(f.name):
                t.raw(f.name, None)  # follows the drawn coulomb_n
                continue
            d = parse_distribution(t, f.name, min=low, max=high, default=getattr(defaults, f.name))
            if strict and low is not None and d.kind != "lognormal" and d.support[0] <= low:
                raise t.fail(f.name, f"{d.describe()} can be {low:g}", f"> {low:g}")
            keys[f.name] = d
        t.check_unknown()
        if enabled:
            effects[name] = keys
    return TruthModel(effects)


def _worst(d: Distribution, high: bool) -> float:
    lo, hi = d.support
    v = hi if high else lo
    if not math.isfinite(v) or (not high and v <= 0.0):
        # An unbounded tail: judge at four standard deviations (or a factor of e^4) out.
        if d.kind == "normal":
            v = d.a + (4.0 if high else -4.0) * d.b
        elif d.kind == "lognormal":
            v = d.a * math.exp((4.0 if high else -4.0) * d.b)
        else:
            v = d.a
    return v


def fastest_truth_mode(model: TruthModel, plant: PlantParams) -> float:
    """Largest |eigenvalue| [rad/s] the truth-only effects add, at their stiffest values.

    The valve's faster pole, the sensor lag's rate, and the rod's modes with its own mass when
    the attachment is compliant, the attachment's spring on it and the friction's slope near
    zero speed (``stiction / smoothing velocity``) added to B.
    """
    fx = model.effects
    worst = 0.0
    if "servo_valve" in fx:
        w = 2 * math.pi * _worst(fx["servo_valve"]["bandwidth_hz"], True)
        z = _worst(fx["servo_valve"]["damping"], True)
        worst = max(worst, w * (z + math.sqrt(max(z * z - 1.0, 0.0))) if z > 1.0 else w)
    if "lvdt" in fx:
        lag = _worst(fx["lvdt"]["lag_s"], False)
        worst = max(worst, 1.0 / lag if lag > 0.0 else 0.0)
    a = plant.actuator
    slope = 0.0
    if "friction" in fx:
        f = fx["friction"]
        force = max(_worst(f["coulomb_n"], True), _worst(f.get("stiction_n", f["coulomb_n"]), True))
        slope = force / _worst(f["smoothing_velocity_m_s"], False) + _worst(f["viscous_n_s_m"], True)
    k = c = 0.0
    masses = [a.M, a.m_rod]
    if "attachment" in fx:
        k = _worst(fx["attachment"]["stiffness_n_m"], True)
        c = _worst(fx["attachment"]["damping_n_s_m"], True)
        masses = [a.m_rod]
    for mass in masses:
        for x1 in (0.0, 0.95 * a.stroke_m):
            cc = 2 * a.E * a.Vm / (a.Vm**2 - (a.Ap * x1) ** 2) * a.Ap / a.Ps
            A = np.array(
                [
                    [0.0, 1.0, 0.0],
                    [-k / mass, -(a.B + slope + c) / mass, a.Ap * a.Ps / mass],
                    [0.0, -cc, -cc * (a.L + a.phi_n / a.Ap * 0.5)],
                ]
            )
            worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return worst
