"""The plugin kit reproduces the built-in filters' conventions; streaming plugins get samples."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pytest

from fddbench import load_scenario, simulate
from fddbench.detector import (
    Detector,
    FlightSample,
    NominalModel,
    StreamingDetector,
    band_alarm,
    initial_state,
)
from fddbench.estimation.kernels import predict_covariance_step


@lru_cache(maxsize=1)
def _case():
    sc = load_scenario("addsafe-disconnection")
    trial = simulate(sc, run=0, seed=3)
    return trial, NominalModel.from_scenario(sc, trial.observations)


def test_step_and_transition_are_the_filters_prediction() -> None:
    trial, m = _case()
    x = initial_state(trial.observations, m)
    assert np.array_equal(x, initial_state(float(trial.observations.y[0]), m))
    u, k = float(trial.observations.u[5]), 5
    xn, Phi = m.transition(x, u, k)
    ref_x, P, Phi_ref = x.copy(), np.zeros((4, 4)), np.zeros((4, 4))
    work = [np.zeros((4, 4))]
    predict_covariance_step(ref_x, P, m.sample_period_s / 10, u, m.gain[k], m.ch_const[k], m.vector,
                            m.plant.actuator.M, 10, Phi_ref, *work)  # fmt: skip
    np.testing.assert_array_equal(xn, ref_x)
    np.testing.assert_array_equal(Phi, Phi_ref)
    np.testing.assert_allclose(m.step(x, u, k), ref_x, rtol=1e-14, atol=1e-18)
    # Phi against finite differences of step.
    eps = np.array([1e-7, 1e-5, 1e-5, 1e-5])
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps[j]
        col = (m.step(x + d, u, k) - m.step(x - d, u, k)) / (2 * eps[j])
        np.testing.assert_allclose(Phi[:, j], col, rtol=2e-3, atol=1e-6)


def test_process_noise_and_band_decision() -> None:
    _, m = _case()
    Ts = m.sample_period_s
    np.testing.assert_allclose(
        m.process_noise((1e-5, 1e-3, 1e-3, 100.0)), np.diag([1e-5, 1e-3, 1e-3, 100.0]) * Ts**2
    )
    a = m.plant.actuator
    qn = m.process_noise((1.0, 1.0, 1.0, 1.0), "normalised")
    assert qn[0, 0] == pytest.approx(a.stroke_m**2 * Ts**2) and qn[1, 1] == pytest.approx(
        (a.phi_n / a.Ap) ** 2 * Ts**2
    )
    est = np.array([1.0, 0.01, 0.0, 0.5, -0.01, 0.015, 0.0])
    assert band_alarm(est, 0.02, 0.0, Ts).tolist() == [False, True, True, False, True, True, True]
    assert band_alarm(est, 0.02, 0.01, Ts).tolist() == [False, False, True, False, False, True, True]


@dataclass(frozen=True)
class _T:
    gain: float = 1.0


class _Echo(StreamingDetector):
    """Returns the measurement as estimate and records what each step saw."""

    id = "echo"
    summary = "test"
    Tuning = _T

    def reset(self, model: NominalModel) -> None:
        self.seen_: list = []

    def step(self, k: int, u: float, y: float, flight: FlightSample) -> tuple[bool, float, float, float]:
        self.seen_.append((k, u, y, flight))
        return y > 0.0, y, y, 1.0


def test_streaming_detector_gets_one_sample_and_may_return_estimates() -> None:
    trial, m = _case()
    o = trial.observations
    det = _Echo()
    out = det.run(o, m)
    assert len(det.seen_) == o.n_samples
    k, u, y, fl = det.seen_[7]
    assert (k, u, y) == (7, o.u[7], o.y[7]) and fl == FlightSample(o.qbar[7], o.alpha[7], o.p[7], o.V[7])
    np.testing.assert_array_equal(out.estimate, o.y)
    assert out.variance is not None and (out.variance == 1.0).all()


def test_the_removed_legacy_step_form_fails_at_class_definition() -> None:
    with pytest.raises(TypeError, match=r"step\(k, u, y, flight\)"):

        class _Legacy(StreamingDetector):
            id = "legacy"
            summary = "test"
            Tuning = _T

            def reset(self, model: NominalModel) -> None:
                pass

            def step(self, k, observations, model):  # type: ignore[override]
                return False, float(observations.y[k])


def test_a_detector_without_a_frozen_tuning_fails_at_class_definition() -> None:
    with pytest.raises(TypeError, match="Tuning must be a frozen dataclass"):

        class _NoTuning(Detector):
            id = "no-tuning"

            def run(self, observations, model):  # type: ignore[override]
                raise AssertionError

    @dataclasses.dataclass
    class _Mutable:
        x: float = 1.0

    with pytest.raises(TypeError, match="must be frozen"):

        class _MutableTuning(Detector):
            Tuning = _Mutable

            def run(self, observations, model):  # type: ignore[override]
                raise AssertionError

    @dataclasses.dataclass(frozen=True)
    class _NoDefault:
        x: float

    with pytest.raises(TypeError, match="default for every field"):

        class _NoDefaults(Detector):
            Tuning = _NoDefault

            def run(self, observations, model):  # type: ignore[override]
                raise AssertionError
