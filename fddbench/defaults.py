"""Defaults shared by the commands and the API, in a module that imports nothing heavy."""

from __future__ import annotations

#: Scenarios of ``fddbench run`` when none is given.
DEFAULT_SCENARIOS = ("addsafe-disconnection", "addsafe-nominal")
#: Runs per scenario.
DEFAULT_RUNS = 50
#: Most runs per scenario a campaign takes: a million 20 s runs is ~5 CPU-days; more is a typo.
MAX_RUNS = 1_000_000
#: Fault-free training runs per flight condition for detectors that learn (``fit``).
DEFAULT_TRAIN_RUNS = 20
#: First run index of training trials: far past any evaluation or calibration index.
TRAIN_FIRST_RUN = 1_000_000_000
#: Matched-truth trials a campaign integrates in lockstep, one per SIMD lane
#: (:mod:`fddbench.plant.lanes`): two AVX2 vectors of four, which measured faster per trial
#: than one (docs/benchmarks.md, ``benchmarks/bench_plant.py``).
LOCKSTEP_LANES = 8
#: Master seed of every command (run, compare, simulate, plot, sweep).
DEFAULT_SEED = 2026
#: Per-run detector time limit [s].
DEFAULT_TIME_LIMIT_S = 60.0
#: Fault-free runs of ``check-detector``'s false-alarm check.
DEFAULT_FAULT_FREE_RUNS = 20
