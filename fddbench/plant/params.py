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


# Truth-only dynamics: effects of a real actuator that the paper's eq. (14), and so every
# detector's NominalModel, leaves out. Each is off unless a scenario's table switches it on; the
# values below are the defaults a table starts from. They are engineering estimates for an
# A320-class aileron actuator, not manufacturer data; each comment names where the order of
# magnitude comes from.


@dataclass(frozen=True)
class ServoValveParams:
    """Second-order spool dynamics between the computer's command and the valve opening."""

    enabled: bool = False
    # Flight-control electrohydraulic servovalves of this flow class (~26 l/min) have their
    # -90 deg phase point between ~50 and ~150 Hz (Merritt, Hydraulic Control Systems, 1967,
    # ch. 5, models the valve as a second-order lag there; aerospace two-stage valve catalogues).
    bandwidth_hz: float = 60.0
    damping: float = 0.7  # [-] typical fit of a two-stage valve's response (Merritt, ch. 5)
    spool_limit: float = 1.0  # [-] spool stops at the rated opening: the flow never exceeds phi_n


@dataclass(frozen=True)
class FrictionParams:
    """Seal friction beyond the nominal model's viscous B: Coulomb, optional stiction, viscous.

    ``F = (Fc + (Fs - Fc) exp(-(v/v_s)^2)) v / sqrt(v^2 + v_eps^2) + b_v v`` opposes the rod's
    velocity: the smooth sign keeps the right-hand side continuous so that RK4 stays accurate.
    """

    enabled: bool = False
    # Seal breakout of hydraulic flight-control actuators is of the order of 0.5-2 % of the
    # stall force (Maré, Aerospace Actuators 1, 2016, ch. on hydraulic actuator losses); 400 N
    # is 0.44 % of Ap*Ps, at the low end for a low-friction aileron actuator.
    coulomb_n: float = 400.0
    stiction_n: float = 400.0  # [N] breakaway force; equal to coulomb_n: no stiction peak
    stribeck_velocity_m_s: float = 1e-3  # [m/s] how fast stiction fades into Coulomb friction
    # [m/s] width of the smooth sign; with the rod's 8 kg after a disconnection and the 0.1 ms
    # step, a narrower one makes the friction's slope an RK4-stiff mode (checked on load).
    smoothing_velocity_m_s: float = 5e-3
    viscous_n_s_m: float = 0.0  # [N s/m] added to the nominal B (which already holds seal damping)


@dataclass(frozen=True)
class LvdtParams:
    """Errors of the rod-position sensor (an LVDT and its demodulator) on top of noise/LSB.

    The reading is ``offset + (1 + gain_error) (z + nonlinearity S (z/S)^3)`` with ``z`` the
    rod position through a first-order lag ``lag_s`` and ``S`` the half stroke.
    """

    enabled: bool = False
    # Typical LVDT position-transducer data: linearity +-0.25 % of full range, gain (sensitivity)
    # tolerance of tenths of a percent after calibration; demodulator low-pass of ~150 Hz.
    gain_error: float = 0.003  # [-] relative scale error
    offset_m: float = 30e-6  # [m] null offset after rigging
    lag_s: float = 1e-3  # [s] demodulator filter time constant (~160 Hz)
    nonlinearity: float = 0.002  # [-] cubic deviation at full stroke, as a fraction of S


@dataclass(frozen=True)
class AttachmentParams:
    """Finite stiffness and damping between rod and surface: the surface is a second mass.

    The rod then carries only its own mass ``m_rod``; the surface (``M - m_rod``, reflected to
    the rod) is held by the spring and loaded by the hinge moment at its own deflection. A
    disconnection cuts the spring: the surface is free and the rod unloaded.
    """

    enabled: bool = False
    # 1e7 N/m with the 413 kg reflected surface inertia puts the surface's rotation mode on its
    # actuator at ~25 Hz, within the 15-40 Hz range of transport-aircraft control-surface
    # rotation modes (e.g. Wright & Cooper, Introduction to Aircraft Aeroelasticity and Loads).
    stiffness_n_m: float = 1.0e7
    damping_n_s_m: float = 6.4e3  # [N s/m] ~5 % of critical: structural damping of the fitting


TRUTH_EFFECTS: dict[str, type] = {
    "servo_valve": ServoValveParams,
    "friction": FrictionParams,
    "lvdt": LvdtParams,
    "attachment": AttachmentParams,
}


@dataclass(frozen=True)
class TruthDynamics:
    """One run's truth-only dynamics (every effect off: the paper's model, the matched truth)."""

    servo_valve: ServoValveParams = ServoValveParams()
    friction: FrictionParams = FrictionParams()
    lvdt: LvdtParams = LvdtParams()
    attachment: AttachmentParams = AttachmentParams()

    @property
    def realistic(self) -> bool:
        """Whether any effect is on (the truth is then richer than the nominal model)."""
        return any(getattr(self, name).enabled for name in TRUTH_EFFECTS)

    def vector(self, actuator: ActuatorParams) -> np.ndarray:
        """Pack into the float64 vector of the realistic plant kernel (see ``T_*`` indices).

        An effect that is off is packed as its neutral value (no valve dynamics, no friction,
        a perfect sensor, a rigid attachment), which the kernel tests for.
        """
        sv, fr, lv, at = self.servo_valve, self.friction, self.lvdt, self.attachment
        w = 2.0 * math.pi * sv.bandwidth_hz if sv.enabled else 0.0
        return np.array(
            [
                w,
                sv.damping,
                sv.spool_limit,
                fr.coulomb_n if fr.enabled else 0.0,
                (fr.stiction_n - fr.coulomb_n) if fr.enabled else 0.0,
                fr.stribeck_velocity_m_s,
                fr.smoothing_velocity_m_s,
                fr.viscous_n_s_m if fr.enabled else 0.0,
                at.stiffness_n_m if at.enabled else 0.0,
                at.damping_n_s_m if at.enabled else 0.0,
                actuator.m_rod,
                actuator.M - actuator.m_rod,
                lv.lag_s if lv.enabled else 0.0,
                lv.gain_error if lv.enabled else 0.0,
                lv.offset_m if lv.enabled else 0.0,
                lv.nonlinearity if lv.enabled else 0.0,
                actuator.stroke_m,
            ],
            dtype=float,
        )


# Indices into TruthDynamics.vector().
(T_WV, T_ZV, T_SPOOL, T_FC, T_DFS, T_VST, T_VEPS, T_BV, T_KATT, T_CATT, T_MROD, T_MSURF, T_TAU,
 T_GAIN, T_OFFSET, T_NL, T_STROKE) = range(17)  # fmt: skip
