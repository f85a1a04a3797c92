"""``runaway``: the valve drives towards a hard-over whatever the computer commands."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from ..toml_tables import Table
from . import register_fault
from .base import Effects, Fault, Key

TARGETS = ("-1", "1", "random")


@register_fault
@dataclass(frozen=True)
class Runaway(Fault):
    """The valve command is overridden: ``u = target`` (hard-over) or, with ``rate_per_s > 0``, a
    ramp ``u = target min(1, rate (t - t_f))`` from neutral (a slow-over)."""

    kind: ClassVar[str] = "runaway"
    summary: ClassVar[str] = "valve command overridden towards a hard-over (target -1 | 1 | random)"
    keys: ClassVar[tuple[Key, ...]] = (
        Key("rate_per_s", "1/s", "slow-over ramp rate of u; 0 = immediate hard-over", 0.0, 0.0),
    )
    target: str = "random"

    @classmethod
    def _text_keys(cls, t: Table) -> dict:
        raw = t.raw("target", "random")
        target = str(int(raw)) if isinstance(raw, int | float) and not isinstance(raw, bool) else raw
        if target not in TARGETS:
            raise t.fail("target", f"{raw!r} is not a runaway target", ", ".join(TARGETS))
        return {"target": target}

    def draw_extra(self, rng: np.random.Generator) -> dict[str, float]:
        if self.target == "random":
            return {"target": 1.0 if rng.random() < 0.5 else -1.0}
        return {"target": float(self.target)}

    def describe_keys(self) -> list[str]:
        return [*super().describe_keys(), "target [-]: -1 | 1 | random (drawn per run)"]

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        rate, target = v["rate_per_s"], v["target"]
        if rate <= 0.0:
            effects.u_override[k0:] = target
        else:
            effects.u_override[k0:] = target * np.minimum(1.0, rate * (t[k0:] - t[k0]))
