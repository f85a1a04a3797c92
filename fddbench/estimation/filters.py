"""Glue between detector tunings and the (A-)EKF kernels: initial state, kernel call, outputs."""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..detector import (
    DetectorOutput,
    NominalModel,
    band_alarm,
    band_indicator,
    initial_state,
)
from ..sim.trial import Observations, padded
from .bounds import X4_MAX, X4_MIN

#: The choices of the filters' tunings; a tuning field of one of these types accepts only its values.
Innovation = Literal["residual", "prediction"]
Normalisation = Literal["none", "baseline"]
QScaling = Literal["boizot", "fault-only"]
Implementation = Literal["compiled", "reference"]
QUnits = Literal["si", "normalised"]
INNOVATION_KINDS: tuple[Innovation, ...] = typing.get_args(Innovation)
NORMALISATIONS: tuple[Normalisation, ...] = typing.get_args(Normalisation)
Q_SCALINGS: tuple[QScaling, ...] = typing.get_args(QScaling)
IMPLEMENTATIONS: tuple[Implementation, ...] = typing.get_args(Implementation)
Q_UNITS: tuple[QUnits, ...] = typing.get_args(QUnits)


@dataclass(frozen=True)
class AdaptiveSettings:
    """A-EKF settings in kernel units (samples, codes); ``enabled=False`` gives the plain EKF."""

    enabled: bool = False
    window_n: int = 30
    rise_s: float = 0.3
    theta1: float = 10.0
    lam: float = 1.0
    gamma0: float = 0.0
    gamma1: float = 1.0
    innovation: Innovation = "residual"
    baseline_n: int = 0
    fault_only: bool = False
    prediction_substeps: int = 5
    prediction_restart: int = 1


def state_scales(model: NominalModel) -> np.ndarray:
    """Scale of each state in the ``normalised`` reading of Q: (half stroke, no-load speed, 1, 1).

    x1 is divided by the rod's half stroke ``r sin(25 deg)`` (46.5 mm nominal), x2 by the no-load
    rod speed ``phi_n / Ap`` (0.1 m/s nominal); x3 (pressure / Ps) and x4 are already
    dimensionless. Both scales come from the nominal model, never from the sampled plant.
    """
    a = model.plant.actuator
    return np.array([a.stroke_m, a.phi_n / a.Ap, 1.0, 1.0])


def q_in_si(q: tuple[float, ...], q_units: QUnits, model: NominalModel) -> np.ndarray:
    """Diagonal of Q in SI state-rate units, (state unit / s)^2, from a tuning's ``q``.

    ``si``: ``q`` is already in (m/s)^2, (m/s^2)^2, (1/s)^2, (1/s)^2.
    ``normalised``: ``q`` is for the state ``z = x / s`` (``s`` from :func:`state_scales`), so
    ``Q_si = s^2 Q_z``: the same filter, written in normalised coordinates.
    """
    q_arr = np.array(q, dtype=float)
    if q_units == "si":
        return q_arr
    if q_units == "normalised":
        return q_arr * state_scales(model) ** 2
    raise ValueError(f"q_units must be one of {', '.join(Q_UNITS)}, not {q_units!r}")


def _longest_finite_prefix(fn, args: tuple) -> tuple[np.ndarray, ...]:
    """Run ``fn`` on the longest prefix of the record it completes (bisection over the sample
    count; the series arguments are the first four), padded with NaN to the full length.

    All NaN when not even the first sample completes. The outputs' shapes are the kernel's:
    ``X`` and ``Pdiag`` (n, 4), five series (n,).
    """
    n = len(args[0])
    lo, hi, best = 1, n - 1, None  # the whole record already failed
    while lo <= hi:
        mid = (lo + hi) // 2
        try:
            best = fn(*(a[:mid] for a in args[:4]), *args[4:])
            lo = mid + 1
        except ArithmeticError:
            hi = mid - 1
    out = []
    for i, shape in enumerate([(n, 4), (n, 4)] + [(n,)] * 5):
        full = np.full(shape, np.nan)
        if best is not None:
            full[: best[i].shape[0]] = best[i]
        out.append(full)
    return tuple(out)


