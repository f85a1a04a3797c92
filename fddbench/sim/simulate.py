"""Truth simulation of one run: command, FCC position loop, plant, sensor, fault injection."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..aot import kernel
from ..plant.aero import load_terms, rod_force
from ..plant.realistic_reference import realistic_start
from .faults import Effects
from .scenario import RunSpec, Scenario, draw, load_scenario
from .trial import Observations, Trial, Truth


def gauss_markov(n: int, dt: float, sigma: float, tau: float, rng: np.random.Generator) -> np.ndarray:
    """First-order Gauss-Markov sequence with stationary std ``sigma`` and correlation time ``tau``.

    Exact discretisation ``a_k+1 = phi a_k + sqrt(1 - phi^2) sigma w_k``, ``phi = exp(-dt/tau)``,
    started from the stationary distribution.
    """
    w = rng.standard_normal(n)
    if sigma == 0.0:
        return np.zeros(n)
    phi = np.exp(-dt / tau)
    return _first_order_recursion(phi, np.sqrt(1.0 - phi * phi) * sigma, w, sigma * w[0], 0)


def first_order_lag(u: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """``tau dy/dt = u - y`` under a zero-order hold, exact per sample, starting at ``y_0 = u_0``."""
    if tau <= 0.0:
        return u.copy()
    a = np.exp(-dt / tau)
    return _first_order_recursion(a, 1.0 - a, np.ascontiguousarray(u, dtype=float), u[0], 1)


def _first_order_recursion(a: float, b: float, x: np.ndarray, y0: float, delay: int) -> np.ndarray:
    # Looked up per call: the compiled copy when installed, else numba's JIT (fddbench.aot).
    return kernel("first_order_recursion")(a, b, x, y0, delay)


def simulate_closed_loop(*args: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fddbench.plant.kernels.simulate_closed_loop`, compiled ahead of time if installed."""
    return kernel("simulate_closed_loop")(*args)


def roll_rate(scenario: Scenario, x_cmd: np.ndarray, p0: float) -> np.ndarray:
    """True roll rate [rad/s]: constant, or the first-order roll model driven by the commanded
    deflection ``asin(x_cmd / r)`` (see :class:`~fddbench.sim.scenario.RollSpec`)."""
    roll = scenario.roll
    if roll.kind == "constant":
        return np.full(x_cmd.size, p0)
    delta_cmd = np.arcsin(np.clip(x_cmd / scenario.plant.actuator.r, -1.0, 1.0))
    return p0 + first_order_lag(roll.gain_per_s * delta_cmd, scenario.sample_period_s, roll.tau_s)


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
    setup = _prepare(scenario, run, seed, spec)
    kernel_fn = simulate_realistic if setup.realistic else simulate_closed_loop
    return _finish(setup, kernel_fn(*setup.kernel_args))


def simulate_pair(scenario: Scenario | str, runs: tuple[int, int], seed: int = 0) -> tuple[Trial, Trial]:
    """Two runs of one scenario: the same trials as two :func:`simulate` calls, bit for bit.

    Their plants are integrated side by side in one compiled loop
    (:func:`fddbench.plant.kernels.simulate_closed_loop_pair`), which takes ~35 % less time than
    two: the truth plant's step is bound by the latency of its asin, square roots and
    divisions, and the two trials' chains overlap. Campaigns simulate their runs in pairs.

    Parameters
    ----------
    scenario : Scenario or str
        A loaded scenario, a built-in id or a TOML path.
    runs : tuple of int
        The two run indices (any two, equal ones included).
    seed : int
        Master seed.

    Returns
    -------
    tuple of Trial
        The trials of ``runs[0]`` and ``runs[1]``.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    a, b = (_prepare(scenario, r, seed, None) for r in runs)
    if a.realistic:
        # No side-by-side kernel here: the eight-state step already keeps the processor busy,
        # and an interleaved pair was slower than two calls (28 vs 25 ms per trial, measured).
        return _finish(a, simulate_realistic(*a.kernel_args)), _finish(b, simulate_realistic(*b.kernel_args))
    args = []
    for i, (va, vb) in enumerate(zip(a.kernel_args, b.kernel_args, strict=True)):
        if i in _SHARED_KERNEL_ARGS:
            args.append(va)
        else:
            # np.array of two same-shaped arrays is np.stack of them, at a third of its cost.
            args.append(np.array([va, vb]) if isinstance(va, np.ndarray) else np.array([va, vb], dtype=float))
    out = simulate_closed_loop_pair(*args)
    return _finish(a, tuple(o[0] for o in out)), _finish(b, tuple(o[1] for o in out))


def simulate_realistic(*args: Any) -> tuple[np.ndarray, ...]:
    """:func:`fddbench.plant.realistic.simulate_realistic`, compiled ahead of time if installed."""
    return kernel("simulate_realistic")(*args)


def simulate_closed_loop_pair(*args: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fddbench.plant.kernels.simulate_closed_loop_pair`, compiled ahead of time if installed."""
    return kernel("simulate_closed_loop_pair")(*args)


#: Arguments of the closed-loop kernel that are the scenario's, not the run's: substeps,
#: integrator step and quantisation step (the pair kernel takes them once).
_SHARED_KERNEL_ARGS = (1, 2, 5)


@dataclass
class _Setup:
    """A run's inputs to the plant kernel, and what :func:`_finish` needs to build its Trial."""

    scenario: Scenario
    run: int
    seed: int
    spec: RunSpec
    t: np.ndarray
    x_cmd: np.ndarray
    fault_on: np.ndarray
    alpha_aircraft: np.ndarray
    alpha_true: np.ndarray
    qbar_true: np.ndarray
    p_true: np.ndarray
    v_true: np.ndarray
    gain: np.ndarray
    ch_const: np.ndarray
    kernel_args: tuple[Any, ...]
    realistic: bool = False


