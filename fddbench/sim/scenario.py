"""Scenario files: schema, loading, validation and Monte Carlo draws.

A scenario is a TOML file (see ``scenarios/`` for the built-ins). Every key is validated; a bad
file raises :class:`~fddbench.errors.ScenarioError` with one line naming file, key and the
allowed values.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..plant.params import (
    AeroParams,
    FlightPoint,
    PlantParams,
    TruthDynamics,
    calibrate_ch0,
)
from .distributions import Distribution, parse_distribution
from .envelope import FlightEnvelope, parse_flight
from .faults import Fault, FaultDraw, parse_fault
from .profiles import CommandProfile, parse_profile
from .specs import (
    AirDataSpec,
    FccSpec,
    RollSpec,
    SensorSpec,
    TurbulenceSpec,
    parse_air_data,
    parse_fcc,
    parse_roll,
    parse_sensor,
    parse_turbulence,
)
from .streams import run_streams
from .toml_tables import Table, read_toml_file
from .truth_tables import TruthModel, fastest_truth_mode, parse_truth_tables

#: Parameters a scenario may make uncertain; each draw is a multiplicative factor on the nominal.
UNCERTAIN_PARAMETERS = (
    "E",
    "B",
    "L",
    "phi_n",
    "M",
    "m_rod",
    "Vm",
    "C_H0",
    "C_Halpha",
    "C_Hdelta",
    "rho",
    "V",
    "alpha",
    "position_noise",
    "turbulence_sigma",
)
#: Resource guards: a scenario that would run for hours or exhaust memory is refused up front.
MIN_INTEGRATOR_DT_S = 1e-6
MAX_SAMPLES_PER_RUN = 1_000_000
MAX_INTEGRATOR_STEPS = 20_000_000
# RK4's stability region reaches |lambda h| ~ 2.8 on the real and imaginary axes; keep a margin.
RK4_STABLE_LAMBDA_H = 2.5


@dataclass(frozen=True)
class ScoringSpec:
    """How this scenario's runs are scored (the ``[scoring]`` table).

    Attributes
    ----------
    merge_gap_s : float
        Alarm onsets less than this [s] after the previous alarm sample belong to one episode.
    post_window_s : float
        Length [s] of the window after the fault onset for the consistency metrics.
    """

    merge_gap_s: float = 1.0
    post_window_s: float = 2.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Construct with :func:`load_scenario`."""

    id: str
    description: str
    source: str
    duration_s: float
    sample_rate_hz: float
    integrator_dt_s: float
    plant: PlantParams
    flight: FlightPoint
    command: CommandProfile
    fcc: FccSpec
    sensor: SensorSpec
    turbulence: TurbulenceSpec
    fault: Fault
    uncertainty: dict[str, Distribution] = field(default_factory=dict)
    scoring: ScoringSpec = field(default_factory=ScoringSpec)
    text: str = ""
    envelope: FlightEnvelope | None = None
    air_data: AirDataSpec = field(default_factory=AirDataSpec)
    roll: RollSpec = field(default_factory=RollSpec)
    #: Truth-only dynamics (``[servo_valve]``, ``[friction]``, ``[lvdt]``, ``[attachment]``).
    truth_model: TruthModel = field(default_factory=TruthModel)

    @property
    def sample_period_s(self) -> float:
        """Sample period of the computer [s]."""
        return 1.0 / self.sample_rate_hz

    @property
    def n_samples(self) -> int:
        """Samples per run."""
        return round(self.duration_s * self.sample_rate_hz)

    @property
    def substeps(self) -> int:
        """Integrator steps per sample."""
        return round(self.sample_period_s / self.integrator_dt_s)

    @property
    def quantisation_step_m(self) -> float:
        """Rod-sensor LSB [m] over the full stroke; 0 when quantisation is off."""
        bits = self.sensor.quantisation_bits
        return 0.0 if bits == 0 else 2.0 * self.plant.actuator.stroke_m / 2**bits

    @property
    def sha256(self) -> str:
        """Hash of the file's text, for manifests."""
        return hashlib.sha256(self.text.encode()).hexdigest()