def run_augmented_filter(
    obs: Observations,
    model: NominalModel,
    *,
    q: tuple[float, ...],
    q_units: QUnits = "si",
    r_scale: float,
    p0: tuple[float, ...],
    substeps: int,
    epsilon: float,
    persistence_s: float,
    adaptive: AdaptiveSettings,
    implementation: Implementation = "compiled",
    allow_divergence: bool = False,
) -> DetectorOutput:
    """Run the EKF / A-EKF on the augmented model of eq. (14) and apply the band decision.

    Process noise enters per sample as ``Qd = Q * Ts^2`` (eq. 6 with ``Gamma = Ts I``): Q's
    entries are variances of state-rate noise held over one sample, in (state unit / s)^2 of
    the SI states or of the normalised ones (``q_units``, see :func:`q_in_si`).
    ``R = r_scale * (sigma_y^2 + LSB^2 / 12)`` from the nominal sensor.
    Decision: alarm while x4_hat is inside the band, ``|x4_hat| < epsilon``, for
    ``persistence_s``: the two-sided indicator ``-|x4_hat|`` above the native threshold
    ``-epsilon`` (:func:`fddbench.detector.band_indicator`), so that calibrating a threshold on
    the indicator moves the band's width and nothing else; an estimate resting on a bound of
    the projection is no detection (the trace ``estimate_at_bound`` marks those samples).
    From the first non-finite sample on every output is NaN (the harness scores the run as
    ``diverged`` on the samples before) unless ``allow_divergence``: then every output holds its
    last finite value, and the trace ``diverged`` (1.0 from that sample) says where (for
    detectors that treat a blow-up as a fault).
    """
    args = _kernel_args(obs, model, q, q_units, r_scale, p0, substeps, adaptive)
    # Imported here: constructing or listing a detector must not load numba (nor does the
    # ahead-of-time compiled copy of the kernel, fddbench.aot).
    if implementation == "compiled":
        from ..aot import kernel

        fn = kernel("run_filter")
    else:
        from .reference import filter_reference

        fn = filter_reference
    try:
        out = fn(*args)
    except ArithmeticError:  # the reference's Python floats raise; the kernel gives inf / nan
        out = _longest_finite_prefix(fn, args)
    return _filter_output(out, model, epsilon, persistence_s, adaptive.enabled, allow_divergence)


def run_augmented_filters(
    observations: Sequence[Observations],
    models: Sequence[NominalModel],
    *,
    q: tuple[float, ...],
    q_units: QUnits = "si",
    r_scale: float,
    p0: tuple[float, ...],
    substeps: int,
    epsilon: float,
    persistence_s: float,
    adaptive: Sequence[AdaptiveSettings],
    implementation: Implementation = "compiled",
    allow_divergence: bool = False,
) -> list[DetectorOutput]:
    """:func:`run_augmented_filter` of several trials, filtered in lockstep.

    Trials with the same adaptation settings (``adaptive``, one per trial: they depend on the
    sample period) go through :func:`fddbench.estimation.lanes.run_filter_lanes` up to
    :data:`~fddbench.defaults.LOCKSTEP_LANES` at a time, one per SIMD lane; trials of
    different lengths share a call. Each output is the one the trial gives alone, bit for bit.
    The ``reference`` implementation filters one trial after another.
    """
    settings = dict(q=q, q_units=q_units, r_scale=r_scale, p0=p0, substeps=substeps, epsilon=epsilon,
                    persistence_s=persistence_s, implementation=implementation,
                    allow_divergence=allow_divergence)  # fmt: skip
    if implementation != "compiled":
        return [
            run_augmented_filter(o, m, adaptive=a, **settings)  # type: ignore[arg-type]
            for o, m, a in zip(observations, models, adaptive, strict=True)
        ]
    from ..aot import kernel
    from ..defaults import LOCKSTEP_LANES

    groups: dict[AdaptiveSettings, list[int]] = {}
    for i, a in enumerate(adaptive):
        groups.setdefault(a, []).append(i)
    outputs: list[DetectorOutput | None] = [None] * len(observations)
    for a, members in groups.items():
        for start in range(0, len(members), LOCKSTEP_LANES):
            batch = members[start : start + LOCKSTEP_LANES]
            per = [
                _kernel_args(observations[i], models[i], q, q_units, r_scale, p0, substeps, a) for i in batch
            ]
            out = kernel("run_filter_lanes")(*_stacked(per))
            for lane, i in enumerate(batch):
                own = tuple(np.ascontiguousarray(o[lane, : len(per[lane][0])]) for o in out)
                outputs[i] = _filter_output(
                    own, models[i], epsilon, persistence_s, a.enabled, allow_divergence
                )
    return [o for o in outputs if o is not None]


def _stacked(per: list[tuple[Any, ...]]) -> list[Any]:
    """The lockstep kernel's arguments from the one-trial kernel's of each trial."""
    n_max = max(len(args[0]) for args in per)
    lanes = [
        np.array([padded(args[i], n_max) if i < 4 else args[i] for args in per]) for i in _PER_TRIAL_ARGS
    ]
    return [*lanes[:7], per[0][7], *lanes[7:], *per[0][12:]]


