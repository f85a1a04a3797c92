"""A run's streams (fddbench.sim.streams) against numpy's SeedSequence children."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from fddbench import aot, draw, load_scenario
from fddbench.sim import streams as streams_module
from fddbench.sim.kernels import spawned_seed_words
from fddbench.sim.scenario import _generator
from fddbench.sim.streams import SpawnedStream, run_streams

# Seeds of one word up to more words than the pool holds, and runs of one and two words.
SEEDS = (0, 1, 42, 2**32 - 1, 2**32 + 5, 2**64 + 3, 2**127 + 11, 2**130 + 1, 123456789012345678901234567890)
RUNS = (0, 1, 17, 2**31, 2**32 + 1, 10**12)


def _numpy_children(seed: int, run: int, count: int) -> list[np.random.SeedSequence]:
    return np.random.SeedSequence(seed, spawn_key=(run,)).spawn(count)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_compiled_seeds_are_numpys(seed: int) -> None:
    # The kernel as the JIT compiles it (the AOT copy is held to the JIT in test_aot).
    for run in RUNS:
        entropy = streams_module._words(seed)
        entropy += [0] * (4 - len(entropy))
        out = np.zeros((7, 4), np.int64)
        assert spawned_seed_words(np.array(entropy + streams_module._words(run), np.int64), out) == 7
        for row, child in zip(out.view(np.uint64), _numpy_children(seed, run, 7), strict=True):
            assert row.tolist() == child.generate_state(4, np.uint64).tolist()


@pytest.mark.parametrize("seed", SEEDS[:5])
def test_the_generators_are_numpys_in_the_same_state(seed: int) -> None:
    for run in RUNS[:4]:
        ours = run_streams(seed, run, 7)
        for a, b in zip(ours, _numpy_children(seed, run, 7), strict=True):
            ga, gb = _generator(a), _generator(b)
            assert ga.bit_generator.state == gb.bit_generator.state
            np.testing.assert_array_equal(ga.standard_normal(50), gb.standard_normal(50))
            np.testing.assert_array_equal(ga.uniform(size=7), gb.uniform(size=7))


def test_any_other_request_is_answered_by_numpys_child() -> None:
    stream = SpawnedStream(42, (3, 2), np.zeros(4, np.uint64))  # a wrong seed: not asked for here
    child = np.random.SeedSequence(42, spawn_key=(3, 2))
    assert stream.generate_state(8).tolist() == child.generate_state(8).tolist()
    assert stream.generate_state(2, np.uint64).tolist() == child.generate_state(2, np.uint64).tolist()
    assert stream.numpy().spawn_key == (3, 2)


def test_a_stream_pickles_and_its_seed_is_not_shared() -> None:
    stream = run_streams(42, 3, 7)[2]
    again = pickle.loads(pickle.dumps(stream))
    assert _generator(again).bit_generator.state == _generator(stream).bit_generator.state
    words = stream.generate_state(4, np.uint64)
    words[:] = 0  # the caller's copy
    numpys = _generator(_numpy_children(42, 3, 7)[2])
    assert _generator(stream).bit_generator.state == numpys.bit_generator.state


def test_without_the_compiled_kernels_the_streams_are_numpys(monkeypatch) -> None:
    monkeypatch.setattr(streams_module, "compiled", lambda name: None)
    got = run_streams(42, 3, 7)
    assert all(type(s) is np.random.SeedSequence for s in got)
    assert [s.spawn_key for s in got] == [(3, i) for i in range(7)]


def test_a_draw_is_the_same_with_numpys_streams(monkeypatch) -> None:
    sc = load_scenario("addsafe-disconnection")
    ours = draw(sc, 7, 42)
    if aot.compiled("spawned_seed_words") is not None:
        assert isinstance(ours.streams[0], SpawnedStream)
    monkeypatch.setattr(streams_module, "compiled", lambda name: None)
    theirs = draw(sc, 7, 42)
    assert ours.parameters() == theirs.parameters()
    for name in ("command", "sensor", "flight", "turbulence"):
        a, b = ours.rng(name), theirs.rng(name)
        np.testing.assert_array_equal(a.standard_normal(20), b.standard_normal(20))


def test_seeds_numpy_refuses_fail_as_numpy_fails() -> None:
    with pytest.raises(ValueError):
        run_streams(-1, 0, 7)
    with pytest.raises(TypeError):
        run_streams(3.7, 0, 7)  # never rounded to another seed
    assert [s.spawn_key for s in run_streams(np.int64(42), np.int32(3), 2)] == [(3, 0), (3, 1)]
