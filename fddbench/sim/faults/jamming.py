"""``jamming``: the rod locks where it is."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from . import register_fault
from .base import Effects, Fault


@register_fault
@dataclass(frozen=True)
class Jamming(Fault):
    """The rod is mechanically locked at its position at onset; the chambers still respond."""

    kind: ClassVar[str] = "jamming"
    summary: ClassVar[str] = "rod locked at its position at onset (x1 constant)"

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        effects.jammed[k0:] = True
