"""Campaign throughput: runs/s of addsafe-disconnection with EKF + A-EKF at --jobs 1 and 2,
and its ratio to the C -O3 anchor of ``../shared/perf-anchor`` built and run in the same sitting.

Run: ``python benchmarks/bench_campaign.py [RUNS]`` (default 200) on an idle machine. Also
prints the harness share: the machine's busy CPU time during the campaign that is not the
simulation and detector kernels (pool, sandbox messages, scoring, CSV, summary).
The anchor's formula (its README): seconds per run = 200 000 / (10 P) + 2 x 20 000 / E, with P
the C plant's samples/s (10 RK4 steps each) and E its EKF steps/s; runs/s on c cores = c / that.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def busy_core_seconds() -> float:
    """CPU time the whole machine has spent busy since boot [core-s] (Linux; 0 elsewhere)."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return 0.0
    user, nice, system, _idle, _iowait, irq, softirq = (int(f) for f in fields[:7])
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "perf-anchor" / "ekf.c"


def anchor_runs_per_s(cores: int) -> float | None:
    """Build the C anchor with gcc -O3 and return its runs/s on ``cores`` cores (None if absent)."""
    if not ANCHOR.is_file():
        return None
    with tempfile.TemporaryDirectory() as d:
        exe = Path(d) / "ekf_bench"
        subprocess.run(["gcc", "-O3", "-march=native", "-DSTANDALONE", str(ANCHOR), "-o", str(exe), "-lm"],
                       check=True, capture_output=True)  # fmt: skip
        out = subprocess.run([str(exe), "7"], check=True, capture_output=True, text=True).stdout
    P = float(re.search(r"plant_c samples/s median ([0-9.e+]+)", out).group(1))
    E = float(re.search(r"ekf_c\s+steps/s\s+median ([0-9.e+]+)", out).group(1))
    seconds = 200_000 / (10 * P) + 2 * 20_000 / E
    print(f"C anchor: P = {P:.3g} plant samples/s, E = {E:.3g} EKF steps/s")
    print(f"C anchor: {cores / seconds:.1f} runs/s on {cores} cores")
    return cores / seconds


def main(runs: int = 200) -> None:
    """Print runs/s at 1 and 2 jobs, the harness share, and the ratio to the C anchor."""
    per_run = kernel_seconds_per_run()
    print(f"kernels alone (simulate + ekf + aekf): {1 / per_run:.1f} runs/s on one core")
    run_campaign(["ekf", "aekf"], scenarios=["addsafe-disconnection"], runs=2, jobs=1)  # warm caches
    rates = {}
    for jobs in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            busy0 = busy_core_seconds()
            t0 = time.perf_counter()
            run_campaign(["ekf", "aekf"], scenarios=["addsafe-disconnection"], runs=runs, jobs=jobs, out=d)
            dt = time.perf_counter() - t0
            busy = busy_core_seconds() - busy0
        rates[jobs] = runs / dt
        line = f"--jobs {jobs}: {runs / dt:7.1f} runs/s ({dt:.1f} s for {runs} runs)"
        if busy > 0:
            # The detectors run in their own sandbox processes (side by side even at --jobs 1),
            # so the harness is measured in CPU time of the whole machine, not in wall time.
            line += f"; CPU {busy:.1f} core-s, harness share {max(0.0, 1 - per_run * runs / busy):.0%}"
        print(line)
    print(f"scaling jobs 2 / jobs 1: {rates[2] / rates[1]:.2f}x")
    cores = min(2, os.cpu_count() or 1)
    anchor = anchor_runs_per_s(cores)
    if anchor:
        print(f"ratio campaign (--jobs {cores}) / C anchor: {rates[cores] / anchor:.2f} (goal >= 0.5)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
