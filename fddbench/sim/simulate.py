"""Truth simulation of one run: command, FCC position loop, plant, sensor, fault injection."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..aot import kernel
from ..defaults import LOCKSTEP_LANES
from ..plant.aero import load_terms, rod_force
from ..plant.realistic_reference import realistic_start
from .faults import Effects
from .scenario import RunSpec, Scenario, draw, load_scenario
from .trial import Observations, Trial, Truth, padded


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
    setups: dict[int, _Setup] = {}
    for i, (scenario, run, seed) in enumerate(items):
        try:
            setups[i] = _prepare(scenario, run, seed, None)
        except Exception as exc:  # a broken scenario must not stop its batch-mates
            out[i] = exc
    groups: dict[tuple[bool, int], list[int]] = {}
    for i, setup in setups.items():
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


def _alone(setup: _Setup) -> Trial | Exception:
    try:
        kernel_fn = simulate_realistic if setup.realistic else simulate_closed_loop
        return _finish(setup, kernel_fn(*setup.kernel_args))
    except Exception as exc:
        return exc


def _lockstep(setups: list[_Setup]) -> list[Trial | Exception]:
    """The trials of ``setups`` (one truth, one substep count) from one lockstep call."""
    n_max = max(s.kernel_args[3].size for s in setups)
    args: list[Any] = []
    for i, values in enumerate(zip(*(s.kernel_args for s in setups), strict=True)):
        if i == 1:  # the substeps per sample: the batch's common loop count
            args.append(values[0])
        elif i in _PER_SAMPLE_ARGS:
            args.append(np.array([padded(v, n_max) for v in values]))
        else:
            args.append(np.array(values, dtype=float))
    out = (simulate_realistic_lanes if setups[0].realistic else simulate_closed_loop_lanes)(*args)
    results: list[Trial | Exception] = []
    for j, setup in enumerate(setups):
        n = setup.kernel_args[3].size
        try:
            results.append(_finish(setup, tuple(o[j, :n] for o in out)))
        except Exception as exc:
            results.append(exc)
    return results


#: Positions of the closed-loop kernel's arguments that are series, one value per sample.
_PER_SAMPLE_ARGS = frozenset((3, 4, 7, 8, 9, 10, 11, 12, 13, 14, 16, 17, 18))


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


def _check_finite(X: np.ndarray, hidden: np.ndarray | None, t: np.ndarray) -> None:
    # The plant kernels run with numpy's error model (a division by zero gives inf, no test
    # and branch per division in the vectorised loop): a non-finite truth fails here instead.
    if np.isfinite(X).all() and (hidden is None or np.isfinite(hidden).all()):  # the usual case
        return
    finite = np.isfinite(X).all(axis=1)
    if hidden is not None:
        finite &= np.isfinite(hidden).all(axis=1)
    k = int(np.argmin(finite))
    raise FloatingPointError(
        f"the truth's state is not finite from t = {t[k]:.4g} s on (a division by zero or an "
        "overflow in the plant: check the scenario's plant parameters)"
    )


def _finish(setup: _Setup, out: tuple[np.ndarray, ...]) -> Trial:
    X, y, u, u_valve = out[:4]
    hidden = out[4] if setup.realistic else None
    _check_finite(X, hidden, setup.t)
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
