"""``disconnection``: the surface breaks away from the rod (the paper's fault)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault


@register_fault
@dataclass(frozen=True)
class Disconnection(Fault):
    """The aero load leaves the rod (x4: 1 -> 0) and the moving mass drops to the rod's."""

    kind: ClassVar[str] = "disconnection"
    summary: ClassVar[str] = "surface disconnected from the rod (x4: 1 -> 0, mass -> rod mass)"

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.connection[k0:] = 0.0
        effects.mass[k0:] = actuator.m_rod
