"""Start-up time of the command line: wall time of short commands (median of repeats).

Run on a quiet machine: ``python benchmarks/bench_startup.py``. Goals (issue #15): under 0.5 s
for ``--help`` and ``list ...``; ``run --detector aekf --runs 5``: its first row written within
2 s with a warm compile cache, and at most 4 s later with an empty one (``NUMBA_CACHE_DIR``
pointed at a new folder, so numba compiles every kernel it needs as on a fresh install).

The install compiles the hot kernels ahead of time (``fddbench.aot``); the benchmark prints
whether they are in use, and measures the same pairs with ``FDDBENCH_AOT=0`` too: the cold
start of an install without them (no C compiler at install, or kernels edited since).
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


def first_row(cache_dir: str | None, aot: bool = True) -> tuple[float, float]:
    """(seconds until runs.csv holds its first row, total seconds) of ``run -d aekf --runs 5``."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    env["FDDBENCH_AOT"] = "1" if aot else "0"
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
    from fddbench import aot

    print(f"ahead-of-time kernels: {aot.status()}")
    for use_aot in (True, False):
        label = "" if use_aot else " (FDDBENCH_AOT=0)"
        first_row(None, use_aot)  # the JIT's own cache is warm from here on
        # Warm and cold runs alternate, and the cold start's cost is the median of the pairs'
        # differences: the VM's speed drifts within minutes.
        warm, cold = [], []
        for _ in range(PAIRS):
            warm.append(first_row(None, use_aot))
            with tempfile.TemporaryDirectory() as cache:
                cold.append(first_row(cache, use_aot))
        for name, rows in (("warm", warm), ("cold", cold)):
            first = statistics.median(r[0] for r in rows)
            done = statistics.median(r[1] for r in rows)
            note = " empty cache," if name == "cold" else ""
            print(f"run -d aekf --runs 5{label}, {name}: first row {first:.2f} s, done {done:.2f} s"
                  f" ({note} median of {PAIRS})".replace("( ", "("))  # fmt: skip
        extra = statistics.median(c[0] - w[0] for w, c in zip(warm, cold, strict=True))
        print(f"cold start{label} costs {extra:.2f} s more before the first row "
              f"(median of {PAIRS} pairs; goal <= 4 s)")  # fmt: skip


#: Alternating warm / cold first-row measurements.
PAIRS = 3

if __name__ == "__main__":
    main()
