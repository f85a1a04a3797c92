"""``oscillation``: an oscillatory failure case (OFC) in the valve command."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...plant.params import ActuatorParams
from ..toml_tables import Table
from . import register_fault
from .base import Effects, Fault, Key

MODES = ("liquid", "solid")


@register_fault
@dataclass(frozen=True)
class Oscillation(Fault):
    """A sinusoid ``amplitude sin(2 pi f (t - t_f))`` in the valve command: added to it
    (``liquid``) or replacing it (``solid``), as in ADDSAFE's oscillatory failure case."""

    kind: ClassVar[str] = "oscillation"
    summary: ClassVar[str] = "sinusoid added to (liquid) or replacing (solid) the valve command"
    keys: ClassVar[tuple[Key, ...]] = (
        Key("amplitude", "-", "amplitude in valve-command units (u in [-1, 1])", None, 0.0, 1.0),
        Key("frequency_hz", "Hz", "oscillation frequency, below a quarter of the sample rate", None, 1e-3),
    )
    mode: str = "liquid"

    @classmethod
    def _text_keys(cls, t: Table) -> dict:
        return {"mode": t.string("mode", "liquid", choices=MODES)}

    def describe_keys(self) -> list[str]:
        return [*super().describe_keys(), "mode: liquid (added) | solid (replaces the command)"]

    def check(self, sample_rate_hz: float) -> tuple[str, str, str] | None:
        f_max = self.values["frequency_hz"].support[1]
        if f_max > sample_rate_hz / 4.0:
            return (
                "frequency_hz",
                f"up to {f_max:g} Hz",
                f"<= {sample_rate_hz / 4:g} Hz (a quarter of the sample rate)",
            )
        return None

    def apply(
        self, effects: Effects, t: np.ndarray, k0: int, v: dict[str, float], actuator: ActuatorParams
    ) -> None:
        wave = v["amplitude"] * np.sin(2.0 * np.pi * v["frequency_hz"] * (t[k0:] - t[k0]))
        if self.mode == "liquid":
            effects.u_offset[k0:] += wave
        else:
            effects.u_override[k0:] = wave
