"""Start-up time of the command line: wall time of short commands (median of repeats).

Run on a quiet machine: ``python benchmarks/bench_startup.py``. Goals (issue #15): under 0.5 s
for ``--help`` and ``list ...``; ``run --detector aekf --runs 5``: its first row written within
2 s with a warm compile cache, and at most 4 s later with an empty one (``NUMBA_CACHE_DIR``
pointed at a new folder, so numba compiles every kernel as on a fresh install).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = (["--help"], ["--version"], ["list", "detectors"], ["list", "scenarios"], ["list", "faults"],
            ["list", "tunings"], ["run", "--help"])  # fmt: skip


def wall(args: list[str], repeats: int = 5) -> float:
    """Median wall time [s] of ``python -m fddbench ARGS``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "fddbench", *args], capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def first_row(cache_dir: str | None) -> tuple[float, float]:
    """(seconds until runs.csv holds its first row, total seconds) of ``run -d aekf --runs 5``."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    with tempfile.TemporaryDirectory() as d:
        runs = Path(d) / "out" / "runs.csv"
        cmd = [sys.executable, "-m", "fddbench", "run", "-d", "aekf", "--runs", "5", "-q"]
        cmd += ["-o", str(runs.parent)]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL)
        first = None
        while proc.poll() is None:
            if first is None and runs.exists() and runs.read_bytes().count(b"\n") >= 2:
                first = time.perf_counter() - t0
            time.sleep(0.005)
        total = time.perf_counter() - t0
    return (first if first is not None else total), total


def main() -> None:
    wall(["--version"], 1)  # warm the page cache
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    print(f"{'python -c pass':<28} {time.perf_counter() - t0:6.3f} s  (interpreter alone)")
    for args in COMMANDS:
        print(f"{'fddbench ' + ' '.join(args):<28} {wall(args):6.3f} s")
    # Warm and cold runs alternate, and the cold start's cost is the median of the pairs'
    # differences: the VM's speed drifts within minutes.
    warm, cold = [], []
    for _ in range(PAIRS):
        warm.append(first_row(None))
        with tempfile.TemporaryDirectory() as cache:
            cold.append(first_row(cache))
    print(f"run -d aekf --runs 5, warm:   first row {statistics.median(w[0] for w in warm):.2f} s, "
          f"done {statistics.median(w[1] for w in warm):.2f} s (median of {PAIRS})")  # fmt: skip
    print(f"run -d aekf --runs 5, cold:   first row {statistics.median(c[0] for c in cold):.2f} s, "
          f"done {statistics.median(c[1] for c in cold):.2f} s (empty cache, median of {PAIRS})")  # fmt: skip
    extra = statistics.median(c[0] - w[0] for w, c in zip(warm, cold, strict=True))
    print(f"cold start costs {extra:.2f} s more before the first row (median of {PAIRS} pairs; goal <= 4 s)")


#: Alternating warm / cold first-row measurements.
PAIRS = 3

if __name__ == "__main__":
    main()
