"""Campaign throughput: runs/s of addsafe-disconnection with EKF + A-EKF at --jobs 1 and 2.

Run: ``python benchmarks/bench_campaign.py [RUNS]`` (default 200). Also prints the share of a
run's time spent outside the simulation and detector kernels (harness: pool, scoring, CSV).
"""

from __future__ import annotations

import sys
import tempfile
import time

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.study.campaign import run_campaign


def kernel_seconds_per_run(n: int = 20) -> float:
    """Simulation + both detectors for one run, measured directly (no harness) [s]."""
    sc = load_scenario("addsafe-disconnection")
    dets = [make_detector("ekf"), make_detector("aekf")]
    trial = simulate(sc, run=0, seed=0)
    for d in dets:
        d.run(trial.observations, NominalModel.from_scenario(sc, trial.observations))
    t0 = time.perf_counter()
    for run in range(n):
        trial = simulate(sc, run=run, seed=1)
        model = NominalModel.from_scenario(sc, trial.observations)
        for d in dets:
            d.run(trial.observations, model)
    return (time.perf_counter() - t0) / n


def main(runs: int = 200) -> None:
    """Print runs/s at 1 and 2 jobs and the harness share."""
    per_run = kernel_seconds_per_run()
    print(f"kernels alone (simulate + ekf + aekf): {1 / per_run:.1f} runs/s on one core")
    run_campaign(["ekf", "aekf"], scenarios=["addsafe-disconnection"], runs=2, jobs=1)  # warm caches
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            run_campaign(["ekf", "aekf"], scenarios=["addsafe-disconnection"], runs=runs, jobs=jobs, out=d)
            dt = time.perf_counter() - t0
        line = f"--jobs {jobs}: {runs / dt:7.1f} runs/s ({dt:.1f} s for {runs} runs)"
        if jobs == 1:
            line += f"; harness share {max(0.0, 1 - per_run * runs / dt):.0%} of the wall time"
        print(line)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
