"""The detector plugin interface: tunings, the nominal model, outputs, and two base classes.

A detector is a class with

- ``id`` and ``summary`` (strings) and ``Tuning`` (a frozen dataclass with defaults);
- a constructor that only stores the tuning: ``Detector(tuning=None, **overrides)``;
- ``params()`` returning exactly the tuning it runs with, as a dict;
- ``run(observations, model) -> DetectorOutput`` over a whole trial, causal: the output at
  sample k depends on samples 0..k only (``fddbench check-detector`` verifies it).

:class:`StreamingDetector` derives ``run`` from ``reset`` and ``step`` for simple or real-time
plugins.

This module is the whole plugin API and stays stable: a plugin imports from here only
(``Observations`` included), never from the stages (``fddbench.sim``, ``fddbench.detect``, ...).
"""

from __future__ import annotations

import dataclasses
import inspect
import time
import typing
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from .plant.aero import load_terms
from .plant.params import FlightPoint, PlantParams
from .sim.trial import Observations

__all__ = [
    "Detector",
    "DetectorOutput",
    "FlightSample",
    "NominalModel",
    "Observations",
    "StreamingDetector",
    "band_alarm",
    "band_indicator",
    "initial_state",
    "persistence_samples",
    "persistent",
]


@dataclass(frozen=True)
class NominalModel:
    """What a detector may know about the plant: nominal values and measured flight data.

    Never the truth or the sampled parameters of the run.

    Attributes
    ----------
    plant : PlantParams
        Nominal parameters (C_H0 calibrated at the scenario's reference flight point).
    flight : FlightPoint
        The scenario's reference flight point (nominal, not the run's draw).
    sample_period_s : float
        Sample period [s].
    position_noise_m : float
        Nominal rod-sensor noise std [m] (from the sensor's datasheet, not the run's draw).
    quantisation_step_m : float
        Rod-sensor LSB [m]; 0 when the sensor is not quantised.
    gain, ch_const : ndarray, shape (n,)
        Aerodynamic load terms per sample computed from the *measured* flight data
        (see :func:`fddbench.plant.aero.load_terms`).
    """

    plant: PlantParams
    flight: FlightPoint
    sample_period_s: float
    position_noise_m: float
    quantisation_step_m: float
    gain: np.ndarray
    ch_const: np.ndarray

    @classmethod
    def from_scenario(cls, scenario: Any, observations: Observations) -> NominalModel:
        """Nominal model of ``scenario`` fed with the measured flight data of ``observations``."""
        plant = scenario.plant
        gain, ch = load_terms(
            observations.qbar,
            observations.alpha,
            observations.p,
            observations.V,
            plant.aero,
            plant.actuator.r,
        )
        return cls(
            plant=plant,
            flight=scenario.flight,
            sample_period_s=scenario.sample_period_s,
            position_noise_m=scenario.sensor.position_noise_m,
            quantisation_step_m=scenario.quantisation_step_m,
            gain=gain,
            ch_const=ch,
        )

    @property
    def vector(self) -> np.ndarray:
        """Plant vector for the compiled kernels."""
        return self.plant.vector()

    @property
    def measurement_variance(self) -> float:
        """Nominal variance of the rod measurement [m^2]: noise plus uniform quantisation error."""
        return self.position_noise_m**2 + self.quantisation_step_m**2 / 12.0

    def head(self, n: int) -> NominalModel:
        """The model restricted to the first ``n`` samples."""
        return dataclasses.replace(self, gain=self.gain[:n].copy(), ch_const=self.ch_const[:n].copy())

    def f(self, x: np.ndarray, u: float, k: int) -> np.ndarray:
        """Nominal right-hand side of eq. (14) at sample ``k``'s flight data (x4 a constant)."""
        from .plant.kernels import rhs as _rhs_kernel

        d = _rhs_kernel(
            x[0],
            x[1],
            x[2],
            x[3],
            u,
            self.plant.actuator.M,
            self.gain[k],
            self.ch_const[k],
            self.vector,
            False,
        )
        return np.array([d[0], d[1], d[2], 0.0])

    def jacobian(self, x: np.ndarray, u: float, k: int) -> np.ndarray:
        """Jacobian d f / d x (4 x 4) of the nominal model at sample ``k`` (compiled kernel)."""
        from .estimation.kernels import jacobian_at

        return jacobian_at(
            np.asarray(x, dtype=float),
            float(u),
            self.plant.actuator.M,
            self.gain[k],
            self.ch_const[k],
            self.vector,
        )

    @staticmethod
    def h(x: np.ndarray) -> float:
        """Output map: the rod position."""
        return float(x[0])

    def step(self, x: np.ndarray, u: float, k: int, substeps: int = 10) -> np.ndarray:
        """The state one sample after sample ``k`` under ``u`` held: the built-in filters' RK4
        prediction (``substeps`` steps of ``Ts / substeps``, x4 constant)."""
        from .estimation.kernels import step_at

        return step_at(
            np.asarray(x, dtype=float), float(u), self.plant.actuator.M, self.gain[k], self.ch_const[k],
            self.vector, self.sample_period_s, int(substeps),
        )  # fmt: skip

    def transition(
        self, x: np.ndarray, u: float, k: int, substeps: int = 10
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(x_next, Phi)``: :meth:`step` and the 4 x 4 transition matrix over the sample (the
        product of the substeps' Taylor-4 series of ``F h``), as the built-in EKF propagates P."""
        from .estimation.kernels import transition_at

        return transition_at(
            np.asarray(x, dtype=float), float(u), self.plant.actuator.M, self.gain[k], self.ch_const[k],
            self.vector, self.sample_period_s, int(substeps),
        )  # fmt: skip

    def process_noise(self, q: Any, q_units: Literal["si", "normalised"] = "si") -> np.ndarray:
        """Per-sample process noise ``Qd = diag(Q) Ts^2`` (4 x 4), the built-ins' convention.

        ``q`` holds the diagonal of Q in (state unit / s)^2; ``q_units = "normalised"`` reads it
        for ``(x1 / half stroke, x2 / no-load speed, x3, x4)`` as the ``paper`` tunings do.
        """
        from .estimation.filters import q_in_si

        return np.diag(q_in_si(tuple(q), q_units, self) * self.sample_period_s**2)


@dataclass
class DetectorOutput:
    """What a detector returns for one trial.

    Attributes
    ----------
    alarm : ndarray of bool, shape (n,)
        Fault declared at each sample.
    indicator : ndarray of float, shape (n,)
        Larger = more faulty; thresholding it gives trade-off curves.
    estimate : ndarray, shape (n,), optional
        Estimate of the fault parameter (x4 for the built-in filters).
    variance : ndarray, shape (n,), optional
        Its variance.
    states : ndarray, shape (n, m), optional
        State estimates.
    state_variances : ndarray, shape (n, m), optional
        Their variances (diagonal of P).
    traces : dict of str to ndarray, optional
        Named extra per-sample signals for plots (``theta``, ``innovation``, ...).
    fault_class : str, optional
        The fault kind the detector names at its alarm (isolation), e.g. ``"runaway"``; one of
        ``fddbench list faults``. None: the detector only detects. Means "from the detection
        on"; ``fault_labels`` says when.
    fault_labels : ndarray of str, shape (n,), optional
        The fault kind the detector names at each sample (``""``: none yet), a causal decision
        like ``alarm``: the scorer takes the first label at or after the detection as the
        isolation, and its time as the isolation time. Overrides ``fault_class``.
    threshold : float, optional
        The detector's native threshold on ``indicator``: its ``alarm`` is ``indicator >
        threshold`` held for its tuning's ``persistence_s`` (:func:`persistence_samples`).
        ``fddbench check-detector`` checks that this reproduces ``alarm``, so that a threshold
        calibrated on ``indicator`` moves the detector's own decision and nothing else.
    """

    alarm: np.ndarray
    indicator: np.ndarray
    estimate: np.ndarray | None = None
    variance: np.ndarray | None = None
    states: np.ndarray | None = None
    state_variances: np.ndarray | None = None
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    fault_class: str | None = None
    threshold: float | None = None
    fault_labels: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """Every per-sample array by name (traces prefixed ``trace.``)."""
        out = {"alarm": self.alarm, "indicator": self.indicator}
        for name in ("estimate", "variance", "states", "state_variances"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out.update({f"trace.{k}": v for k, v in self.traces.items()})
        return out


def persistence_samples(persistence_s: float, sample_period_s: float) -> int:
    """Consecutive samples that span ``persistence_s`` (1 for no persistence).

    One rule for every built-in decision and for threshold calibration, so a calibrated
    threshold reproduces the detector's own persistence.
    """
    return max(1, round(persistence_s / sample_period_s) + 1)


def persistent(condition: np.ndarray, samples: int) -> np.ndarray:
    """Alarm once ``condition`` has held for ``samples`` consecutive samples (causal).

    ``samples <= 1`` returns ``condition`` itself.
    """
    cond = np.asarray(condition, dtype=bool)
    if samples <= 1:
        return cond.copy()
    # The length of the run of True ending at k is k minus the index of the last False at or
    # before k (-1 if none): one pass of numpy instead of a Python loop over the samples.
    k = np.arange(cond.size)
    last_false = np.maximum.accumulate(np.where(cond, -1, k)) if cond.size else k
    return k - last_false >= samples


# --------------------------------------------------------------------------------------------
# Base classes


def runs_batches(cls: type) -> bool:
    """Whether the harness sends detector class ``cls`` batches: it sets ``batches`` and its
    ``run_batch`` is defined where its ``run`` is or in a subclass of that (so that a plugin
    deriving from ``ekf`` with its own ``run`` is never run through ``ekf``'s ``run_batch``)."""
    if not getattr(cls, "batches", False):
        return False
    mro = inspect.getmro(cls)

    def owner(name: str) -> int:
        return next((i for i, c in enumerate(mro) if name in vars(c)), len(mro))

    return owner("run_batch") <= owner("run")


class Detector(ABC):
    """Base class of detectors. Subclasses set ``id``, ``summary``, ``Tuning`` and ``run``.

    ``Tuning`` is checked when a concrete subclass is defined: it must be a frozen dataclass
    whose every field has a default, so that a plugin that forgets it fails at its import with
    one line, not later inside a campaign.
    """

    id: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    Tuning: ClassVar[type] = type(None)
    #: True for a detector that learns from fault-free training trials before it runs
    #: (:meth:`fit`); the harness then fits it once per campaign, in its sandbox.
    learns: ClassVar[bool] = False
    #: True for a detector whose :meth:`run_batch` runs several trials together (the built-in
    #: filters, in lockstep); the harness then sends it a work unit's trials in one batch.
    batches: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if inspect.isabstract(cls):
            return
        problem = _tuning_problem(cls.Tuning)
        if problem:
            raise TypeError(f"{cls.__module__}.{cls.__qualname__}.Tuning {problem}")

    def __init__(self, tuning: Any = None, **overrides: Any) -> None:
        base = tuning if tuning is not None else self.Tuning()
        if overrides:
            from .detect.tuning import make_tuning

            values = dataclasses.asdict(base)
            values.update(overrides)
            base = make_tuning(self.Tuning, values, f"{self.id} tuning")
        self.tuning = base

    def params(self) -> dict[str, Any]:
        """The tuning this detector runs with."""
        return dataclasses.asdict(self.tuning)

    @abstractmethod
    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Process a whole trial; causal."""

    def run_batch(
        self, observations: Sequence[Observations], models: Sequence[NominalModel]
    ) -> list[DetectorOutput]:
        """Process several independent trials; each output must be what :meth:`run` gives.

        The default runs them one after another. A detector that can do better (the built-in
        filters step up to 8 trials in lockstep, one per SIMD lane) overrides it and sets
        ``batches = True``; the harness then sends it batches, and runs each trial of a batch
        alone when ``run_batch`` raises, so that a failing trial's error is its own. A subclass
        that overrides ``run`` but not ``run_batch`` gets no batches (:func:`runs_batches`):
        the inherited ``run_batch`` would bypass its ``run``.

        Parameters
        ----------
        observations : sequence of Observations
            One per trial; they may differ in length and in scenario.
        models : sequence of NominalModel
            The nominal model of each.

        Returns
        -------
        list of DetectorOutput
            One per trial, in order.
        """
        return [self.run(o, m) for o, m in zip(observations, models, strict=True)]

    def fit(self, observations: Sequence[Observations], models: Sequence[NominalModel]) -> None:
        """Learn from fault-free training trials (only called when ``learns`` is True).

        The harness calls it once per campaign, in the detector's sandbox, with trials whose
        run indices are disjoint from every evaluation and calibration run (the manifest records
        them); what it stores on ``self`` is the fitted state, pickled and given to every run's
        instance. It must not keep references to the arrays (they are the harness's buffers):
        copy what it keeps.

        Parameters
        ----------
        observations : sequence of Observations
            One per training trial.
        models : sequence of NominalModel
            The nominal model of each, fed with its measured flight data.
        """
        raise NotImplementedError(f"{type(self).__name__} sets learns = True but has no fit()")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.tuning!r})"


def _tuning_problem(tuning_cls: Any) -> str | None:
    """Why ``tuning_cls`` cannot be a detector's ``Tuning``, or None."""
    if not (isinstance(tuning_cls, type) and dataclasses.is_dataclass(tuning_cls)):
        return "must be a frozen dataclass (declare `Tuning = MyTuning` on the class)"
    if not tuning_cls.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        return "must be frozen: @dataclass(frozen=True)"
    missing = [
        f.name
        for f in dataclasses.fields(tuning_cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        return f"needs a default for every field (none for {', '.join(missing)})"
    return None


class FlightSample(typing.NamedTuple):
    """Measured flight data at one sample: dynamic pressure [Pa], alpha [rad], roll rate
    [rad/s], true airspeed [m/s]."""

    qbar: float
    alpha: float
    p: float
    V: float


class StreamingDetector(Detector):
    """A detector written sample by sample; ``run`` is derived and causal by construction.

    Implement ``reset(model)`` and ``step(k, u, y, flight)``: sample ``k``'s valve command, rod
    measurement and :class:`FlightSample`, and nothing later. ``step`` returns
    ``(alarm, indicator)`` or ``(alarm, indicator, estimate, variance)``; with the last two the
    output carries ``estimate`` and ``variance`` and the plugin appears in the x4 figures.
    :meth:`native_threshold` gives the output's ``threshold``.
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        names = list(inspect.signature(cls.step).parameters)
        if len(names) == 4:  # self, k, observations, model: the form removed in schema 4
            raise TypeError(
                f"{cls.__module__}.{cls.__qualname__}.step{tuple(names[1:])} is the removed legacy "
                "form; write step(k, u, y, flight) (see StreamingDetector)"
            )

    @abstractmethod
    def reset(self, model: NominalModel) -> None:
        """Prepare for a new trial (keep ``model`` if ``step`` needs it)."""

    @abstractmethod
    def step(self, k: int, u: float, y: float, flight: FlightSample) -> tuple[Any, ...]:
        """Process sample ``k``.

        Parameters
        ----------
        k : int
            Sample index.
        u : float
            Valve command at ``k`` [-1, 1].
        y : float
            Measured rod position at ``k`` [m].
        flight : FlightSample
            Measured flight data at ``k``.

        Returns
        -------
        tuple
            ``(alarm, indicator)`` or ``(alarm, indicator, estimate, variance)``.
        """

    def native_threshold(self) -> float | None:
        """The threshold on the indicator that ``step``'s alarm uses (``DetectorOutput.threshold``).

        By default the tuning's ``threshold`` field, when it has one; override it otherwise.
        """
        value = getattr(self.tuning, "threshold", None)
        return None if value is None else float(value)

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Call :meth:`reset` then :meth:`step` for every sample."""
        self.reset(model)
        n = observations.n_samples
        alarm = np.zeros(n, dtype=bool)
        indicator = np.zeros(n)
        estimate = variance = None
        o = observations
        clock = time.perf_counter
        # What each step cost: the harness reports its median and 99.9th percentile (the
        # on-board load a flight computer would carry), not only the mean.
        self.step_seconds_ = np.zeros(n)
        for k in range(n):
            flight = FlightSample(float(o.qbar[k]), float(o.alpha[k]), float(o.p[k]), float(o.V[k]))
            began = clock()
            out = self.step(k, float(o.u[k]), float(o.y[k]), flight)
            self.step_seconds_[k] = clock() - began
            alarm[k], indicator[k] = bool(out[0]), float(out[1])
            if len(out) >= 4:
                if estimate is None or variance is None:
                    estimate, variance = np.zeros(n), np.zeros(n)
                estimate[k], variance[k] = float(out[2]), float(out[3])
        return DetectorOutput(
            alarm=alarm,
            indicator=indicator,
            estimate=estimate,
            variance=variance,
            threshold=self.native_threshold(),
        )


# --------------------------------------------------------------------------------------------
# Plugin kit: the conventions of the built-in filters, for plugins that want to match them


def initial_state(first: Observations | float, model: NominalModel) -> np.ndarray:
    """``x0 = (y_0, 0, x3 balancing the nominal aero load at y_0, 1)``: connected and at rest,
    the built-in filters' start. ``first`` is the trial's observations or the first rod
    measurement ``y_0`` (what a streaming detector has at sample 0)."""
    from .plant.aero import rod_force

    y0 = float(first.y[0]) if isinstance(first, Observations) else float(first)
    a = model.plant.actuator
    f0 = float(rod_force(y0, model.gain[0], model.ch_const[0], model.plant.aero.C_Hdelta, a.r))
    return np.array([y0, 0.0, -f0 / a.stall_force_n, 1.0])


def band_indicator(estimate: np.ndarray) -> np.ndarray:
    """The two-sided indicator of the paper's band decision: ``-|estimate|``.

    Larger is more faulty (an estimate nearer 0, the disconnection); above the native
    threshold ``-epsilon`` exactly while the estimate is inside ``(-epsilon, epsilon)``. An
    estimate far below 0 (a filter resting on a bound after another fault) is far from an
    alarm, whatever threshold a calibration sets.
    """
    return -np.abs(np.asarray(estimate, dtype=float))


def band_alarm(
    estimate: np.ndarray, epsilon: float, persistence_s: float, sample_period_s: float
) -> np.ndarray:
    """The paper's decision: alarm while ``|estimate| < epsilon`` for ``persistence_s`` seconds.

    The same as ``band_indicator(estimate) > -epsilon`` with that persistence: declare
    ``threshold=-epsilon`` with ``indicator=band_indicator(estimate)`` and the decision agrees
    with its indicator (``fddbench check-detector`` checks it).
    """
    inside = band_indicator(estimate) > -epsilon
    return persistent(inside, persistence_samples(persistence_s, sample_period_s))