@dataclass(frozen=True)
class RunSpec:
    """What one Monte Carlo run draws: the true parameters, flight point, noise and fault time."""

    scenario_id: str
    run: int
    seed: int
    plant: PlantParams
    flight: FlightPoint
    position_noise_m: float
    turbulence_sigma_rad: float
    fault: FaultDraw
    factors: dict[str, float]
    #: Seed sequences of the run's generators (:func:`fddbench.sim.streams.run_streams`).
    streams: tuple[np.random.bit_generator.ISeedSequence, ...]
    #: The truth-only dynamics of this run (all off: the matched truth).
    truth: TruthDynamics = field(default_factory=TruthDynamics)

    @property
    def fault_time_s(self) -> float | None:
        """Fault onset on the sample grid [s]; None for a fault-free run."""
        return self.fault.time_s

    def rng(self, name: str) -> np.random.Generator:
        """Independent generator for one part of the run (``command``, ``sensor``, ...)."""
        return _generator(self.streams[_STREAMS.index(name)])

    def parameters(self) -> dict[str, float | None]:
        """Flat record of the sampled values, for CSV rows and trace JSON files."""
        a, h, f = self.plant.actuator, self.plant.aero, self.flight
        return {
            "E_pa": a.E,
            "B_ns_m": a.B,
            "L_m_s": a.L,
            "phi_n_m3_s": a.phi_n,
            "M_kg": a.M,
            "m_rod_kg": a.m_rod,
            "Vm_m3": a.Vm,
            "C_H0": h.C_H0,
            "C_Halpha_per_rad": h.C_Halpha,
            "C_Hdelta_per_rad": h.C_Hdelta,
            "rho_kg_m3": f.rho,
            "v_mps": f.V,
            "alpha_rad": f.alpha,
            "qbar_pa": f.qbar,
            "position_noise_m": self.position_noise_m,
            "turbulence_sigma_rad": self.turbulence_sigma_rad,
            "fault_time_s": self.fault_time_s,
            "fault_magnitude": self.fault.magnitude if self.fault.time_s is not None else None,
        }


# Appending a stream leaves the others unchanged (children of a SeedSequence are by index).
_STREAMS = ("parameters", "command", "sensor", "flight", "turbulence", "fault", "envelope", "truth")


def builtin_scenarios() -> dict[str, Path]:
    """Ids and paths of the scenario files shipped in ``fddbench.scenarios``."""
    root = resources.files("fddbench.scenarios")
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def resolve_scenario(id_or_path: str | Path) -> Path:
    """Path of a scenario given by built-in id or file path."""
    s = str(id_or_path)
    known = builtin_scenarios()
    if s in known:
        return known[s]
    p = Path(s)
    if p.suffix == ".toml" or p.exists():
        return p  # reading it names what is wrong (missing, a folder, unreadable, not UTF-8)
    raise ScenarioError(
        "--scenario", "", f"unknown scenario {s!r}", ", ".join(sorted(known)) + " or a .toml path"
    )


