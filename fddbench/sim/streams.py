"""A run's random streams: the children of its seed sequence, seeded in one compiled pass.

A run draws from seven independent generators, one per part of it (parameters, command,
sensor, ...): PCG64 seeded by child ``i`` of ``SeedSequence(master_seed, spawn_key=(run,))``.
numpy builds each child and its PCG64 seed in Python-level steps (~30 us a child in a
campaign worker); :func:`run_streams` computes the seven seeds at once with
:func:`fddbench.sim.kernels.spawned_seed_words`, numpy's algorithm compiled, and hands each
to PCG64 as a seed sequence that already knows its answer. The generators are numpy's own,
in the same states: the same numbers bit for bit (a test holds them to numpy's children).
Without the compiled kernels, the children are numpy's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.random.bit_generator import ISeedSequence

from ..aot import compiled

#: Entropy words of a seed sequence's pool (numpy's default pool size).
_POOL_WORDS = 4
_WORD = 0xFFFFFFFF


class SpawnedStream(ISeedSequence):
    """``SeedSequence(entropy, spawn_key=spawn_key)``, a child of a run's seed sequence, with
    its PCG64 seed known.

    ``generate_state(4, np.uint64)``, the request of PCG64, returns the seed computed by
    :func:`run_streams`; any other request is answered by numpy's own child.
    """

    __slots__ = ("_seed", "entropy", "spawn_key")

    def __init__(self, entropy: int, spawn_key: tuple[int, ...], seed: np.ndarray) -> None:
        self.entropy = entropy
        self.spawn_key = spawn_key
        self._seed = seed

    def generate_state(self, n_words: int, dtype: Any = np.uint32) -> np.ndarray:
        """The stream's state words, as :meth:`numpy.random.SeedSequence.generate_state`."""
        if n_words == 4 and np.dtype(dtype) == np.uint64:
            return self._seed.copy()
        return self.numpy().generate_state(n_words, dtype)

    def numpy(self) -> np.random.SeedSequence:
        """numpy's seed sequence of this stream."""
        return np.random.SeedSequence(self.entropy, spawn_key=self.spawn_key)

    def __reduce__(self) -> tuple[Any, ...]:
        return (SpawnedStream, (self.entropy, self.spawn_key, self._seed))


def _words(value: int) -> list[int]:
    """A non-negative integer as little-endian 32-bit words, as numpy's seed sequences take it."""
    out = []
    while True:
        out.append(value & _WORD)
        value >>= 32
        if not value:
            return out


def run_seed_sequence(master_seed: int, run: int) -> np.random.SeedSequence:
    """Seed of run ``run``: child ``run`` of ``SeedSequence(master_seed).spawn``.

    Built directly from the spawn key, so run i is the same whichever runs are computed and in
    whatever order or process.
    """
    return np.random.SeedSequence(master_seed, spawn_key=(run,))


def _natural(value: Any) -> bool:
    """A non-negative integer (Python's or numpy's; not a bool, not a float)."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool) and bool(value >= 0)


def run_streams(master_seed: int, run: int, count: int) -> tuple[Any, ...]:
    """The first ``count`` children of :func:`run_seed_sequence` ``(master_seed, run)``.

    Parameters
    ----------
    master_seed : int
        The campaign's seed (non-negative).
    run : int
        The run index (non-negative).
    count : int
        Number of streams.

    Returns
    -------
    tuple
        Seed sequences for ``numpy.random.PCG64``: :class:`SpawnedStream` when the kernels are
        compiled, else numpy's ``SeedSequence`` children; they give the same generators.
    """
    fill = compiled("spawned_seed_words")
    if fill is None or not (_natural(master_seed) and _natural(run)):  # numpy's path and errors
        return tuple(run_seed_sequence(master_seed, run).spawn(count))
    master_seed, run = int(master_seed), int(run)
    entropy = _words(master_seed)
    entropy += [0] * (_POOL_WORDS - len(entropy))  # a spawned sequence pads its entropy
    seeds = np.empty((count, 4), np.int64)
    fill(np.array(entropy + _words(run), np.int64), seeds)
    words = seeds.view(np.uint64)
    return tuple(SpawnedStream(master_seed, (run, i), words[i]) for i in range(count))