#: Positions of the kernel's per-trial arguments (the series first), in the lockstep
#: kernel's order: y, u, gain, ch, p, mass, Ts, q, R, x0, P0 (n_sub and the A-EKF's settings,
#: positions 7 and 12 on, are the batch's).
_PER_TRIAL_ARGS = (0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11)


def _kernel_args(
    obs: Observations,
    model: NominalModel,
    q: tuple[float, ...],
    q_units: QUnits,
    r_scale: float,
    p0: tuple[float, ...],
    substeps: int,
    a: AdaptiveSettings,
) -> tuple[Any, ...]:
    """The filter kernel's arguments for one trial (:func:`fddbench.estimation.lanes.run_filter`)."""
    return (
        np.ascontiguousarray(obs.y, dtype=float),
        np.ascontiguousarray(obs.u, dtype=float),
        np.ascontiguousarray(model.gain, dtype=float),
        np.ascontiguousarray(model.ch_const, dtype=float),
        model.vector,
        model.plant.actuator.M,
        model.sample_period_s,
        int(substeps),
        q_in_si(q, q_units, model),
        r_scale * model.measurement_variance,
        initial_state(obs, model),
        np.diag(np.array(p0, dtype=float)),
        a.enabled,
        a.window_n,
        a.rise_s,
        a.theta1,
        a.lam,
        a.gamma0,
        a.gamma1,
        INNOVATION_KINDS.index(a.innovation),
        a.baseline_n,
        a.fault_only,
        a.prediction_substeps,
        a.prediction_restart,
    )


def _filter_output(
    out: tuple[np.ndarray, ...],
    model: NominalModel,
    epsilon: float,
    persistence_s: float,
    adaptive: bool,
    allow_divergence: bool,
) -> DetectorOutput:
    """The detector's output from the kernel's (see :func:`run_augmented_filter`)."""
    X, Pd, innov, S, theta, I_raw, I_cmp = out
    bad = ~(np.isfinite(X).all(axis=1) & np.isfinite(Pd).all(axis=1) & np.isfinite(innov) & np.isfinite(S))
    diverged = np.zeros(X.shape[0])
    if bad.any():
        k = int(np.argmax(bad))
        diverged[k:] = 1.0
        if allow_divergence:
            last = max(k - 1, 0)
            for arr in (X, Pd, innov, S, theta, I_raw, I_cmp):
                arr[k:] = arr[last] if np.all(np.isfinite(arr[last])) else 0.0
        else:  # the harness sees the first non-finite sample: a diverged run, scored before it
            for arr in (X, Pd, innov, S, theta, I_raw, I_cmp):
                arr[k:] = np.nan
    x4 = X[:, 3]
    indicator = band_indicator(x4)
    alarm = band_alarm(x4, epsilon, persistence_s, model.sample_period_s)
    traces = {
        "innovation": innov,
        "innovation_variance": S,
        "estimate_at_bound": ((x4 <= X4_MIN) | (x4 >= X4_MAX)).astype(float),
    }
    if allow_divergence:
        traces["diverged"] = diverged
    if adaptive:
        traces.update({"theta": theta, "innovation_integral": I_raw, "innovation_statistic": I_cmp})
    return DetectorOutput(
        alarm=alarm,
        indicator=indicator,
        threshold=-epsilon,
        estimate=x4.copy(),
        variance=Pd[:, 3].copy(),
        states=X,
        state_variances=Pd,
        traces=traces,
    )


def run_unscented(*args: Any) -> tuple[np.ndarray, ...]:
    """The UKF kernel (:func:`fddbench.estimation.unscented.run_ukf`), its compiled copy when
    usable: ``(X, Pd, innov, S)``."""
    from ..aot import kernel

    return kernel("run_ukf")(*args)


def filter_tuning_problem(t: Any) -> tuple[str, str] | None:
    """The first invalid value, as ``(key, problem)``, of the settings the built-in filters
    share (``q``, ``p0``, ``r_scale``, ``substeps``, ``epsilon``, ``persistence_s``), or None."""
    if len(t.q) != 4 or any(v < 0 for v in t.q):
        return "q", "needs 4 non-negative entries"
    if len(t.p0) != 4 or any(v <= 0 for v in t.p0):
        return "p0", "needs 4 positive entries"
    if t.r_scale <= 0:
        return "r_scale", "must be > 0"
    if t.substeps < 1:
        return "substeps", "must be >= 1"
    if t.epsilon < 0 or t.persistence_s < 0:
        return "epsilon", "epsilon and persistence_s must be >= 0"
    return None