def load_scenario(id_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by built-in id or TOML path.

    Parameters
    ----------
    id_or_path : str or Path
        ``addsafe-disconnection`` etc. (see ``fddbench list scenarios``) or a file path;
        either followed by ``:fault-free`` names its fault-free twin (:mod:`fddbench.sim.twins`),
        and ``[key=value,...]`` sets keys of its file (:mod:`fddbench.sim.overrides`).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        One-line message naming file, key and allowed values.
    """
    from .overrides import apply_overrides, format_ref, split_ref
    from .twins import base_of, fault_free_twin, is_twin

    if is_twin(str(id_or_path)):  # ID:fault-free, the scenario without its fault
        return fault_free_twin(load_scenario(base_of(str(id_or_path))))
    base, overrides = split_ref(str(id_or_path))  # ID[key=value,...]: keys set before validation
    path = resolve_scenario(base if overrides else id_or_path)
    text, data = read_toml_file(path, "scenario file", ScenarioError)
    sc = parse_scenario(apply_overrides(data, overrides, str(path)), str(path), path.parent, text, path.stem)
    return replace(sc, id=format_ref(sc.id, overrides)) if overrides else sc


def parse_scenario(
    data: dict, source: str, base_dir: Path, text: str = "", default_id: str = "scenario"
) -> Scenario:
    """Validate a parsed scenario table (see :func:`load_scenario`)."""
    top = Table(data, source, error=ScenarioError)
    sid = top.string("id", default_id)
    description = top.string("description")
    duration = top.number("duration_s", min=0.0, strict_min=True)
    fs = top.number("sample_rate_hz", 100.0, min=0.0, strict_min=True)
    dt = top.number("integrator_dt_s", 1e-4, min=MIN_INTEGRATOR_DT_S)
    if duration * fs > MAX_SAMPLES_PER_RUN:
        raise top.fail(
            "duration_s",
            f"{duration:g} s at {fs:g} Hz is {duration * fs:.3g} samples per run",
            f"at most {MAX_SAMPLES_PER_RUN:.0e} samples (duration_s * sample_rate_hz)",
        )
    if duration / dt > MAX_INTEGRATOR_STEPS:
        raise top.fail(
            "integrator_dt_s",
            f"{duration / dt:.3g} integrator steps per run",
            f"at most {MAX_INTEGRATOR_STEPS:.0e} (duration_s / integrator_dt_s)",
        )

    ratio = (1.0 / fs) / dt
    if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
        raise top.fail(
            "sample_rate_hz",
            f"sample period {1 / fs:g} s is not a whole multiple of integrator_dt_s {dt:g} s",
            f"rates whose period is k * {dt:g} s, e.g. {1 / (dt * max(1, round(ratio))):g} Hz",
        )

    flight, envelope = parse_flight(top.table("flight", {}))
    plant = _parse_plant(top.table("plant", {}), flight)
    truth_model = parse_truth_tables(top)
    lam = max(_fastest_mode(plant), fastest_truth_mode(truth_model, plant))
    if lam * dt > RK4_STABLE_LAMBDA_H:
        raise top.fail(
            "integrator_dt_s",
            f"{dt:g} s is beyond RK4's stability limit for the fastest truth mode ({lam:.0f} rad/s)",
            f"<= {RK4_STABLE_LAMBDA_H / lam:.2e} s",
        )

    command = parse_profile(top.table("command", {}), base_dir)
    if command.peak_m() > plant.actuator.stroke_m:
        raise top.fail(
            "command",
            f"command reaches {command.peak_m() * 1e3:.1f} mm, beyond the rod stroke",
            f"|x_cmd| <= {plant.actuator.stroke_m * 1e3:.1f} mm",
        )
    fcc = parse_fcc(top.table("fcc", {}))
    sensor = parse_sensor(top.table("sensor", {}))
    turbulence = parse_turbulence(top.table("turbulence", {}))
    fault = parse_fault(top.table("fault"))
    support = fault.time_support()
    if support is not None and not (support[0] >= 0.0 and support[1] < duration):
        raise ScenarioError(
            source,
            "fault.time_s",
            f"fault time range [{support[0]:g}, {support[1]:g}] s is outside the run",
            f"within [0, {duration:g}) s",
        )
    problem = fault.check(fs)
    if problem is not None:
        raise ScenarioError(source, f"fault.{problem[0]}", problem[1], problem[2])
    air_data = parse_air_data(top.table("air_data", {}))
    roll = parse_roll(top.table("roll", {}))
    unc_t = top.table("uncertainty", {})
    uncertainty = {}
    for name in list(unc_t.data):
        if name not in UNCERTAIN_PARAMETERS:
            raise unc_t.fail(name, "unknown uncertain parameter", ", ".join(UNCERTAIN_PARAMETERS))
        d = parse_distribution(unc_t, name, min=0.0)
        if d.kind != "lognormal" and d.support[0] <= 0.0 and name not in ("L", "B", "turbulence_sigma"):
            allowed = "factors > 0 (0 only for L, B, turbulence)"
            raise unc_t.fail(name, f"factor {d.describe()} can be 0", allowed)
        uncertainty[name] = d
    scoring = parse_scoring(top.table("scoring", {}))
    top.check_unknown()
    return Scenario(
        id=sid,
        description=description,
        source=source,
        duration_s=duration,
        sample_rate_hz=fs,
        integrator_dt_s=dt,
        plant=plant,
        flight=flight,
        command=command,
        fcc=fcc,
        sensor=sensor,
        turbulence=turbulence,
        fault=fault,
        uncertainty=uncertainty,
        scoring=scoring,
        text=text,
        envelope=envelope,
        air_data=air_data,
        roll=roll,
        truth_model=truth_model,
    )


def _parse_plant(t: Table, flight: FlightPoint) -> PlantParams:
    base = PlantParams.nominal(flight)
    names = base.to_dict()
    values: dict[str, float] = {}
    for name in list(t.data):
        if name not in names:
            raise t.fail(name, "unknown plant parameter", ", ".join(sorted(names)))
        # Sizes, masses, pressures, the bulk modulus, the valve's flow and the loop gain are
        # positive (0 divides or freezes the model); leakage L and damping B may be 0.
        positive = name not in ("L", "B") and not name.startswith("C_H")
        values[name] = t.number(name, min=None if name.startswith("C_H") else 0.0, strict_min=positive)
    plant = base.with_values(**values)
    if "C_H0" not in values and any(k in values for k in ("C_Halpha", "C_Hdelta")):
        plant = replace(plant, aero=replace(plant.aero, C_H0=calibrate_ch0(plant.aero, flight)))
    if plant.actuator.m_rod > plant.actuator.M:
        raise t.fail("m_rod", "rod mass exceeds the connected moving mass M", f"<= {plant.actuator.M:g}")
    return plant


def parse_scoring(t: Table, base: ScoringSpec | None = None) -> ScoringSpec:
    """A ``[scoring]`` table (of a scenario or a leaderboard suite) over ``base``'s values."""
    d = base or ScoringSpec()
    spec = ScoringSpec(
        merge_gap_s=t.number("merge_gap_s", d.merge_gap_s, min=0.0),
        post_window_s=t.number("post_window_s", d.post_window_s, min=0.0, strict_min=True),
    )
    t.check_unknown()
    return spec


def _fastest_mode(plant: PlantParams) -> float:
    """Largest |eigenvalue| [rad/s] of the linearised rod/pressure dynamics over the stroke.

    Checked at the rod mass (after a disconnection the mode is fastest) and near full stroke
    (where the chamber compressibility term grows).
    """
    a = plant.actuator
    worst = 0.0
    for mass in (a.M, a.m_rod):
        for x1 in (0.0, 0.95 * a.stroke_m):
            c = 2 * a.E * a.Vm / (a.Vm**2 - (a.Ap * x1) ** 2) * a.Ap / a.Ps
            A = np.array(
                [
                    [0.0, 1.0, 0.0],
                    [0.0, -a.B / mass, a.Ap * a.Ps / mass],
                    [0.0, -c, -c * (a.L + a.phi_n / a.Ap * 0.5)],
                ]
            )
            worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return worst


def _generator(stream: np.random.bit_generator.ISeedSequence) -> np.random.Generator:
    # What default_rng(stream) builds (PCG64 seeded by the stream), without its argument
    # checks: a run makes six or seven of these.
    # numpy takes any ISeedSequence (its stubs say SeedSequence only).
    return np.random.Generator(np.random.PCG64(stream))  # type: ignore[arg-type]


def draw(scenario: Scenario, run: int, seed: int) -> RunSpec:
    """Monte Carlo draw of run ``run`` for master seed ``seed``.

    Parameters
    ----------
    scenario : Scenario
    run : int
        Run index (>= 0).
    seed : int
        Master seed of the campaign.

    Returns
    -------
    RunSpec
    """
    if run < 0:
        raise ValueError("run index must be >= 0")
    streams = run_streams(seed, run, len(_STREAMS))
    rng = _generator(streams[_STREAMS.index("parameters")])
    # Draw every listed factor in a fixed order so adding a key changes only its own value.
    factors = {
        name: scenario.uncertainty[name].sample(rng) if name in scenario.uncertainty else 1.0
        for name in UNCERTAIN_PARAMETERS
    }
    a, h = scenario.plant.actuator, scenario.plant.aero
    actuator = replace(
        a,
        E=a.E * factors["E"],
        B=a.B * factors["B"],
        L=a.L * factors["L"],
        phi_n=a.phi_n * factors["phi_n"],
        M=a.M * factors["M"],
        m_rod=a.m_rod * factors["m_rod"],
        Vm=a.Vm * factors["Vm"],
    )
    aero: AeroParams = replace(
        h,
        C_H0=(h.C_H0 if h.C_H0 is not None else calibrate_ch0(h, scenario.flight)) * factors["C_H0"],
        C_Halpha=h.C_Halpha * factors["C_Halpha"],
        C_Hdelta=h.C_Hdelta * factors["C_Hdelta"],
    )
    f = scenario.flight
    if scenario.envelope is not None:
        f = scenario.envelope.point(f, run, _generator(streams[_STREAMS.index("envelope")]))
    flight = FlightPoint(
        rho=f.rho * factors["rho"], V=f.V * factors["V"], alpha=f.alpha * factors["alpha"], p=f.p
    )
    fault_rng = _generator(streams[_STREAMS.index("fault")])
    # Faults act from the first sample at or after the drawn time (zero-order hold grid).
    fault = scenario.fault.draw(fault_rng, scenario.sample_rate_hz, scenario.n_samples)
    truth = TruthDynamics()
    if scenario.truth_model.realistic:
        truth = scenario.truth_model.draw(_generator(streams[_STREAMS.index("truth")]), actuator)
    return RunSpec(
        scenario_id=scenario.id,
        run=run,
        seed=seed,
        plant=PlantParams(actuator, aero),
        flight=flight,
        position_noise_m=scenario.sensor.position_noise_m * factors["position_noise"],
        turbulence_sigma_rad=scenario.turbulence.sigma_alpha_rad * factors["turbulence_sigma"],
        fault=fault,
        factors=factors,
        streams=streams,
        truth=truth,
    )