def _prepare(scenario: Scenario, run: int, seed: int, spec: RunSpec | None) -> _Setup:
    spec = spec or draw(scenario, run, seed)
    n, Ts = scenario.n_samples, scenario.sample_period_s
    t = np.arange(n) * Ts
    act, aero = spec.plant.actuator, spec.plant.aero

    x_cmd = scenario.command.generate(t, spec.rng("command"))
    fault_on = np.zeros(n, dtype=bool)
    if spec.fault_time_s is not None:
        fault_on = t >= spec.fault_time_s - 1e-9
        comp = scenario.fcc
        if comp.compensation_offset_m != 0.0:
            x_cmd = x_cmd + np.where(
                t >= spec.fault_time_s + comp.compensation_delay_s, comp.compensation_offset_m, 0.0
            )

    turb_rng = spec.rng("turbulence")
    turb = (
        gauss_markov(n, Ts, spec.turbulence_sigma_rad, scenario.turbulence.tau_s, turb_rng)
        if scenario.turbulence.kind == "gauss-markov"
        else np.zeros(n)
    )
    fl = spec.flight
    # The gust is local to the aileron: it changes the hinge moment, not the air-data alpha.
    alpha_aircraft = np.full(n, fl.alpha)
    alpha_true = alpha_aircraft + turb
    qbar_true = np.full(n, fl.qbar)
    p_true = roll_rate(scenario, x_cmd, fl.p)
    v_true = np.full(n, fl.V)
    gain, ch_const = load_terms(qbar_true, alpha_true, p_true, v_true, aero, act.r)

    effects = Effects.healthy(n, act)
    if spec.fault_time_s is not None:
        k0 = int(np.argmax(fault_on))
        scenario.fault.apply(effects, t, k0, spec.fault.values, act)

    sensor_rng = spec.rng("sensor")
    noise = spec.position_noise_m * sensor_rng.standard_normal(n)
    pvec = spec.plant.vector()
    # Start at rest on the first command with the chambers balancing the aero load.
    x1_0 = float(x_cmd[0])
    f0 = effects.connection[0] * float(rod_force(x1_0, gain[0], ch_const[0], aero.C_Hdelta, act.r))
    x0 = np.array([x1_0, 0.0, -f0 / act.stall_force_n])
    realistic = spec.truth.realistic
    if realistic:
        x0 = realistic_start(x1_0, f0, act.stall_force_n, spec.truth, bool(effects.connection[0] > 0.5))
    kernel_args: tuple[Any, ...] = (
        x0,
        scenario.substeps,
        scenario.integrator_dt_s,
        x_cmd,
        noise,
        scenario.quantisation_step_m,
        act.K,
        effects.connection,
        effects.mass,
        effects.u_offset,
        effects.u_override,
        effects.y_bias,
        effects.jammed,
        gain,
        ch_const,
        pvec,
        effects.leak_factor,
        effects.supply,
        effects.y_hold,
    )
    if realistic:
        kernel_args = (*kernel_args, spec.truth.vector(act))
    series = (t, x_cmd, fault_on, alpha_aircraft, alpha_true, qbar_true, p_true, v_true, gain, ch_const)
    return _Setup(scenario, run, seed, spec, *series, kernel_args, realistic)


def _finish(setup: _Setup, out: tuple[np.ndarray, ...]) -> Trial:
    X, y, u, u_valve = out[:4]
    hidden = out[4] if setup.realistic else None
    scenario, spec, run, seed = setup.scenario, setup.spec, setup.run, setup.seed
    n, Ts = scenario.n_samples, scenario.sample_period_s
    act, aero = spec.plant.actuator, spec.plant.aero
    t, x_cmd, fault_on = setup.t, setup.x_cmd, setup.fault_on
    alpha_aircraft, alpha_true, qbar_true = setup.alpha_aircraft, setup.alpha_true, setup.qbar_true
    p_true, v_true, gain, ch_const = setup.p_true, setup.v_true, setup.gain, setup.ch_const
    s = scenario.sensor
    # One draw for the four air-data noises: the same numbers as four draws of n in turn.
    z_qbar, z_alpha, z_p, z_v = spec.rng("flight").standard_normal((4, n))
    obs = Observations(
        t=t,
        x_cmd=x_cmd,
        u=u,
        y=y,
        qbar=qbar_true + s.qbar_noise_pa * z_qbar,
        alpha=first_order_lag(alpha_aircraft, Ts, scenario.air_data.alpha_lag_s)
        + s.alpha_noise_rad * z_alpha,
        p=p_true + s.p_noise_rad_s * z_p,
        V=v_true + s.v_noise_mps * z_v,
    )
    # With a compliant attachment the hinge moment acts at the surface's own deflection.
    position = hidden[:, 2] if hidden is not None and spec.truth.attachment.enabled else X[:, 0]
    force = X[:, 3] * rod_force(position, gain, ch_const, aero.C_Hdelta, act.r)
    truth = Truth(
        x=X,
        fault=fault_on,
        alpha=alpha_true,
        aero_force=force,
        p=p_true,
        u_valve=u_valve,
        fault_kind=scenario.fault.kind,
        fault_values=dict(spec.fault.values),
        hidden=hidden,
        dynamics=spec.truth,
    )
    return Trial(
        scenario_id=scenario.id,
        run=run,
        seed=seed,
        observations=obs,
        truth=truth,
        fault_time=spec.fault_time_s,
        parameters=spec.parameters(),
    )
