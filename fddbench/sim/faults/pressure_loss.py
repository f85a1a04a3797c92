"""``pressure-loss``: the hydraulic supply pressure drops (a loss of effectiveness)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault, Key


@register_fault
@dataclass(frozen=True)
class PressureLoss(Fault):
    """Supply pressure falls to ``fraction`` of Ps from onset: the valve flow becomes
    ``phi_n u sqrt(fraction - sign(u) x3)`` and the force the actuator can hold falls with it."""

    kind: ClassVar[str] = "pressure-loss"
    summary: ClassVar[str] = "supply pressure drops to a fraction of Ps"
    keys: ClassVar[tuple[Key, ...]] = (
        Key("fraction", "-", "remaining supply pressure / Ps", None, 0.0, 1.0),
    )

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.supply[k0:] = v["fraction"]
