"""The leaderboard: a fixed suite, run by CI, rendered to ``leaderboard/results.csv`` and README.

- :mod:`.suite`: the suite file and its checks;
- :mod:`.compute`: campaigns, calibration to one false-alarm budget, aggregation, ranks;
- :mod:`.render`: ``results.csv``, ``results.json`` and the README's tables;
- :mod:`.check`: generating the files, and checking the committed ones.

``fddbench leaderboard`` regenerates the files; ``fddbench leaderboard --check`` regenerates into a
temporary folder and reports every cell that differs, at displayed precision, so floating-point
noise in the last bits across machines does not matter but any real change does.
"""

from __future__ import annotations

from .check import check, diff_results, generate
from .compute import compute
from .render import render_csv, render_readme
from .suite import GENERATED_BY, Suite, inputs_hash, load_suite

__all__ = [
    "GENERATED_BY",
    "Suite",
    "check",
    "compute",
    "diff_results",
    "generate",
    "inputs_hash",
    "load_suite",
    "render_csv",
    "render_readme",
]
