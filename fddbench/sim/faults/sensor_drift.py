"""``sensor-drift``: the rod-position sensor's offset grows linearly."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault, Key


@register_fault
@dataclass(frozen=True)
class SensorDrift(Fault):
    """``y = x1 + noise + rate (t - t_f)`` from onset."""

    kind: ClassVar[str] = "sensor-drift"
    summary: ClassVar[str] = "linearly growing offset on the rod-position measurement"
    keys: ClassVar[tuple[Key, ...]] = (Key("rate_m_per_s", "m/s", "drift rate of the offset"),)

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.y_bias[k0:] += v["rate_m_per_s"] * (t[k0:] - t[k0])
