"""The compiled plant kernels agree with the readable numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from fddbench import load_scenario
from fddbench.plant.actuator import rhs_reference, simulate_reference
from fddbench.plant.kernels import rhs, simulate_closed_loop
from fddbench.plant.params import PlantParams
from fddbench.sim.faults import Effects


@pytest.mark.parametrize("u", [-0.7, 0.0, 0.35])
@pytest.mark.parametrize("jammed", [False, True])
def test_rhs_matches_reference(u: float, jammed: bool) -> None:
    plant = PlantParams.nominal()
    p = plant.vector()
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = np.array(
            [
                rng.uniform(-0.04, 0.04),
                rng.normal(0, 0.05),
                rng.uniform(-0.5, 0.5),
                rng.uniform(0, 1),
            ]
        )
        ref = rhs_reference(x, u, 421.0, 75000.0, -0.12, p, jammed)
        got = rhs(x[0], x[1], x[2], x[3], u, 421.0, 75000.0, -0.12, p, jammed)
        np.testing.assert_allclose(got, ref[:3], rtol=1e-13, atol=1e-300)


def test_closed_loop_kernel_matches_reference() -> None:
    sc = load_scenario("addsafe-disconnection")
    n, n_sub, h = 300, 20, 5e-4  # short run, coarse step: the oracle is pure Python
    rng = np.random.default_rng(1)
    t = np.arange(n) * 0.01
    x_cmd = 0.01 * np.sin(2 * np.pi * 1.0 * t)
    noise = 2e-5 * rng.standard_normal(n)
    eff = Effects.healthy(n, sc.plant.actuator)
    eff.connection[150:] = 0.0
    eff.mass[150:] = sc.plant.actuator.m_rod
    eff.y_bias[200:] = 1e-4
    eff.u_offset[250:] = 0.05
    eff.u_override[280:285] = 0.9
    eff.jammed[290:] = True
    eff.leak_factor[100:] = 5.0
    eff.supply[120:] = 0.5
    eff.y_hold[260:270] = True
    gain = np.full(n, 75000.0)
    ch = np.full(n, -0.12)
    p = sc.plant.vector()
    x0 = np.array([0.0, 0.0, 0.1])
    args = (x0, n_sub, h, x_cmd, noise, 22e-6, 200.0)
    X, y, u, ua = simulate_closed_loop(
        *args,
        eff.connection,
        eff.mass,
        eff.u_offset,
        eff.u_override,
        eff.y_bias,
        eff.jammed,
        gain,
        ch,
        p,
        eff.leak_factor,
        eff.supply,
        eff.y_hold,
    )
    Xr, yr, ur, uar = simulate_reference(*args, eff.as_dict(), gain, ch, p)
    np.testing.assert_allclose(X, Xr, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(u, ur, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ua, uar, rtol=1e-12, atol=1e-15)


def test_the_batched_lags_and_turbulence_are_the_recursions_as_written_bit_for_bit() -> None:
    from fddbench.sim import setup

    rng = np.random.default_rng(3)
    u = rng.standard_normal((5, 300))
    rows = setup._lag_rows(u, 0.01, 0.05)
    a = np.exp(-0.01 / 0.05)
    for i in range(5):
        y = [u[i, 0]]  # the recursion as written: y_k = a y_(k-1) + (1 - a) u_(k-1)
        for k in range(1, 300):
            y.append(a * y[-1] + (1.0 - a) * u[i, k - 1])
        assert np.array_equal(rows[i], np.array(y))
        assert np.array_equal(setup._lag_rows(u[i : i + 1], 0.01, 0.05)[0], rows[i])  # alone
    sigmas = [0.01, 0.0, 0.003]
    gm = setup._gauss_markov_rows(300, 0.01, sigmas, 0.4, [np.random.default_rng(s) for s in range(3)])
    phi = np.exp(-0.01 / 0.4)
    for i, sigma in enumerate(sigmas):
        w = np.random.default_rng(i).standard_normal(300)
        b = np.sqrt(1.0 - phi * phi) * sigma
        g = [sigma * w[0]]  # a_k = phi a_(k-1) + sqrt(1 - phi^2) sigma w_k, stationary start
        for k in range(1, 300):
            g.append(phi * g[-1] + b * w[k])
        assert np.array_equal(gm[i], np.array(g) if sigma else np.zeros(300))
        alone = setup._gauss_markov_rows(300, 0.01, [sigma], 0.4, [np.random.default_rng(i)])[0]
        assert np.array_equal(alone, gm[i])
    assert not gm[1].any() and np.signbit(gm[1]).sum() == 0
