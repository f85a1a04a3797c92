"""``sensor-stuck``: the rod-position measurement freezes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault


@register_fault
@dataclass(frozen=True)
class SensorStuck(Fault):
    """From onset the sensor repeats its last healthy reading; the loop then acts on a frozen
    value and the rod follows ``K (x_cmd - y_frozen)``, which the truth shows."""

    kind: ClassVar[str] = "sensor-stuck"
    summary: ClassVar[str] = "rod-position measurement frozen at its last reading"

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.y_hold[k0:] = True
