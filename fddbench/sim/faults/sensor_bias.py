"""``sensor-bias``: the rod-position sensor reads a constant offset."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault, Key


@register_fault
@dataclass(frozen=True)
class SensorBias(Fault):
    """``y = x1 + noise + bias`` from onset; the rod moves only through the loop's reaction."""

    kind: ClassVar[str] = "sensor-bias"
    summary: ClassVar[str] = "constant offset on the rod-position measurement"
    keys: ClassVar[tuple[Key, ...]] = (Key("bias_m", "m", "offset added to the measured position"),)

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.y_bias[k0:] += v["bias_m"]
