"""Throughput of the truth simulation: compiled kernel vs readable numpy reference.

Run: ``python benchmarks/bench_plant.py``. Prints samples/s at 10 RK4 substeps per sample
(the figure the simulation issue sets its target on) and at the default 100 substeps.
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


if __name__ == "__main__":
    bench(10)
    bench(100, n_compiled=50_000, n_reference=30)
