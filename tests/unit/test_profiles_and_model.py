"""Command profiles from files, the FCC compensation offset, and the nominal model's functions."""

from __future__ import annotations

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.detector import NominalModel
from fddbench.estimation.reference import jacobian_reference
from fddbench.plant.actuator import rhs_reference


def test_csv_profile_is_interpolated(scenario_file, tmp_path) -> None:
    (tmp_path / "cmd.csv").write_text("t_s,x_cmd_m\n0,0\n5,0.01\n20,-0.005\n")
    path = scenario_file(
        changes={"command": {"kind": "csv", "path": "cmd.csv"}, "fault": {"kind": "none"}},
        drop=["command.amplitudes_m", "command.frequencies_hz", "command.ramp_s", "fault.time_s"],
    )
    trial = simulate(load_scenario(path), run=0, seed=0)
    t, x_cmd = trial.observations.t, trial.observations.x_cmd
    np.testing.assert_allclose(x_cmd, np.interp(t, [0, 5, 20], [0, 0.01, -0.005]))
    assert abs(trial.truth.x[500, 0] - 0.01) < 1e-3


def test_compensation_offset_follows_the_fault(scenario_file) -> None:
    sc = load_scenario(
        scenario_file(changes={"fcc": {"compensation_offset_m": 0.004, "compensation_delay_s": 0.5}})
    )
    base = load_scenario("addsafe-disconnection")
    a, b = simulate(sc, run=1, seed=2), simulate(base, run=1, seed=2)
    d = a.observations.x_cmd - b.observations.x_cmd
    t = a.observations.t
    assert np.all(d[t < 10.5 - 1e-9] == 0) and np.allclose(d[t >= 10.5], 0.004)


def test_nominal_model_functions_match_the_references() -> None:
    sc = load_scenario("addsafe-disconnection")
    trial = simulate(sc, run=0, seed=0)
    model = NominalModel.from_scenario(sc, trial.observations)
    x = np.array([0.01, 0.02, 0.1, 0.9])
    args = (0.3, sc.plant.actuator.M, model.gain[5], model.ch_const[5], model.vector)
    np.testing.assert_allclose(model.f(x, 0.3, 5), rhs_reference(x, *args), rtol=1e-12)
    np.testing.assert_allclose(
        model.jacobian(x, 0.3, 5), jacobian_reference(x, *args), rtol=1e-12, atol=1e-12
    )
    assert model.h(x) == 0.01
    # The model sees the measured flight data, not the run's true parameters.
    assert not np.allclose(model.gain, model.gain[0])


def test_multisine_fade_in_is_computed_once_per_sample_times_and_never_shared_writable() -> None:
    from fddbench.sim import profiles
    from fddbench.sim.profiles import Multisine

    def reference(m: Multisine, t: np.ndarray, phases: np.ndarray) -> np.ndarray:
        x = np.zeros_like(t)
        for a, f, ph in zip(m.amplitudes_m, m.frequencies_hz, phases, strict=True):
            x += a * np.sin(2 * np.pi * f * t + ph)
        fade = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / m.ramp_s, 0.0, 1.0)) if m.ramp_s > 0 else 1.0
        return m.offset_m + fade * x

    for m in (Multisine(), Multisine(ramp_s=2.0), Multisine(ramp_s=0.0)):
        for t in (np.arange(2000) * 0.01, np.arange(500) * 0.02, np.arange(2000) * 0.01):
            for seed in (1, 2):  # the second run of the same times reads the cached fade
                phases = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, 4)
                got = m.generate(t, np.random.default_rng(seed))
                # From the carriers sin(w t), cos(w t): the sum of sines to the last bits.
                np.testing.assert_allclose(got, reference(m, t, phases), rtol=0, atol=1e-16)
                assert got.flags.writeable
    cached = profiles._LAST_FADE[0][1]
    assert not cached.flags.writeable
    assert not any(c.flags.writeable for c in profiles._LAST_CARRIERS[0][1])


def test_the_compiled_multisine_is_numpy_s_sum_bit_for_bit(monkeypatch) -> None:
    from fddbench import aot
    from fddbench.sim import profiles
    from fddbench.sim.profiles import Multisine

    t = np.arange(2000) * 0.01
    for m in (
        Multisine(),
        Multisine(offset_m=0.002, ramp_s=0.0),
        Multisine((1e-3,), (0.7,), random_phase=False),
    ):
        rngs = lambda: [np.random.default_rng(s) for s in range(5)]  # noqa: E731
        monkeypatch.setattr(profiles, "compiled_unchecked", lambda name: None)  # numpy's rows
        want = m.generate_rows(t, rngs())
        monkeypatch.setattr(profiles, "compiled_unchecked", aot.kernel)  # compiled, or the JIT
        got = m.generate_rows(t, rngs())
        assert got.tobytes() == want.tobytes() and got.shape == want.shape
