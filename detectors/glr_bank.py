"""``glr-bank``: detect with the innovation CUSUM, then name the fault with a bank of hypotheses.

Detection is ``innovation-cusum``'s (the EKF's normalised innovations into a two-sided Page
CUSUM; the same statistic, threshold and alarm). Isolation is a generalised-likelihood-ratio
bank with one hypothesis per kind of the fault catalogue, each hypothesis's signature predicted
through the nominal model (:mod:`fddbench.estimation.signatures`):

1. At the start ``k_a`` of each alarm episode, the change time is Page's estimate: the last
   sample before ``k_a`` at which the alarming sum was zero (at most ``lookback_s`` back).
2. From ``first_decision_s`` after ``k_a`` on, every ``decision_every_s`` until the window
   reaches ``window_s``, each hypothesis predicts the rod measurement over ``[c, k]`` from the
   EKF's state at ``c`` and the valve commands sent since, its parameters fitted, and is scored
   by the Bayesian information criterion of its residual. The label is the best hypothesis
   (nothing for ``none``); it holds until the next decision, and the last one until the next
   alarm starts (the loop compensating a sensor bias ends the alarm, not the fault).
3. An offset left by the model's error looks like a sensor bias; a sinusoid plus that offset
   that leaves less than ``oscillation_ratio`` of the bias hypothesis's residual names an
   oscillation instead.

Every decision uses samples up to its own, so the labels are causal like the alarm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fddbench.detector import Detector, DetectorOutput, NominalModel, Observations

if TYPE_CHECKING:  # imported when it runs: listing or building a detector must not load numba
    from fddbench.estimation.signatures import BankGrid

from .innovation_cusum import CusumRun, InnovationCusumTuning, cusum_on_innovations


@dataclass(frozen=True)
class GLRBankTuning(InnovationCusumTuning):
    """Tuning of the GLR bank: the innovation CUSUM's keys, and the isolation's.

    Attributes
    ----------
    first_decision_s : float
        Time from an alarm's start to the first isolation decision [s].
    decision_every_s : float
        Time between decisions [s].
    window_s : float
        Longest window from the change time; the last decision holds after it [s].
    lookback_s : float
        Longest time the change time is put before the alarm's start [s].
    oscillation_ratio : float
        Share of the bias hypothesis's residual under which a sinusoid names an oscillation.
    leak_factors : tuple of float
        Leakage multiples tried by the ``leakage`` hypothesis.
    supply_fractions : tuple of float
        Supply-pressure fractions tried by ``pressure-loss``.
    frequency_min_hz, frequency_max_hz, frequency_step_hz : float
        Frequencies tried by ``oscillation`` [Hz].
    """

    first_decision_s: float = 0.6
    decision_every_s: float = 0.2
    window_s: float = 2.5
    lookback_s: float = 1.0
    oscillation_ratio: float = 0.3
    leak_factors: tuple[float, ...] = (5.0, 10.0, 20.0, 30.0, 50.0, 80.0)
    supply_fractions: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
    frequency_min_hz: float = 0.8
    frequency_max_hz: float = 10.4
    frequency_step_hz: float = 0.1

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        problem = super().validate()
        if problem is not None:
            return problem
        if self.decision_every_s <= 0 or self.first_decision_s < 0:
            return "decision_every_s", "must be > 0 (and first_decision_s >= 0)"
        if self.window_s <= self.first_decision_s or self.lookback_s < 0:
            return "window_s", "must exceed first_decision_s (and lookback_s >= 0)"
        if not 0 < self.oscillation_ratio < 1:
            return "oscillation_ratio", "must be in (0, 1)"
        if not self.leak_factors or any(f <= 0 for f in self.leak_factors):
            return "leak_factors", "needs at least one factor > 0"
        if not self.supply_fractions or any(not 0 < f <= 1 for f in self.supply_fractions):
            return "supply_fractions", "needs at least one fraction in (0, 1]"
        if not 0 < self.frequency_min_hz <= self.frequency_max_hz or self.frequency_step_hz <= 0:
            return "frequency_min_hz", "needs 0 < frequency_min_hz <= frequency_max_hz, step > 0"
        return None


class GLRBank(Detector):
    """Innovation CUSUM for the alarm; a GLR bank over the catalogue's kinds for the label."""

    id = "glr-bank"
    summary = "innovation CUSUM alarm; names the fault kind by a GLR bank of nominal-model signatures"
    Tuning = GLRBankTuning

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Detect, then label each alarm episode (causal: a decision uses samples up to its own)."""
        t = self.tuning
        c = cusum_on_innovations(observations, model, t)
        labels = np.full(c.alarm.size, "", dtype=object)
        decisions = np.zeros(c.alarm.size)
        rising = np.flatnonzero(c.alarm & ~np.concatenate(([False], c.alarm[:-1])))
        # An alarm that starts while a window is still open belongs to it (an oscillation's
        # alarm comes and goes); one after it re-anchors. The last label is latched until then:
        # an alarm that falls once the loop compensated a fault (a sensor bias) is no cure.
        windows: list[tuple[int, int, int, int]] = []  # (alarm start, change, first, last)
        for ka in rising.tolist():
            if not windows or ka > windows[-1][3]:
                windows.append((ka, *self._window(c, ka, model.sample_period_s)))
        grid = self._grid()
        for i, window in enumerate(windows):
            until = windows[i + 1][0] if i + 1 < len(windows) else c.alarm.size
            self._label_episode(observations, model, c, window, until, grid, labels, decisions)
        return DetectorOutput(
            alarm=c.alarm,
            indicator=c.statistic,
            threshold=t.threshold,
            fault_labels=labels,
            traces={**c.traces, "isolation_decision": decisions},
        )

    def _grid(self) -> BankGrid:
        """The searched parameters' grids, from the tuning."""
        from fddbench.estimation.signatures import BankGrid

        t = self.tuning
        return BankGrid(
            leak_factors=tuple(t.leak_factors),
            supply_fractions=tuple(t.supply_fractions),
            frequencies_hz=tuple(
                np.arange(t.frequency_min_hz, t.frequency_max_hz + 1e-9, t.frequency_step_hz)
            ),
        )

    def _window(self, c: CusumRun, ka: int, ts: float) -> tuple[int, int, int]:
        """Change time, first decision and last decision of the alarm starting at ``ka``."""
        t = self.tuning
        side = c.up if c.up[ka] >= c.down[ka] else c.down
        back = max(0, ka - round(t.lookback_s / ts))
        zeros = np.flatnonzero(side[back : ka + 1] == 0.0)
        start = back + (int(zeros[-1]) if zeros.size else 0)
        first = ka + round(t.first_decision_s / ts)
        return start, first, max(first, start + round(t.window_s / ts))

    def _label_episode(
        self,
        obs: Observations,
        model: NominalModel,
        c: CusumRun,
        window: tuple[int, int, int, int],
        until: int,
        grid: BankGrid,
        labels: np.ndarray,
        decisions: np.ndarray,
    ) -> None:
        ka, start, first, last = window
        every = max(1, round(self.tuning.decision_every_s / model.sample_period_s))
        assert c.ekf.states is not None  # the augmented filter always returns its states
        x0 = c.ekf.states[start]
        act = model.plant.actuator
        label = labels[ka - 1] if ka > 0 else ""
        for k in range(ka, until):
            if first <= k <= last and (k - first) % every == 0:
                label = self._decide(obs, model, grid, x0, start, k, act.M, act.m_rod)
                decisions[k] = 1.0
            labels[k] = label

    def _decide(
        self,
        obs: Observations,
        model: NominalModel,
        grid: BankGrid,
        x0: np.ndarray,
        start: int,
        k: int,
        mass: float,
        rod_mass: float,
    ) -> str:
        from fddbench.estimation.signatures import bank_rss, bank_scores

        w = slice(start, k + 1)
        rss, osc_offset = bank_rss(
            obs.y[w], obs.t[w] - obs.t[start], obs.u[w], model.gain[w], model.ch_const[w],
            x0, model.vector, mass, rod_mass, model.sample_period_s, grid,
        )  # fmt: skip
        scores = bank_scores(rss, k + 1 - start, model.measurement_variance)
        best = min(scores, key=lambda h: scores[h])
        if best == "sensor-bias" and osc_offset < self.tuning.oscillation_ratio * rss["sensor-bias"][0]:
            best = "oscillation"
        return "" if best == "none" else best
