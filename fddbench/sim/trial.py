"""What one simulated run produces: observations for detectors and truth for scoring."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from ..plant.params import TruthDynamics


def padded(series: np.ndarray, n: int) -> np.ndarray:
    """``series`` continued to ``n`` samples on its last value, for a lockstep batch of trials
    of different lengths: finite inputs for a shorter trial's lane, whose outputs past its own
    end are never read (the kernels are causal)."""
    if series.size == n:
        return series
    return np.concatenate([series, np.repeat(series[-1:], n - series.size)])


class Deferred:
    """A series computed when it is first read, ``fn(*args)``: what a campaign never reads
    (the truth's rod force, for figures) costs nothing there.

    Parameters
    ----------
    fn : callable
        Returns the series.
    *args
        Its arguments (arrays are kept by reference, not copied).
    """

    __slots__ = ("args", "fn")

    def __init__(self, fn: Callable[..., np.ndarray], *args: Any) -> None:
        self.fn = fn
        self.args = args

    def __call__(self) -> np.ndarray:
        """The series."""
        return self.fn(*self.args)


class _OnFirstRead:
    """A frozen dataclass's field that takes an array or a :class:`Deferred`, and reads as the
    array (the deferred one computed once, on the first read)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_" + name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _OnFirstRead: ...
    @overload
    def __get__(self, obj: object, owner: type | None = None) -> np.ndarray: ...
    def __get__(self, obj: object | None, owner: type | None = None) -> Any:
        if obj is None:  # dataclasses ask the class for a default: there is none
            raise AttributeError(self.slot[1:])
        value = obj.__dict__[self.slot]
        if isinstance(value, Deferred):
            value = obj.__dict__[self.slot] = value()
        return value

    def __set__(self, obj: object, value: np.ndarray | Deferred) -> None:
        obj.__dict__[self.slot] = value


@dataclass(frozen=True)
class Observations:
    """What the flight-control computer sees, sample by sample; all a detector may use.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    x_cmd : ndarray, shape (n,)
        Commanded rod position [m].
    u : ndarray, shape (n,)
        Normalised valve command sent at ``t_k`` and held until ``t_k+1`` [-].
    y : ndarray, shape (n,)
        Measured rod position [m] (noise and quantisation included).
    qbar, alpha, p, V : ndarray, shape (n,)
        Measured flight data: dynamic pressure [Pa], angle of attack [rad], roll rate [rad/s],
        true airspeed [m/s].
    """

    t: np.ndarray
    x_cmd: np.ndarray
    u: np.ndarray
    y: np.ndarray
    qbar: np.ndarray
    alpha: np.ndarray
    p: np.ndarray
    V: np.ndarray

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def sample_period_s(self) -> float:
        """Sample period [s]."""
        return float(self.t[1] - self.t[0]) if self.n_samples > 1 else 0.0

    @classmethod
    def from_frame(cls, frame: Any, source: str = "frame") -> Observations:
        """Observations from a table in the recording format (:mod:`fddbench.sim.recording`:
        columns ``t_s``, ``x_cmd_m``, ``u``, ``y_m``, ``qbar_pa``, ``alpha_rad``, ``p_rad_s``,
        ``v_mps``), checked as a recording is: one line naming the column and row of a problem.

        Parameters
        ----------
        frame : DataFrame
            One row per sample.
        source : str
            What to name in an error (a file name).

        Raises
        ------
        fddbench.sim.recording.RecordingError
        """
        from .recording import observations_from_frame

        return observations_from_frame(frame, source)

    def to_frame(self) -> Any:
        """These observations as a table in the recording format (see :meth:`from_frame`)."""
        from .recording import observations_frame

        return observations_frame(self)

    def head(self, n: int) -> Observations:
        """The first ``n`` samples (used to check that detectors are causal)."""
        return Observations(**{k: v[:n].copy() for k, v in vars(self).items()})

    def replace_signals(self, **signals: np.ndarray) -> Observations:
        """Copy with some signals replaced."""
        data = {k: v.copy() for k, v in vars(self).items()}
        data.update(signals)
        return Observations(**data)


@dataclass(frozen=True)
class Truth:
    """Simulation truth, never shown to detectors.

    Attributes
    ----------
    x : ndarray, shape (n, 4)
        Rod position [m], velocity [m/s], pressure difference / Ps [-], connection [-] at the
        sample times.
    fault : ndarray of bool, shape (n,)
        Fault active over the interval starting at each sample.
    alpha : ndarray, shape (n,)
        True local angle of attack at the aileron, gust included [rad].
    aero_force : ndarray, shape (n,)
        Aerodynamic force carried by the rod [N] (zero once disconnected). May be given as a
        :class:`Deferred`, computed when first read.
    p : ndarray, shape (n,)
        True roll rate [rad/s].
    u_valve : ndarray, shape (n,)
        What the valve received after the fault's effects [-]; equals the computer's command
        ``Observations.u`` unless a fault acts downstream of it (runaway, oscillation).
    fault_kind : str
        The scenario's fault kind (``none`` for a fault-free scenario).
    fault_values : dict
        The fault's drawn values (magnitudes, direction) for this run.
    hidden : ndarray, shape (n, 5), optional
        With the realistic truth: spool position [-] and rate [1/s], surface position [m] and
        velocity [m/s] in rod coordinates, the position sensor's demodulated position [m].
    dynamics : fddbench.TruthDynamics, optional
        The truth-only dynamics of this run (every effect off: the matched truth).
    """

    x: np.ndarray
    fault: np.ndarray
    alpha: np.ndarray
    aero_force: _OnFirstRead = _OnFirstRead()
    p: np.ndarray | None = None
    u_valve: np.ndarray | None = None
    fault_kind: str = "none"
    fault_values: dict[str, float] = field(default_factory=dict)
    hidden: np.ndarray | None = None
    dynamics: TruthDynamics | None = None


@dataclass(frozen=True)
class Trial:
    """One simulated run.

    Attributes
    ----------
    scenario_id : str
    run : int
    seed : int
        Master seed; the run's own seed is child ``run`` of ``SeedSequence(seed)``.
    observations : Observations
    truth : Truth
    fault_time : float or None
        Fault onset on the sample grid [s]; None for a fault-free run.
    parameters : dict
        The sampled (true) parameters of this run.
    """

    scenario_id: str
    run: int
    seed: int
    observations: Observations
    truth: Truth
    fault_time: float | None
    parameters: dict[str, float | None] = field(default_factory=dict)

    def to_frame(self) -> Any:
        """What a detector may see of this trial, as a table in the recording format
        (:meth:`Observations.to_frame`); the truth is :meth:`truth_frame`, kept apart."""
        return self.observations.to_frame()

    def truth_frame(self) -> Any:
        """The truth at the sample times: ``t_s``, ``x1_m``, ``x2_mps``, ``x3``, ``x4``,
        ``fault`` (0/1), ``alpha_true_rad`` and ``p_true_rad_s`` when known."""
        import pandas as pd

        x = self.truth.x
        frame = pd.DataFrame({"t_s": self.observations.t, "x1_m": x[:, 0], "x2_mps": x[:, 1], "x3": x[:, 2],
                              "x4": x[:, 3], "fault": self.truth.fault.astype(np.int8),
                              "alpha_true_rad": self.truth.alpha})  # fmt: skip
        if self.truth.p is not None:
            frame["p_true_rad_s"] = self.truth.p
        return frame

    def head(self, n: int) -> Trial:
        """The first ``n`` samples of the trial (a diverged run is scored on them)."""
        import dataclasses

        tr = self.truth

        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[:n]

        truth = dataclasses.replace(
            tr, x=tr.x[:n], fault=tr.fault[:n], alpha=tr.alpha[:n], aero_force=tr.aero_force[:n],
            p=cut(tr.p), u_valve=cut(tr.u_valve), hidden=cut(tr.hidden),
        )  # fmt: skip
        obs = Observations(**{k: v[:n] for k, v in vars(self.observations).items()})
        return dataclasses.replace(self, observations=obs, truth=truth)
