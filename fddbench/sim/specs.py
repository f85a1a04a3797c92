"""The small tables of a scenario: sensor, turbulence, air data, roll and the computer (FCC)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .toml_tables import Table

TURBULENCE_KINDS = ("none", "gauss-markov")


@dataclass(frozen=True)
class SensorSpec:
    """Rod-position sensor and flight-data measurement noise."""

    position_noise_m: float = 20e-6
    quantisation_bits: int = 12
    qbar_noise_pa: float = 50.0
    alpha_noise_rad: float = math.radians(0.05)
    p_noise_rad_s: float = math.radians(0.05)
    v_noise_mps: float = 0.5


@dataclass(frozen=True)
class TurbulenceSpec:
    """Turbulence on the true angle of attack: first-order Gauss-Markov process."""

    kind: str = "none"
    sigma_alpha_rad: float = 0.0
    tau_s: float = 1.0


@dataclass(frozen=True)
class AirDataSpec:
    """The air-data system the detector reads alpha from: a first-order lag of the aircraft's
    angle of attack (plus the ``[sensor]`` noise), which never sees the local gust at the aileron."""

    alpha_lag_s: float = 0.1


@dataclass(frozen=True)
class RollSpec:
    """Roll rate of the aircraft: ``constant`` (``[flight] p_deg_s``) or ``first-order``,
    ``tau_s dp/dt = -p + gain_per_s * delta_cmd`` driven by this aileron's commanded deflection
    (the other surfaces follow the same roll law, so the roll demand, not the failed surface,
    sets p)."""

    kind: str = "constant"
    tau_s: float = 0.5
    gain_per_s: float = 0.6


ROLL_KINDS = ("constant", "first-order")


@dataclass(frozen=True)
class FccSpec:
    """Flight-control-computer behaviour beyond the position loop."""

    compensation_offset_m: float = 0.0
    compensation_delay_s: float = 0.5


def parse_air_data(t: Table) -> AirDataSpec:
    """The ``[air_data]`` table."""
    spec = AirDataSpec(t.number("alpha_lag_s", AirDataSpec.alpha_lag_s, min=0.0))
    t.check_unknown()
    return spec


def parse_roll(t: Table) -> RollSpec:
    """The ``[roll]`` table."""
    d = RollSpec()
    spec = RollSpec(
        t.string("kind", d.kind, choices=ROLL_KINDS),
        t.number("tau_s", d.tau_s, min=0.0, strict_min=True),
        t.number("gain_per_s", d.gain_per_s),
    )
    t.check_unknown()
    return spec


def parse_fcc(t: Table) -> FccSpec:
    """The ``[fcc]`` table."""
    d = FccSpec()
    spec = FccSpec(
        t.number("compensation_offset_m", d.compensation_offset_m),
        t.number("compensation_delay_s", d.compensation_delay_s, min=0.0),
    )
    t.check_unknown()
    return spec


def parse_sensor(t: Table) -> SensorSpec:
    """The ``[sensor]`` table (noise and quantisation; the LVDT's errors are in ``[lvdt]``)."""
    d = SensorSpec()
    spec = SensorSpec(
        position_noise_m=t.number("position_noise_m", d.position_noise_m, min=0.0),
        quantisation_bits=t.integer("quantisation_bits", d.quantisation_bits, min=0),
        qbar_noise_pa=t.number("qbar_noise_pa", d.qbar_noise_pa, min=0.0),
        alpha_noise_rad=math.radians(t.number("alpha_noise_deg", math.degrees(d.alpha_noise_rad), min=0.0)),
        p_noise_rad_s=math.radians(t.number("p_noise_deg_s", math.degrees(d.p_noise_rad_s), min=0.0)),
        v_noise_mps=t.number("v_noise_mps", d.v_noise_mps, min=0.0),
    )
    if spec.quantisation_bits > 32:
        raise t.fail("quantisation_bits", f"{spec.quantisation_bits} bits", "0 (off) to 32")
    t.check_unknown()
    return spec


def parse_turbulence(t: Table) -> TurbulenceSpec:
    """The ``[turbulence]`` table."""
    kind = t.string("kind", "none", choices=TURBULENCE_KINDS)
    spec = TurbulenceSpec(
        kind,
        math.radians(t.number("sigma_alpha_deg", 0.0, min=0.0)),
        t.number("tau_s", 1.0, min=0.0, strict_min=True),
    )
    t.check_unknown()
    return spec
