"""The truth of several runs in lockstep (one per SIMD lane) is each run alone, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fddbench import load_scenario, simulate
from fddbench.plant.elementary import asin, exp_neg
from fddbench.sim import simulate as sim_module
from fddbench.sim.faults import FAULTS
from fddbench.sim.simulate import simulate_batch

#: The matched truth (eq. (14) as the filters model it): the one the lanes integrate.
_MATCHED = "[servo_valve.enabled=false,friction.enabled=false,lvdt.enabled=false,attachment.enabled=false]"


def _arrays(trial) -> dict:
    out = {f"obs.{k}": v for k, v in vars(trial.observations).items()}
    truth = trial.truth  # its fields as read (a deferred series computed)
    out.update({f"truth.{f.name}": getattr(truth, f.name) for f in dataclasses.fields(truth)})
    out["fault_time"], out["parameters"] = trial.fault_time, trial.parameters
    return out


def _same_trial(got, want, what) -> None:
    assert got.run == want.run and got.scenario_id == want.scenario_id, what
    a, b = _arrays(got), _arrays(want)
    assert a.keys() == b.keys(), what
    for key, value in a.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(value, b[key], equal_nan=True), (what, key)
        else:
            assert value == b[key], (what, key)


def _lockstep_calls(monkeypatch) -> list[int]:
    """Count the lanes of each lockstep call (so a test knows the batch really ran together)."""
    calls: list[int] = []
    real = sim_module.simulate_closed_loop_lanes
    monkeypatch.setattr(
        sim_module, "simulate_closed_loop_lanes", lambda *a: calls.append(len(a[0])) or real(*a)
    )
    return calls


@pytest.mark.parametrize("kind", sorted(set(FAULTS) - {"none"}))
def test_lockstep_is_alone_for_every_fault_kind(kind: str, monkeypatch) -> None:
    calls = _lockstep_calls(monkeypatch)
    sc = load_scenario(f"addsafe-{kind}{_MATCHED}")
    runs = [0, 3, 1, 7, 2]
    got = simulate_batch([(sc, r, 4) for r in runs])
    assert calls == [5]
    for trial, r in zip(got, runs, strict=True):
        _same_trial(trial, simulate(sc, run=r, seed=4), (kind, r))


@pytest.mark.parametrize("kind", sorted(set(FAULTS) - {"none"}))
def test_the_realistic_truth_in_lockstep_is_alone_for_every_fault_kind(kind: str, monkeypatch) -> None:
    calls: list[int] = []
    real = sim_module.simulate_realistic_lanes
    monkeypatch.setattr(
        sim_module, "simulate_realistic_lanes", lambda *a: calls.append(len(a[0])) or real(*a)
    )
    # The built-in scenarios' realistic truth: servo-valve, friction, LVDT, compliant attachment.
    sc = load_scenario(f"addsafe-{kind}")
    runs = [0, 3, 1]
    items = [(sc, r, 4) for r in runs] + [(load_scenario("addsafe-nominal[duration_s=12.5]"), 2, 4)]
    got = simulate_batch(items)
    assert calls == [4]
    for trial, (scen, r, seed) in zip(got, items, strict=True):
        _same_trial(trial, simulate(scen, run=r, seed=seed), (kind, r))


def test_lockstep_is_alone_for_every_scenario_family_mixed_in_one_batch(monkeypatch) -> None:
    # Nominal, the paper's, the flight envelope (other flight conditions per run), quiet air,
    # and realistic-truth runs in the same call (those are integrated alone).
    calls = _lockstep_calls(monkeypatch)
    ids = ["addsafe-nominal", "addsafe-paper", "addsafe-envelope", "addsafe-quiet", "addsafe-paper-nominal"]
    items = [(load_scenario(f"{s}{_MATCHED}"), r, 9) for s in ids for r in (0, 1)]
    items.insert(3, (load_scenario("addsafe-disconnection"), 2, 9))  # the realistic truth
    got = simulate_batch(items)
    assert calls == [8, 2]
    for trial, (sc, r, seed) in zip(got, items, strict=True):
        _same_trial(trial, simulate(sc, run=r, seed=seed), (sc.id, r))


def test_runs_of_different_lengths_share_a_batch(monkeypatch) -> None:
    calls = _lockstep_calls(monkeypatch)
    short = load_scenario(f"addsafe-runaway{_MATCHED[:-1]},duration_s=13.7]")
    long = load_scenario(f"addsafe-jamming{_MATCHED[:-1]},duration_s=23]")
    items = [(long, 0, 1), (short, 1, 1), (load_scenario(f"addsafe-nominal{_MATCHED}"), 2, 1), (short, 5, 1)]
    got = simulate_batch(items)
    assert calls == [4] and [t.observations.n_samples for t in got] == [2300, 1370, 2000, 1370]
    for trial, (sc, r, seed) in zip(got, items, strict=True):
        _same_trial(trial, simulate(sc, run=r, seed=seed), (sc.id, r))


@pytest.mark.parametrize("broken_draw", [False, True])
def test_a_failing_run_leaves_its_batch_mates_unchanged(broken_draw: bool, monkeypatch) -> None:
    """A run whose plant blows up fails alone in its lockstep batch; a run whose set-up fails
    makes its batch be set up run by run, and fails alone too."""
    sc = load_scenario(f"addsafe-disconnection{_MATCHED}")
    real = sim_module.prepare

    def prepare(scenario, runs):
        if broken_draw and any(run == 4 for run, _, _ in runs):
            raise ValueError("a broken draw")
        setups = real(scenario, runs)
        for setup in setups:
            if setup.run == 2:  # a rod of mass zero: 1 / 0 in the plant, a non-finite state
                setup.kernel_args[8][:] = 0.0
        return setups

    monkeypatch.setattr(sim_module, "prepare", prepare)
    calls = _lockstep_calls(monkeypatch)
    got = simulate_batch([(sc, r, 3) for r in range(6)])
    assert calls == ([5] if broken_draw else [6])
    assert isinstance(got[2], FloatingPointError) and "not finite from t = 0.01 s" in str(got[2])
    assert isinstance(got[4], ValueError) == broken_draw
    monkeypatch.setattr(sim_module, "prepare", real)
    for r in (0, 1, 3, 5) if broken_draw else (0, 1, 3, 4, 5):
        _same_trial(got[r], simulate(sc, run=r, seed=3), r)
    with pytest.raises(FloatingPointError):  # alone, the same failure
        monkeypatch.setattr(sim_module, "prepare", prepare)
        simulate(sc, run=2, seed=3)


def test_lockstep_off_gives_the_same_trials(monkeypatch) -> None:
    calls = _lockstep_calls(monkeypatch)
    sc = load_scenario(f"addsafe-oscillation{_MATCHED}")
    on = simulate_batch([(sc, r, 2) for r in range(3)])
    off = simulate_batch([(sc, r, 2) for r in range(3)], lockstep=False)
    assert calls == [3]
    for a, b in zip(on, off, strict=True):
        _same_trial(a, b, a.run)


def test_the_polynomial_arcsine_against_libm_over_its_domain() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [np.linspace(-1.0, 1.0, 400_001), rng.uniform(-1.0, 1.0, 200_000), rng.uniform(-0.5, 0.5, 200_000)]
    )
    x = np.concatenate([x, [0.0, -0.0, 0.5, -0.5, np.nextafter(0.5, 1.0), 1.0, -1.0, 1e-300, -5e-324]])
    got = np.array([asin.py_func(v) for v in x[::40]])  # interpreted: the same definition
    ref = np.arcsin(x[::40])
    ulp = np.abs(got - ref) / np.spacing(np.abs(ref))
    np.testing.assert_array_equal(np.signbit(got), np.signbit(ref))
    small = np.abs(x[::40]) <= 0.5
    assert ulp[small].max() <= 1.0 and ulp.max() <= 2.0
    compiled = _compiled(asin)(x)
    ulp = np.abs(compiled - np.arcsin(x)) / np.spacing(np.abs(np.arcsin(x)))
    assert ulp[np.abs(x) <= 0.5].max() <= 1.0 and ulp.max() <= 2.0
    assert np.isnan(_compiled(asin)(np.array([np.nan]))[0])


def _compiled(fn):
    """A compiled loop applying the kernel function ``fn`` to each element of an array."""
    from numba import njit

    @njit
    def many(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = fn(x[i])
        return out

    return many


def test_the_polynomial_exponential_against_libm_over_its_domain() -> None:
    many = _compiled(exp_neg)
    z = np.concatenate(
        [np.linspace(0.0, 40.0, 400_001), np.random.default_rng(2).uniform(0.0, 40.0, 200_000)]
    )
    for got in (many(z), np.array([exp_neg.py_func(v) for v in z[::97]])):
        ref = np.exp(-z[: got.size] if got.size == z.size else -z[::97])
        assert (np.abs(got - ref) / np.spacing(ref)).max() <= 1.0
    edge = many(np.array([-3.0, 40.5, 1e300, np.inf, np.nan]))
    assert edge[0] == 1.0 and (edge[1:4] == 0.0).all() and np.isnan(edge[4])
