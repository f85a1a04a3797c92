"""The ahead-of-time compiled kernels (fddbench.aot) against numba's JIT of the same sources."""

from __future__ import annotations

import os
import subprocess
import sys
from functools import lru_cache

import numpy as np
import pytest

from fddbench import aot, load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel

BUILT = all(v == "compiled" for v in aot.status().values())
# CI installs the package from scratch: there the extensions must have been built.
needs_build = pytest.mark.skipif(
    not BUILT and not os.environ.get("CI"), reason=f"ahead-of-time kernels not built: {aot.status()}"
)


def _pair(name: str):
    """(compiled copy, JIT dispatcher) of kernel ``name``."""
    k = aot.kernel(name)
    assert isinstance(k, aot._Kernel), f"{name}: {aot.status()}"
    return k.compiled, aot._jit(k.export)


def _same(a: tuple, b: tuple) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=True)  # bit for bit, nan where nan


@lru_cache(maxsize=4)
def _filter_args(scenario: str, detector: str, overrides: tuple = ()) -> list[tuple]:
    """The arguments the filters pass to run_filter on two trials of ``scenario``."""
    seen: list[tuple] = []
    sc = load_scenario(scenario)

    def spy(*args):
        seen.append(args)
        return aot._jit(aot._find("run_filter")[1])(*args)

    mp = pytest.MonkeyPatch()
    mp.setattr(aot, "kernel", lambda name: spy)
    try:
        for run in range(2):
            trial = simulate(sc, run=run, seed=5)
            model = NominalModel.from_scenario(sc, trial.observations)
            make_detector(detector, None, dict(overrides)).run(trial.observations, model)
    finally:
        mp.undo()
    return seen


@needs_build
@pytest.mark.parametrize(
    ("scenario", "detector", "overrides"),
    [
        ("addsafe-disconnection", "ekf", ()),
        ("addsafe-disconnection", "aekf", ()),
        ("addsafe-nominal", "aekf", (("innovation", "residual"), ("normalisation", "none"))),
        ("addsafe-disconnection", "aekf", (("prediction_restart", "1"), ("substeps", "4"))),
    ],
)
def test_compiled_filter_is_the_jit_bit_for_bit(scenario, detector, overrides) -> None:
    compiled, jit = _pair("run_filter")
    for args in _filter_args(scenario, detector, overrides):
        _same(compiled(*args), jit(*args))


@needs_build
def test_compiled_filter_divides_by_zero_as_the_jit() -> None:
    # Both use numpy's error model: a zero innovation variance gives inf / nan, not an exception.
    compiled, jit = _pair("run_filter")
    args = list(_filter_args("addsafe-disconnection", "ekf")[0])
    P0 = args[11].copy()
    P0[0, 0] = -args[9]  # S = P[0, 0] + R = 0 at the first update
    args[11] = P0
    with np.errstate(all="ignore"):
        got, want = compiled(*args), jit(*args)
    _same(got, want)
    assert not all(np.isfinite(a).all() for a in got)


@needs_build
def test_compiled_scorer_is_the_jit_bit_for_bit() -> None:
    compiled, jit = _pair("score_counts")
    rng = np.random.default_rng(4)
    t = np.arange(500) * 0.01
    empty = np.zeros(0)
    for t_f in (np.nan, 0.0, 1.234, 2.5, 9.0):
        est = rng.normal(0.0, 0.05, t.size)
        var, truth = np.abs(rng.normal(0, 1e-3, t.size)), np.where(t >= t_f, 0.0, 1.0)
        alarm = rng.random(t.size) < 0.2
        for arrays in ((est, var, truth), (est, empty, truth), (empty, empty, empty)):
            args = (t, alarm, *arrays, t_f, 0.05, 1e-9, 0.5, 0.02)
            got, ref = compiled(*args), jit(*args)
            assert np.array_equal(got, ref, equal_nan=True)


