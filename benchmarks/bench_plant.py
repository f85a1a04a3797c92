"""Throughput of the truth simulation: compiled kernel vs readable numpy reference.

Run: ``python benchmarks/bench_plant.py``. Prints samples/s at 10 RK4 substeps per sample
(the figure the simulation issue sets its target on) and at the default 100 substeps, then the
cost per trial of the realistic truth against the matched one.
"""

from __future__ import annotations

import time

import numpy as np

from fddbench.plant.actuator import simulate_reference
from fddbench.plant.kernels import simulate_closed_loop
from fddbench.plant.params import PlantParams
from fddbench.sim.faults import Effects


def _inputs(n: int, plant: PlantParams):
    rng = np.random.default_rng(0)
    t = np.arange(n) * 1e-3
    x_cmd = 0.01 * np.sin(2 * np.pi * 0.7 * t)
    eff = Effects.healthy(n, plant.actuator)
    return (
        np.array([0.0, 0.0, 0.1]),
        x_cmd,
        2e-5 * rng.standard_normal(n),
        eff,
        np.full(n, 75000.0),
        np.full(n, -0.12),
        plant.vector(),
    )


def bench(n_sub: int, n_compiled: int = 200_000, n_reference: int = 300) -> None:
    """Print samples/s of both versions at ``n_sub`` substeps of 1e-4 s per sample."""
    plant = PlantParams.nominal()
    for label, n in (("compiled", n_compiled), ("reference", n_reference)):
        x0, x_cmd, noise, eff, gain, ch, p = _inputs(n, plant)
        common = (x0, n_sub, 1e-4, x_cmd, noise, 22e-6, 200.0)
        if label == "compiled":
            args = (*common, eff.connection, eff.mass, eff.u_offset, eff.u_override, eff.y_bias,
                    eff.jammed, gain, ch, p, eff.leak_factor, eff.supply, eff.y_hold)  # fmt: skip
            fn = simulate_closed_loop
            fn(*args)  # compile / load from cache
        else:
            args = (*common, eff.as_dict(), gain, ch, p)
            fn = simulate_reference
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            fn(*args)
            best = min(best, time.perf_counter() - t0)
        rate = n / best
        print(f"{label:<10} substeps={n_sub:<4} {rate:12.4g} samples/s  {rate * n_sub:12.4g} RK4 steps/s")


def bench_truths(rounds: int = 5, trials: int = 8) -> None:
    """Print the plant kernel's CPU time per trial of the benchmark case on the matched and on
    the realistic truth (the same runs), and their ratio (the issue's budget: <= 1.5x).

    Each truth is timed one trial at a time and in the lockstep kernel campaigns use (8 lanes;
    the matched truth at 4 too)."""
    from fddbench import load_scenario
    from fddbench.sim.simulate import (
        _PER_SAMPLE_ARGS,
        _prepare,
        simulate_closed_loop_lanes,
        simulate_realistic,
        simulate_realistic_lanes,
    )
    from fddbench.sim.simulate import simulate_closed_loop as closed_loop

    setups = {}
    for sid in ("addsafe-disconnection-matched", "addsafe-disconnection"):
        sc = load_scenario(sid)
        setups[sid] = [_prepare(sc, r, 0, None) for r in range(trials)]
    matched, realistic = setups["addsafe-disconnection-matched"], setups["addsafe-disconnection"]

    def lane_args(batch):
        out = []
        for i, values in enumerate(zip(*(s.kernel_args for s in batch), strict=True)):
            out.append(
                values[0] if i == 1 else np.array(values, dtype=None if i in _PER_SAMPLE_ARGS else float)
            )
        return out

    batches = {
        lanes: [lane_args(matched[i : i + lanes]) for i in range(0, trials, lanes)] for lanes in (4, 8)
    }
    real_batches = [lane_args(realistic[i : i + 8]) for i in range(0, trials, 8)]
    cases = {
        "matched, one trial": lambda: [closed_loop(*s.kernel_args) for s in matched],
        "matched, 4 in lockstep": lambda: [simulate_closed_loop_lanes(*b) for b in batches[4]],
        "matched, 8 in lockstep": lambda: [simulate_closed_loop_lanes(*b) for b in batches[8]],
        "realistic, one trial": lambda: [simulate_realistic(*s.kernel_args) for s in realistic],
        "realistic, 8 in lockstep": lambda: [simulate_realistic_lanes(*b) for b in real_batches],
    }
    best: dict[str, float] = {}
    for label, fn in cases.items():
        fn()  # compile / load
        best[label] = min(_cpu(fn) for _ in range(rounds)) / trials
    for label, t in best.items():
        print(f"{label:<24} {1e3 * t:7.2f} ms CPU per trial (2000 samples x 100 RK4 steps)")
    one = best["realistic, one trial"] / best["matched, one trial"]
    lock = best["realistic, 8 in lockstep"] / best["matched, 8 in lockstep"]
    print(
        f"realistic / matched: {one:.2f}x one trial at a time; {lock:.2f}x in lockstep, as campaigns run them"
    )
    for truth in ("matched", "realistic"):
        gain = best[f"{truth}, one trial"] / best[f"{truth}, 8 in lockstep"]
        print(f"{truth}: one trial / 8 in lockstep: {gain:.2f}x")


def _cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


if __name__ == "__main__":
    bench(10)
    bench(100, n_compiled=50_000, n_reference=30)
    bench_truths()
