"""``leakage``: internal leakage across the piston grows (a loss of effectiveness)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault, Key


@register_fault
@dataclass(frozen=True)
class Leakage(Fault):
    """The normalised leakage L is multiplied by ``factor`` from onset."""

    kind: ClassVar[str] = "leakage"
    summary: ClassVar[str] = "internal leakage L multiplied by a factor"
    keys: ClassVar[tuple[Key, ...]] = (
        Key("factor", "-", "multiplier of the leakage L (> 1: more leakage)", None, 0.0),
    )

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.leak_factor[k0:] = v["factor"]
