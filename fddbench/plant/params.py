"""Nominal parameter set of the aileron actuator and its aerodynamic load.

The values describe an A320-class inboard aileron at cruise. They are documented engineering
estimates, not published Airbus data; the comment beside each value says where it comes from.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

#: Null hinge moment of the left inboard aileron at the reference flight point (paper, sec. II).
NULL_HINGE_DEFLECTION_RAD = math.radians(-12.0)

#: Mechanical deflection limit of the surface; with r it fixes the rod stroke.
DEFLECTION_LIMIT_RAD = math.radians(25.0)


@dataclass(frozen=True)
class ActuatorParams:
    """Hydraulic actuator parameters of eq. (2)/(14) of the paper, SI units."""

    Ps: float = 20.68e6  # [Pa] 3000 psi aircraft hydraulic supply
    Ap: float = 4.4e-3  # [m^2] piston area; stall force Ap*Ps ~ 91 kN, sized for aileron loads
    r: float = 0.11  # [m] lever arm rod -> hinge; +-25 deg deflection gives a +-46.5 mm stroke
    Vm: float = 2.5e-4  # [m^3] mean chamber volume (stroke ~ 93 mm times Ap, plus dead volume)
    E: float = 1.0e9  # [Pa] effective bulk modulus of oil with entrained air and hose compliance
    phi_n: float = 4.4e-4  # [m^3/s] max valve flow: no-load rod speed phi_n/Ap = 0.1 m/s
    L: float = 7.5e-4  # [m/s] normalised leakage (flow per unit normalised pressure over Ap)
    M: float = 421.0  # [kg] rod 8 kg + surface inertia 5 kg m^2 reflected through r (5/0.11^2)
    m_rod: float = 8.0  # [kg] rod and piston alone: the moving mass after disconnection
    B: float = 5.0e4  # [N s/m] seal friction plus the adjacent actuator in damping mode
    K: float = 200.0  # [1/m] FCC position-loop gain, u = sat(K (x_cmd - y)), u in [-1, 1]

    @property
    def stroke_m(self) -> float:
        """Half stroke of the rod [m], from the deflection limit and the lever arm."""
        return self.r * math.sin(DEFLECTION_LIMIT_RAD)

    @property
    def stall_force_n(self) -> float:
        """Stall force Ap*Ps [N]."""
        return self.Ap * self.Ps


@dataclass(frozen=True)
class AeroParams:
    """Hinge-moment model of eq. (3)-(4) of the paper, with the chord in the moment."""

    S_a: float = 1.516  # [m^2] aileron area (A320 inboard aileron class)
    c_a: float = 0.547  # [m] mean aileron chord
    b: float = 34.1  # [m] wing span
    y_m: float = 13.6  # [m] spanwise station of the aileron
    C_Halpha: float = 0.30  # [1/rad] magnitude; plain-flap range (the minus sign is in eq. 4)
    C_Hdelta: float = -0.60  # [1/rad] plain-flap range, restoring
    C_H0: float | None = None  # [-] None: calibrated so the null hinge moment is at -12 deg


@dataclass(frozen=True)
class FlightPoint:
    """Reference flight point: FL350 cruise, qbar ~ 10 kPa."""

    rho: float = 0.3796  # [kg/m^3] ISA density at 35,000 ft
    V: float = 230.0  # [m/s] true airspeed, about Mach 0.78 at FL350
    alpha: float = math.radians(2.5)  # [rad] cruise angle of attack
    p: float = 0.0  # [rad/s] roll rate

    @property
    def qbar(self) -> float:
        """Dynamic pressure 0.5 rho V^2 [Pa]."""
        return 0.5 * self.rho * self.V**2


def calibrate_ch0(aero: AeroParams, flight: FlightPoint) -> float:
    """Return C_H0 that puts the null hinge moment at -12 deg at ``flight``.

    Setting C_H = 0 in eq. (4) at delta = -12 deg gives
    C_H0 = C_Halpha (alpha - y_m p / V) - C_Hdelta delta_null.
    """
    alpha_local = flight.alpha - aero.y_m * flight.p / flight.V
    return aero.C_Halpha * alpha_local - aero.C_Hdelta * NULL_HINGE_DEFLECTION_RAD


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant needs: actuator, hinge-moment coefficients (C_H0 resolved)."""

    actuator: ActuatorParams
    aero: AeroParams

    @classmethod
    def nominal(cls, flight: FlightPoint | None = None) -> PlantParams:
        """Nominal set, with C_H0 calibrated at ``flight`` (the reference point by default)."""
        flight = flight or FlightPoint()
        aero = AeroParams()
        return cls(ActuatorParams(), replace(aero, C_H0=calibrate_ch0(aero, flight)))

    def to_dict(self) -> dict[str, float]:
        """Flat mapping name -> value, the names used by scenario files."""
        out = asdict(self.actuator)
        out.update(asdict(self.aero))
        return out

    def with_values(self, **values: float) -> PlantParams:
        """Copy with some flat-named values replaced."""
        act = {k: v for k, v in values.items() if k in _ACT_NAMES}
        aero = {k: v for k, v in values.items() if k in _AERO_NAMES}
        unknown = set(values) - _ACT_NAMES - _AERO_NAMES
        if unknown:
            raise KeyError(f"unknown plant parameters: {sorted(unknown)}")
        return PlantParams(replace(self.actuator, **act), replace(self.aero, **aero))

    def vector(self) -> np.ndarray:
        """Pack into the float64 vector the compiled kernels read (see ``P_*`` indices)."""
        a, h = self.actuator, self.aero
        return np.array([a.Ps, a.Ap, a.r, a.Vm, a.E, a.phi_n, a.L, a.B, h.C_Hdelta], dtype=float)


_ACT_NAMES = {f.name for f in fields(ActuatorParams)}
_AERO_NAMES = {f.name for f in fields(AeroParams)}
PLANT_PARAMETER_NAMES = sorted(_ACT_NAMES | _AERO_NAMES)

# Indices into PlantParams.vector(); the kernels take a flat vector so numba sees one array type.
P_PS, P_AP, P_R, P_VM, P_E, P_PHIN, P_L, P_B, P_CHD = range(9)
