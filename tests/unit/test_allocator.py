"""The allocator's thresholds in a campaign's processes (fddbench.allocator)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from fddbench import allocator, load_scenario
from fddbench.sim.setup import prepare


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_thresholds_are_set_unless_the_environment_sets_them(monkeypatch) -> None:
    for name in allocator._ENVIRONMENT:
        monkeypatch.delenv(name, raising=False)
    assert allocator.tune_allocator()
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert not allocator.tune_allocator()


def test_a_multisine_of_several_runs_is_each_runs_own() -> None:
    sc = load_scenario("addsafe-disconnection")
    t = np.arange(sc.n_samples) * sc.sample_period_s
    rows = sc.command.generate_rows(t, [np.random.default_rng(s) for s in range(3)])
    for s, row in enumerate(rows):
        assert row.tobytes() == sc.command.generate(t, np.random.default_rng(s)).tobytes()


def test_a_set_up_batch_is_each_runs_set_up_alone() -> None:
    """Every series a run's plant receives is the same bit for bit in a batch of any size."""
    sc = load_scenario("addsafe-runaway")
    batch = prepare(sc, [(r, 9, None) for r in range(5)])
    for setup in batch:
        (alone,) = prepare(sc, [(setup.run, 9, None)])
        for a, b in zip(setup.kernel_args, alone.kernel_args, strict=True):
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
