"""The GLR bank's signatures: predictions against the plant's kernel, each hypothesis winning on
its own constructed window, and the bank covering the fault catalogue."""

from __future__ import annotations

import numpy as np
import pytest

import fddbench
from fddbench.detector import NominalModel
from fddbench.estimation.signatures import HYPOTHESES, BankGrid, bank_rss, bank_scores, predict_rod
from fddbench.plant.kernels import open_loop
from fddbench.sim.faults import FAULTS

GRID = BankGrid((5.0, 10.0, 20.0, 30.0, 50.0), (0.2, 0.3, 0.4, 0.5), tuple(np.arange(0.8, 10.4, 0.1)))


@pytest.fixture(scope="module")
def window() -> dict:
    """Two seconds of a fault-free trial's commands and load terms, with the nominal model."""
    sc = fddbench.load_scenario("addsafe-nominal")
    trial = fddbench.simulate(sc, 0, 7)
    model = NominalModel.from_scenario(sc, trial.observations)
    w = slice(900, 1100)
    o = trial.observations
    return {
        "u": o.u[w].copy(), "gain": model.gain[w].copy(), "ch": model.ch_const[w].copy(),
        "t": o.t[w] - o.t[w.start], "x0": trial.truth.x[w.start, :3].copy(), "model": model,
    }  # fmt: skip


def _predict(win: dict, **kw: float) -> np.ndarray:
    m = win["model"]
    a = {"u": win["u"], "mass": m.plant.actuator.M, "x4": 1.0, "leak": 1.0, "supply": 1.0, "sub": 4}
    a.update(kw)
    x1, x2, x3 = win["x0"]
    ts = m.sample_period_s
    return predict_rod(x1, x2, x3, a["u"], win["gain"], win["ch"], m.vector, a["mass"], a["x4"], a["leak"],
                       a["supply"], int(a["sub"]), ts / a["sub"])  # fmt: skip


def test_the_bank_has_one_hypothesis_per_catalogue_kind() -> None:
    assert set(HYPOTHESES) == set(FAULTS) | {"none"}


def test_nominal_prediction_is_the_plant_kernels_open_loop(window: dict) -> None:
    m = window["model"]
    x0 = np.array([*window["x0"], 1.0])
    ts, mass = m.sample_period_s, m.plant.actuator.M
    ref = open_loop(x0, 4, ts / 4, window["u"], mass, window["gain"], window["ch"], m.vector)
    np.testing.assert_allclose(_predict(window), ref[:, 0], rtol=0, atol=1e-15)


def _constructed(win: dict, kind: str, rng: np.random.Generator) -> np.ndarray:
    base, t, n = _predict(win), win["t"], win["t"].size
    m = win["model"]
    y = {
        "none": base,
        "sensor-bias": base + 1e-3,
        "sensor-drift": base + 1.5e-3 * t,
        "jamming": np.full(n, base[0]),
        "runaway": _predict(win, u=np.full(n, -1.0)),
        "oscillation": base + 4e-4 * np.sin(2 * np.pi * 3.3 * t + 0.4),
        "leakage": _predict(win, leak=30.0),
        "pressure-loss": _predict(win, supply=0.3),
        "disconnection": _predict(win, mass=m.plant.actuator.m_rod, x4=0.0, sub=32),
    }.get(kind)
    if kind == "sensor-stuck":
        y = base.copy()
        y[60:] = y[59] + rng.normal(0, 20e-6)  # the last reading, then repeated bit for bit
        y[:60] += rng.normal(0.0, 20e-6, 60)
        return y
    assert y is not None
    return y + rng.normal(0.0, 20e-6, n)


@pytest.mark.parametrize("kind", HYPOTHESES)
def test_each_hypothesis_wins_on_its_own_signature(window: dict, kind: str) -> None:
    rng = np.random.default_rng(5)
    y = _constructed(window, kind, rng)
    m = window["model"]
    rss, _ = bank_rss(y, window["t"], window["u"], window["gain"], window["ch"], window["x0"], m.vector,
                      m.plant.actuator.M, m.plant.actuator.m_rod, m.sample_period_s, GRID)  # fmt: skip
    scores = bank_scores(rss, y.size, m.measurement_variance)
    assert min(scores, key=lambda h: scores[h]) == kind, sorted(scores.items(), key=lambda kv: kv[1])[:3]


def test_an_exact_fit_scores_finite_and_a_blown_up_prediction_infinite() -> None:
    scores = bank_scores({"a": (0.0, 1), "b": (float("inf"), 0)}, 100, 4e-10)
    assert np.isfinite(scores["a"]) and scores["b"] == float("inf")