@needs_build
def test_compiled_rod_prediction_is_the_jit_bit_for_bit() -> None:
    compiled, jit = _pair("predict_rod")
    sc = load_scenario("addsafe-disconnection-matched")
    trial = simulate(sc, run=1, seed=3)
    m = NominalModel.from_scenario(sc, trial.observations)
    u = trial.observations.u[500:700].copy()
    gain, ch = m.gain[500:700].copy(), m.ch_const[500:700].copy()
    hypotheses = ((421.0, 1.0, 1.0, 1.0, 4), (8.4, 0.0, 1.0, 1.0, 32), (421.0, 1.0, 50.0, 0.3, 4))
    for mass, x4, leak, supply, sub in hypotheses:
        args = (1e-3, 0.0, 0.1, u, gain, ch, m.vector, mass, x4, leak, supply, sub, sc.sample_period_s / sub)
        _same((compiled(*args),), (jit(*args),))


@needs_build
def test_a_zygote_warmed_on_the_compiled_kernels_does_not_import_numba() -> None:
    code = (
        "import sys\n"
        "from fddbench.detect.sandbox.zygote import _warm_builtin_kernels\n"
        "_warm_builtin_kernels()\n"
        "print(sorted(m for m in ('numba', 'scipy.linalg') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    # What every sandbox child inherits: without numba and scipy a fork and an exit cost less.
    assert out.strip() == "[]"


@needs_build
def test_compiled_seed_words_are_the_jit_bit_for_bit() -> None:
    compiled, jit = _pair("spawned_seed_words")
    for entropy in ([42, 0, 0, 0, 7], [2**32 - 1, 5, 0, 0, 3, 1], [1, 2, 3, 4, 5, 6, 9]):
        got, ref = np.zeros((7, 4), np.int64), np.ones((7, 4), np.int64)
        assert compiled(np.array(entropy, np.int64), got) == jit(np.array(entropy, np.int64), ref) == 7
        assert np.array_equal(got, ref)


#: The benchmark's fault scenarios with the truth-only effects switched off: the matched kernel.
_MATCHED = "[servo_valve.enabled=false,friction.enabled=false,lvdt.enabled=false,attachment.enabled=false]"


@needs_build
@pytest.mark.parametrize(
    "scenario",
    [
        "addsafe-disconnection-matched",
        *(f"addsafe-{k}{_MATCHED}" for k in ("jamming", "pressure-loss", "runaway")),
    ],
)
def test_compiled_plant_is_the_jit_bit_for_bit(scenario: str, monkeypatch) -> None:
    from fddbench.sim import simulate as sim_module

    compiled, jit = _pair("simulate_closed_loop")
    seen: list[tuple] = []
    monkeypatch.setattr(sim_module, "simulate_closed_loop", lambda *a: seen.append(a) or jit(*a))
    sc = load_scenario(scenario)
    simulate(sc, run=0, seed=2)
    (args,) = seen
    _same(compiled(*args), jit(*args))
    lanes_compiled, lanes_jit = _pair("simulate_closed_loop_lanes")
    batches: list[tuple] = []
    monkeypatch.setattr(
        sim_module, "simulate_closed_loop_lanes", lambda *a: batches.append(a) or lanes_jit(*a)
    )
    sim_module.simulate_batch([(sc, r, 2) for r in (3, 4, 0, 9, 1)])
    (args,) = batches
    _same(lanes_compiled(*args), lanes_jit(*args))
    within_compiled, within_jit = _pair("all_within")
    for v in (0.0, 1e10, np.nan, np.inf, -np.inf, -1e-300, 2e10):
        xs1 = np.r_[np.ones(9), v, np.ones(3)]
        for lo, hi in ((0.0, 1e10), (-np.inf, np.inf)):
            assert (
                within_compiled(xs1, lo, hi)
                == within_jit(xs1, lo, hi)
                == bool(np.isfinite(xs1).all() and lo <= xs1.min() and xs1.max() <= hi)
            )
    rows_compiled, rows_jit = _pair("first_order_rows")
    xs = np.random.default_rng(2).standard_normal((3, 500))
    a, b, y0 = np.array([0.9, 0.5, 0.99]), np.array([0.1, 0.5, 0.01]), np.array([0.3, -1.0, 0.0])
    for delay in (0, 1):
        _same((rows_compiled(a, b, xs, y0, delay),), (rows_jit(a, b, xs, y0, delay),))
    sine_compiled, sine_jit = _pair("multisine_rows")
    rng = np.random.default_rng(3)
    fade, carriers = rng.random(500), rng.standard_normal((2, 4, 500))  # sines, cosines of 4
    weights = rng.standard_normal((2, 3, 4))
    args = (0.001, fade, *weights, *carriers)
    _same((sine_compiled(*args),), (sine_jit(*args),))


@needs_build
@pytest.mark.parametrize(
    "scenario", ["addsafe-disconnection", "addsafe-jamming", "addsafe-runaway", "addsafe-sensor-stuck"]
)
def test_compiled_realistic_plant_is_the_jit_bit_for_bit(scenario: str, monkeypatch) -> None:
    from fddbench.sim import simulate as sim_module

    compiled, jit = _pair("simulate_realistic")
    seen: list[tuple] = []
    monkeypatch.setattr(sim_module, "simulate_realistic", lambda *a: seen.append(a) or jit(*a))
    for r in (0, 5):
        simulate(load_scenario(scenario), run=r, seed=2)
    assert len(seen) == 2
    for args in seen:
        _same(compiled(*args), jit(*args))
    lanes_compiled, lanes_jit = _pair("simulate_realistic_lanes")
    batches: list[tuple] = []
    monkeypatch.setattr(sim_module, "simulate_realistic_lanes", lambda *a: batches.append(a) or lanes_jit(*a))
    sim_module.simulate_batch([(load_scenario(scenario), r, 2) for r in (0, 5, 2)])
    (args,) = batches
    _same(lanes_compiled(*args), lanes_jit(*args))


@needs_build
def test_a_plant_division_by_zero_is_a_non_finite_state_in_the_compiled_copy() -> None:
    # The truth kernels run with numpy's error model, compiled and JIT alike: mass zero gives a
    # non-finite state (which the simulation refuses: test_lockstep), not an exception.
    compiled, jit = _pair("simulate_closed_loop")
    sc = load_scenario("addsafe-disconnection-matched")
    seen: list[tuple] = []
    mp = pytest.MonkeyPatch()
    from fddbench.sim import simulate as sim_module

    mp.setattr(sim_module, "simulate_closed_loop", lambda *a: seen.append(a) or jit(*a))
    try:
        simulate(sc, run=0, seed=2)
    finally:
        mp.undo()
    args = list(seen[0])
    args[8] = np.zeros_like(args[8])  # mass
    X_compiled, X_jit = compiled(*args)[0], jit(*args)[0]
    assert not np.isfinite(X_compiled[1:]).all()
    np.testing.assert_array_equal(X_compiled, X_jit)


def test_arguments_it_was_not_compiled_for_go_to_the_jit(monkeypatch) -> None:
    calls = []
    export = aot._find("first_order_rows")[1]
    k = aot._Kernel(export, lambda *a: calls.append(a) or "compiled")
    jit = aot._jit(export)
    x = np.linspace(0.0, 1.0, 50).reshape(2, 25)
    a, b, y0 = np.array([0.9, 0.8]), np.array([0.1, 0.2]), np.zeros(2)
    assert k(a, b, x, y0, 1) == "compiled"
    want = jit(a, b, x, y0, 1)
    readonly = x.copy()
    readonly.flags.writeable = False
    for odd in (x[:, ::-1], x.astype(np.float32), readonly, np.arange(50).reshape(2, 25)):
        got = k(a, b, odd, y0, 1)
        assert not isinstance(got, str)
        np.testing.assert_array_equal(got, jit(a, b, odd, y0, 1))
    np.testing.assert_array_equal(k(a, b, x, y0, True), want)  # a bool is not an int here
    assert len(calls) == 1


@pytest.mark.parametrize(
    ("value", "kind", "ok"),
    [
        (np.zeros(3), "a1", True),
        (np.zeros((3, 4)), "a2", True),
        (np.zeros((3, 4), order="F"), "a2", False),
        (np.frombuffer(bytearray(33), np.float64, 4, 1), "a1", False),  # misaligned
        (np.zeros(3, dtype=bool), "m1", True),
        (np.zeros(3), "m1", False),
        (np.zeros((3, 4), np.int64), "l2", True),
        (np.zeros(3, np.int64), "l1", True),
        (np.zeros(3, np.int32), "l1", False),
        (1.5, "f", True),
        (np.float64(1.5), "f", True),
        (2, "f", True),
        (True, "f", False),
        (3, "i", True),
        (np.int64(3), "i", True),
        (3.0, "i", False),
        (False, "i", False),
        (True, "b", True),
        (np.bool_(False), "b", True),
        (1, "b", False),
    ],
)
def test_the_argument_check_accepts_exactly_the_compiled_types(value, kind, ok) -> None:
    assert aot._conforms((value,), (kind,)) is ok


def test_a_stale_or_disabled_extension_gives_the_jit(monkeypatch) -> None:
    jit = aot._jit(aot._find("run_filter")[1])
    monkeypatch.setenv(aot.ENV_SWITCH, "0")
    assert aot.kernel("run_filter") is jit
    assert set(aot.status().values()) == {"disabled"}
    monkeypatch.delenv(aot.ENV_SWITCH)
    monkeypatch.setattr(aot, "source_fingerprint", lambda: -1)  # as if a kernel were edited
    aot._extension.cache_clear()
    aot._kernel.cache_clear()
    try:
        assert aot.kernel("run_filter") is jit
        assert set(aot.status().values()) <= {"stale", "absent"}
    finally:
        aot._extension.cache_clear()
        aot._kernel.cache_clear()


def test_the_fingerprint_covers_every_compiled_source() -> None:
    mods = {e.jit.split(":")[0] for _, exports in aot.EXTENSIONS.values() for e in exports}
    files = {m.removeprefix("fddbench.").replace(".", "/") + ".py" for m in mods}
    assert files <= set(aot.SOURCES)


@needs_build
def test_the_filters_run_without_importing_numba() -> None:
    code = (
        "import sys\n"
        "from fddbench.sim.simulate import simulate\n"
        "from fddbench.detector import NominalModel\n"
        "from fddbench.detect.registry import make_detector\n"
        "from fddbench import load_scenario\n"
        "sc = load_scenario('addsafe-disconnection')\n"
        "t = simulate(sc, run=0, seed=1)\n"
        "make_detector('aekf').run(t.observations, NominalModel.from_scenario(sc, t.observations))\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_filter_uses_the_kernel_lookup(monkeypatch) -> None:
    # run_augmented_filter asks fddbench.aot for its kernel on every call (not an import-time copy).
    names = []
    real = aot.kernel
    monkeypatch.setattr(aot, "kernel", lambda name: names.append(name) or real(name))
    sc = load_scenario("addsafe-nominal")
    trial = simulate(sc, run=0, seed=1)
    obs, model = trial.observations.head(40), NominalModel.from_scenario(sc, trial.observations).head(40)
    make_detector("ekf").run(obs, model)
    assert names == ["run_filter"]


def test_an_extension_that_fails_to_load_gives_the_jit(monkeypatch) -> None:
    # E.g. built against another numpy: whatever its import raises, the JIT runs instead.
    real = aot.importlib.import_module

    def import_module(name, *args):
        if name.startswith("fddbench._aot_"):
            raise RuntimeError("module compiled against another ABI")
        return real(name, *args)

    monkeypatch.setattr(aot.importlib, "import_module", import_module)
    aot._extension.cache_clear()
    aot._kernel.cache_clear()
    try:
        assert aot.kernel("run_filter") is aot._jit(aot._find("run_filter")[1])
        assert set(aot.status().values()) == {"absent"}
    finally:
        aot._extension.cache_clear()
        aot._kernel.cache_clear()


def test_compiled_is_none_without_an_extension_and_imports_no_numba() -> None:
    code = (
        "import sys; from fddbench import aot; "
        "assert aot.compiled('score_counts') is None; assert 'numba' not in sys.modules"
    )
    env = {**os.environ, "FDDBENCH_AOT": "0"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    if BUILT:
        assert isinstance(aot.compiled("score_counts"), aot._Kernel)


def test_the_unchecked_lookup_is_the_compiled_function_or_none(monkeypatch) -> None:
    raw = aot.compiled_unchecked("all_within")
    if BUILT:
        assert raw is aot.kernel("all_within").compiled and raw(np.ones(3), 0.0, 1.0)
    else:
        assert raw is None
    monkeypatch.setenv(aot.ENV_SWITCH, "0")  # the JIT only: no compiled copy to hand out
    assert aot.compiled_unchecked("all_within") is None and aot.compiled("score_counts") is None
