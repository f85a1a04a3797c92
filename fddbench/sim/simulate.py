"""Truth simulation of one run: command, FCC position loop, plant, sensor, fault injection."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..aot import kernel
from ..defaults import LOCKSTEP_LANES
from .scenario import RunSpec, Scenario, load_scenario
from .setup import PER_SAMPLE_ARGS as _PER_SAMPLE_ARGS
from .setup import Setup, finish, prepare
from .trial import Trial, padded


def simulate_closed_loop(*args: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fddbench.plant.kernels.simulate_closed_loop`, compiled ahead of time if installed."""
    return kernel("simulate_closed_loop")(*args)


def simulate(scenario: Scenario | str, run: int = 0, seed: int = 0, *, spec: RunSpec | None = None) -> Trial:
    """Simulate run ``run`` of ``scenario`` for master seed ``seed``.

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, a built-in id or a TOML path.
    run : int
        Run index; its randomness comes from child ``run`` of ``SeedSequence(seed)``.
    seed : int
        Master seed.
    spec : RunSpec, optional
        A draw to use instead of ``draw(scenario, run, seed)`` (for controlled experiments).

    Returns
    -------
    Trial
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    result = _alone(_prepare(scenario, run, seed, spec))
    if isinstance(result, Exception):
        raise result
    return result


def simulate_batch(
    items: Sequence[tuple[Scenario, int, int]], lockstep: bool = True
) -> list[Trial | Exception]:
    """Several runs, of one scenario or of several: the trials :func:`simulate` gives, bit for bit.

    The runs are integrated in lockstep, up to :data:`~fddbench.defaults.LOCKSTEP_LANES` at a
    time, one per SIMD lane (:mod:`fddbench.plant.lanes` for the matched truth,
    :mod:`fddbench.plant.realistic_lanes` for the realistic one; their cost against one run
    after another is in docs/benchmarks.md). Runs of different lengths share a batch (the shorter ones
    padded); runs of different substep counts, or of the two truths, do not. A run
    whose simulation fails gets its exception in its place; its batch-mates are unaffected.

    Parameters
    ----------
    items : sequence of (Scenario, int, int)
        Each run's scenario, run index and master seed.
    lockstep : bool
        False integrates each run alone (the benchmarks' comparison; the same trials).

    Returns
    -------
    list of Trial or Exception
        In the order of ``items``.
    """
    out: list[Trial | Exception] = [RuntimeError("not simulated")] * len(items)
    setups: dict[int, Setup] = {}
    for members in _grouped([id(scenario) for scenario, _, _ in items]):
        scenario = items[members[0]][0]
        ready: list[Setup | None] = []
        try:  # the runs of one scenario set up together (fddbench.sim.setup)
            ready.extend(prepare(scenario, [(items[i][1], items[i][2], None) for i in members]))
        except Exception:  # then one by one: a broken run must not stop its batch-mates
            ready.clear()
            for i in members:
                try:
                    ready.append(_prepare(scenario, items[i][1], items[i][2], None))
                except Exception as exc:
                    out[i] = exc
                    ready.append(None)
        setups.update({i: setup for i, setup in zip(members, ready, strict=True) if setup is not None})
    groups: dict[tuple[bool, int], list[int]] = {}
    for i in sorted(setups):
        setup = setups[i]
        if lockstep:  # by truth (matched or realistic) and substep count
            groups.setdefault((setup.realistic, setup.kernel_args[1]), []).append(i)
        else:
            out[i] = _alone(setup)
    for members in groups.values():
        for start in range(0, len(members), LOCKSTEP_LANES):
            batch = members[start : start + LOCKSTEP_LANES]
            if len(batch) == 1:
                out[batch[0]] = _alone(setups[batch[0]])
                continue
            results = _lockstep([setups[i] for i in batch])
            for i, result in zip(batch, results, strict=True):
                out[i] = result
    return out


def _grouped(keys: Sequence[Any]) -> list[list[int]]:
    """The positions of ``keys``, grouped by equal key, in order."""
    groups: dict[Any, list[int]] = {}
    for i, key in enumerate(keys):
        groups.setdefault(key, []).append(i)
    return list(groups.values())


def _prepare(scenario: Scenario, run: int, seed: int, spec: RunSpec | None) -> Setup:
    """The set-up of one run (a batch of one)."""
    return prepare(scenario, [(run, seed, spec)])[0]


def _alone(setup: Setup) -> Trial | Exception:
    try:
        kernel_fn = simulate_realistic if setup.realistic else simulate_closed_loop
        out = kernel_fn(*setup.kernel_args)
    except Exception as exc:
        return exc
    return _finished(setup, out)


def _lockstep(setups: list[Setup]) -> list[Trial | Exception]:
    """The trials of ``setups`` (one truth, one substep count) from one lockstep call."""
    n_max = max(s.kernel_args[3].size for s in setups)
    batch = setups[0].batch
    whole = [s.row for s in setups] == list(range(len(batch.specs))) and all(s.batch is batch for s in setups)
    args: list[Any] = []
    for i, values in enumerate(zip(*(s.kernel_args for s in setups), strict=True)):
        if i == 1:  # the substeps per sample: the batch's common loop count
            args.append(values[0])
        elif i in _PER_SAMPLE_ARGS:
            # A whole set-up batch (the usual unit) is already one block per series.
            args.append(batch.blocks[i] if whole else np.array([padded(v, n_max) for v in values]))
        else:
            args.append(np.array(values, dtype=float))
    out = (simulate_realistic_lanes if setups[0].realistic else simulate_closed_loop_lanes)(*args)
    outs = [tuple(o[j, : s.kernel_args[3].size] for o in out) for j, s in enumerate(setups)]
    results: list[tuple[int, Trial | Exception]] = []
    for members in _grouped([id(s.batch) for s in setups]):  # per set-up batch, whose rows they are
        try:
            done = finish([setups[j] for j in members], [outs[j] for j in members])
        except Exception:  # each alone, so that only the failing run fails
            done = [_finished(setups[j], outs[j]) for j in members]
        results.extend(zip(members, done, strict=True))
    return [r for _, r in sorted(results, key=lambda jr: jr[0])]


def _finished(setup: Setup, out: tuple[np.ndarray, ...]) -> Trial | Exception:
    try:
        return finish([setup], [out])[0]
    except Exception as exc:
        return exc


def simulate_realistic(*args: Any) -> tuple[np.ndarray, ...]:
    """:func:`fddbench.plant.realistic.simulate_realistic`, compiled ahead of time if installed."""
    return kernel("simulate_realistic")(*args)


def simulate_closed_loop_lanes(*args: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fddbench.plant.lanes.simulate_closed_loop_lanes`, compiled ahead of time if installed."""
    return kernel("simulate_closed_loop_lanes")(*args)


def simulate_realistic_lanes(*args: Any) -> tuple[np.ndarray, ...]:
    """:func:`fddbench.plant.realistic_lanes.simulate_realistic_lanes`, compiled ahead of time if
    installed."""
    return kernel("simulate_realistic_lanes")(*args)
