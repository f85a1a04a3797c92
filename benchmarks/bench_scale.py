"""Large fault-free campaigns: runs/s with local processes and on a Dask LocalCluster, the
parent's peak memory, and the false-alarm-rate bound such a campaign can show.

Run: ``python benchmarks/bench_scale.py [RUNS]`` (default 4000) on an otherwise idle machine.
Each campaign is ``-d ekf -s addsafe-nominal`` (the issue's 100 000-run case, shorter); the
memory of the full 100 000 runs is measured with the CLI (README, "Scale").
"""

from __future__ import annotations

import os
import resource
import sys
import tempfile
import time

from fddbench.score.stats import wilson_interval
from fddbench.study.campaign import run_campaign


def _campaign(runs: int, **kw) -> float:
    """Wall time of one campaign [s] (output to a temporary folder, as the CLI writes it)."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=runs, out=d, **kw)
        return time.perf_counter() - t0


def main(runs: int = 4000) -> None:
    """Print runs/s for --jobs 1, --jobs 2 and a 2-worker LocalCluster, and the FA bound."""
    cores = os.cpu_count() or 1
    run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=2, jobs=1)  # warm the compile cache
    rates = {}
    for jobs in (1, min(2, cores)):
        dt = _campaign(runs, jobs=jobs)
        rates[f"jobs {jobs}"] = runs / dt
        print(f"--jobs {jobs}: {runs / dt:7.1f} runs/s ({dt:.1f} s for {runs} runs)")
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print("Dask not installed: pip install 'fddbench[dask]'")
    else:
        with (
            LocalCluster(n_workers=min(2, cores), threads_per_worker=1, processes=True) as cluster,
            Client(cluster),
        ):
            _campaign(2, scheduler=cluster.scheduler_address)  # workers import and load kernels
            dt = _campaign(runs, scheduler=cluster.scheduler_address)
        rates["dask"] = runs / dt
        print(f"Dask LocalCluster, {min(2, cores)} workers x 1 thread: {runs / dt:7.1f} runs/s")
    best = max(rates.values())
    per_core_hour = best / min(2, cores) * 3600
    print(f"runs per hour per core (best of the above): {per_core_hour:,.0f}")
    for n in (10_000, 100_000, 1_000_000):
        hi = wilson_interval(0, n)[1]
        print(f"0 false-alarm runs in {n:>9,} runs: rate < {hi:.1e} (Wilson 95 %)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"this process's peak RSS: {peak:.0f} MB")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4000)
