"""Start-up time of the command line: wall time of short commands (median of repeats).

Run on a quiet machine: ``python benchmarks/bench_startup.py``. Goal (issue #15): under 0.5 s
for ``--help`` and ``list ...``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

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


def main() -> None:
    wall(["--version"], 1)  # warm the page cache
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    print(f"{'python -c pass':<28} {time.perf_counter() - t0:6.3f} s  (interpreter alone)")
    for args in COMMANDS:
        print(f"{'fddbench ' + ' '.join(args):<28} {wall(args):6.3f} s")


if __name__ == "__main__":
    main()
