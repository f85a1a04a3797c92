"""A batch of runs of one scenario, before and after the plant kernel: draws, command, flight
data, loads, fault effects, sensor noise, then the trials' records.

The runs of a lockstep batch share their scenario, so their series are computed as rows of
``(runs, samples)`` arrays, one numpy operation for all of them instead of one per run (the
set-up's cost was mostly the per-call overhead of ~60 operations on each run's 2000 samples).
Every operation is element-wise, so a run's numbers are the same bit for bit in a batch of
any size, alone included (:func:`fddbench.sim.simulate.simulate` is a batch of one). What
each run draws comes from its own generators, as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..aot import all_within, compiled_unchecked, kernel
from ..plant.aero import hinge_terms, rod_force
from ..plant.realistic_reference import realistic_start
from .faults import Effects
from .scenario import RunSpec, Scenario, draw
from .trial import Deferred, Observations, Trial, Truth

#: The fields of :class:`~fddbench.sim.faults.Effects`, in the plant kernel's argument order.
_EFFECTS = tuple(f.name for f in fields(Effects))
#: Positions of the closed-loop kernel's arguments that are series, one value per sample.
PER_SAMPLE_ARGS = frozenset((3, 4, 7, 8, 9, 10, 11, 12, 13, 14, 16, 17, 18))


def _lag_rows(u: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """``tau dy/dt = u - y`` of each row of ``u`` under a zero-order hold, exact per sample,
    starting at ``y_0 = u_0``: ``y_k = a y_(k-1) + (1 - a) u_(k-1)``, ``a = exp(-dt/tau)``."""
    if tau <= 0.0:
        return u.copy()
    a = np.exp(-dt / tau)
    k = u.shape[0]
    x = np.ascontiguousarray(u, dtype=float)
    return _rows(np.full(k, a), np.full(k, 1.0 - a), x, x[:, 0].copy(), 1)


def _gauss_markov_rows(
    n: int, dt: float, sigmas: Sequence[float], tau: float, rngs: Sequence[np.random.Generator]
) -> np.ndarray:
    """First-order Gauss-Markov sequences, one row per run, with stationary std ``sigmas[i]`` and
    correlation time ``tau``, from each run's generator.

    Exact discretisation ``a_k+1 = phi a_k + sqrt(1 - phi^2) sigma w_k``, ``phi = exp(-dt/tau)``,
    started from the stationary distribution (``a_0 = sigma w_0``).
    """
    w = np.empty((len(rngs), n))
    for i, rng in enumerate(rngs):
        rng.standard_normal(out=w[i])  # the numbers of standard_normal(n)
    sigma = np.array(sigmas, dtype=float)
    phi = np.exp(-dt / tau)
    out = _rows(np.full(len(rngs), phi), np.sqrt(1.0 - phi * phi) * sigma, w, sigma * w[:, 0], 0)
    out[sigma == 0.0] = 0.0
    return out


def _rows(a: np.ndarray, b: np.ndarray, x: np.ndarray, y0: np.ndarray, delay: int) -> np.ndarray:
    # Looked up per call: the compiled copy when installed, else numba's JIT (fddbench.aot).
    return kernel("first_order_rows")(a, b, x, y0, delay)


def _column(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Per-run scalars as a column, to broadcast along the samples."""
    return np.array(values, dtype=float)[:, None]


def _filled(values: Sequence[float] | np.ndarray, n: int) -> np.ndarray:
    """``np.full(n, v)`` of each run's ``v``, as the rows of one array."""
    out = np.empty((len(values), n))
    out[:] = _column(values)
    return out


@dataclass
class Batch:
    """The series of a batch's runs, one row each, and what the kernel takes as whole blocks."""

    scenario: Scenario
    specs: list[RunSpec]
    t: np.ndarray
    x_cmd: np.ndarray
    fault_on: np.ndarray
    #: The air-data angle of attack, the dynamic pressure and the airspeed of each run, which
    #: are constant along its samples: ``(runs, 1)`` columns.
    alpha_aircraft: np.ndarray
    alpha_true: np.ndarray
    qbar_true: np.ndarray
    p_true: np.ndarray
    v_true: np.ndarray
    gain: np.ndarray
    ch_const: np.ndarray
    #: Per kernel argument position in :data:`PER_SAMPLE_ARGS`: its ``(runs, samples)`` block.
    blocks: dict[int, np.ndarray] = field(default_factory=dict)


@dataclass
class Setup:
    """A run's inputs to the plant kernel (row ``row`` of its batch), and its draw."""

    batch: Batch
    row: int
    run: int
    seed: int
    kernel_args: tuple[Any, ...]
    realistic: bool = False

    @property
    def spec(self) -> RunSpec:
        """The run's draw."""
        return self.batch.specs[self.row]

    @property
    def scenario(self) -> Scenario:
        """The run's scenario."""
        return self.batch.scenario


def prepare(scenario: Scenario, runs: Sequence[tuple[int, int, RunSpec | None]]) -> list[Setup]:
    """The set-up of each run ``(run, seed, spec)`` of ``scenario`` (``spec`` None: its draw).

    Parameters
    ----------
    scenario : Scenario
    runs : sequence of (int, int, RunSpec or None)
        Run index, master seed, and a draw to use instead of the run's own (or None).

    Returns
    -------
    list of Setup
        In the order of ``runs``; an exception of any run's set-up is raised (the caller sets
        the runs up one by one then, so that only the failing one fails).
    """
    specs = [spec or draw(scenario, run, seed) for run, seed, spec in runs]
    k, n, Ts = len(specs), scenario.n_samples, scenario.sample_period_s
    t0 = np.arange(n) * Ts
    t = np.empty((k, n))
    t[:] = t0
    x_cmd = scenario.command.generate_rows(t0, [spec.rng("command") for spec in specs])
    fault_on = np.zeros((k, n), dtype=bool)
    comp = scenario.fcc
    for i, spec in enumerate(specs):
        if spec.fault_time_s is not None:
            fault_on[i] = t0 >= spec.fault_time_s - 1e-9
            if comp.compensation_offset_m != 0.0:
                late = t0 >= spec.fault_time_s + comp.compensation_delay_s
                x_cmd[i] = x_cmd[i] + np.where(late, comp.compensation_offset_m, 0.0)

    if scenario.turbulence.kind == "gauss-markov":
        sigmas = [spec.turbulence_sigma_rad for spec in specs]
        rngs = [spec.rng("turbulence") for spec in specs]
        turb = _gauss_markov_rows(n, Ts, sigmas, scenario.turbulence.tau_s, rngs)
    else:
        turb = np.zeros((k, n))
    flights = [spec.flight for spec in specs]
    # The gust is local to the aileron: it changes the hinge moment, not the air-data alpha.
    alpha_aircraft = _column([f.alpha for f in flights])
    alpha_true = alpha_aircraft + turb
    qbar_true = _column([f.qbar for f in flights])
    p_true = _roll_rates(scenario, x_cmd, [f.p for f in flights])
    v_true = _column([f.V for f in flights])
    aeros = [spec.plant.aero for spec in specs]
    acts = [spec.plant.actuator for spec in specs]
    col = _column
    gain, ch_const = hinge_terms(
        qbar_true, alpha_true, p_true, v_true, col([a.S_a for a in aeros]), col([a.c_a for a in aeros]),
        col([_calibrated(a) for a in aeros]), col([a.C_Halpha for a in aeros]), col([a.y_m for a in aeros]),
        col([a.r for a in acts]),
    )  # fmt: skip

    blocks = Effects.healthy_rows(n, acts)
    views = [{name: blocks[name][i] for name in _EFFECTS} for i in range(k)]
    for i, spec in enumerate(specs):
        if spec.fault_time_s is not None:
            effects = Effects(**views[i])
            scenario.fault.apply(effects, t0, int(np.argmax(fault_on[i])), spec.fault.values, acts[i])
            for name in _EFFECTS:  # the contract is in place; a rebinding fault still counts
                if getattr(effects, name) is not views[i][name]:
                    blocks[name][i] = getattr(effects, name)

    noise = np.empty((k, n))
    for i, spec in enumerate(specs):
        spec.rng("sensor").standard_normal(out=noise[i])
    noise *= col([spec.position_noise_m for spec in specs])
    # Start at rest on the first command with the chambers balancing the aero load.
    x1_0 = x_cmd[:, 0].copy()
    c_hd, r = np.array([a.C_Hdelta for a in aeros]), np.array([a.r for a in acts])
    f0 = blocks["connection"][:, 0] * rod_force(x1_0, gain[:, 0], ch_const[:, 0], c_hd, r)  # type: ignore[arg-type]
    batch = Batch(scenario, specs, t, x_cmd, fault_on, alpha_aircraft, alpha_true, qbar_true, p_true, v_true,
                  gain, ch_const)  # fmt: skip
    series = {3: x_cmd, 4: noise, 13: gain, 14: ch_const}
    series.update({7 + j: blocks[name] for j, name in enumerate(_EFFECTS[:6])})
    series.update({16 + j: blocks[name] for j, name in enumerate(_EFFECTS[6:])})
    batch.blocks = series
    setups = []
    for i, ((run, seed, _), spec) in enumerate(zip(runs, specs, strict=True)):
        act = acts[i]
        x0 = np.array([float(x1_0[i]), 0.0, -float(f0[i]) / act.stall_force_n])
        realistic = spec.truth.realistic
        if realistic:
            connected = bool(blocks["connection"][i, 0] > 0.5)
            x0 = realistic_start(float(x1_0[i]), float(f0[i]), act.stall_force_n, spec.truth, connected)
        args: list[Any] = [x0, scenario.substeps, scenario.integrator_dt_s, None, None,
                           scenario.quantisation_step_m, act.K]  # fmt: skip
        args += [None] * 12
        for j, block in series.items():
            args[j] = block[i]
        args[15] = spec.plant.vector()
        if realistic:
            args.append(spec.truth.vector(act))
        setups.append(Setup(batch, i, run, seed, tuple(args), realistic))
    return setups


def _roll_rates(scenario: Scenario, x_cmd: np.ndarray, p0: list[float]) -> np.ndarray:
    """True roll rate of each run [rad/s]: constant, or the first-order roll model driven by the
    commanded deflection ``asin(x_cmd / r)`` (see :class:`~fddbench.sim.scenario.RollSpec`)."""
    roll = scenario.roll
    if roll.kind == "constant":
        return _filled(p0, x_cmd.shape[1])
    delta_cmd = np.arcsin(np.clip(x_cmd / scenario.plant.actuator.r, -1.0, 1.0))
    return _column(p0) + _lag_rows(roll.gain_per_s * delta_cmd, scenario.sample_period_s, roll.tau_s)


def _calibrated(aero: Any) -> float:
    """A run's ``C_H0``, which the draw has calibrated."""
    if aero.C_H0 is None:
        raise ValueError("C_H0 must be calibrated before computing loads")
    return float(aero.C_H0)


def _truth_force(
    x4: np.ndarray, position: np.ndarray, gain: np.ndarray, ch_const: np.ndarray, C_Hdelta: float, r: float
) -> np.ndarray:
    """The aerodynamic force the rod carries [N], at the deflection of ``position`` [m]."""
    return x4 * rod_force(position, gain, ch_const, C_Hdelta, r)


def check_finite(X: np.ndarray, hidden: np.ndarray | None, t: np.ndarray) -> None:
    """Raise FloatingPointError from the first sample where the truth's state is not finite."""
    # The plant kernels run with numpy's error model (a division by zero gives inf, no test
    # and branch per division in the vectorised loop): a non-finite truth fails here instead.
    within = compiled_unchecked("all_within")  # one compiled pass per float64 array
    if all_within(X, -np.inf, np.inf, within) and (
        hidden is None or all_within(hidden, -np.inf, np.inf, within)
    ):
        return
    finite = np.isfinite(X).all(axis=1)
    if hidden is not None:
        finite &= np.isfinite(hidden).all(axis=1)
    k = int(np.argmin(finite))
    raise FloatingPointError(
        f"the truth's state is not finite from t = {t[k]:.4g} s on (a division by zero or an "
        "overflow in the plant: check the scenario's plant parameters)"
    )


def finish(setups: Sequence[Setup], outs: Sequence[tuple[np.ndarray, ...]]) -> list[Trial | Exception]:
    """The trials of ``setups`` (rows of one batch) from their kernels' outputs ``outs``.

    A run whose truth is not finite gets its exception in its place.
    """
    results: list[Trial | Exception] = [RuntimeError("not finished")] * len(setups)
    good = []
    for j, (setup, out) in enumerate(zip(setups, outs, strict=True)):
        try:
            check_finite(out[0], out[4] if setup.realistic else None, setup.batch.t[setup.row])
            good.append(j)
        except FloatingPointError as exc:
            results[j] = exc
    if not good:
        return results
    batch = setups[good[0]].batch
    scenario = batch.scenario
    rows = [setups[j].row for j in good]
    n, Ts, s = scenario.n_samples, scenario.sample_period_s, scenario.sensor
    # One draw for the four air-data noises of a run: the same numbers as four draws of n.
    z = np.empty((len(good), 4, n))
    for i, row in enumerate(rows):
        batch.specs[row].rng("flight").standard_normal(out=z[i])
    whole = rows == list(range(len(batch.specs)))  # the usual case: no copy of the rows
    qbar = batch.qbar_true[rows] + s.qbar_noise_pa * z[:, 0]
    alpha_lagged = _lag_rows(_filled(batch.alpha_aircraft[rows, 0], n), Ts, scenario.air_data.alpha_lag_s)
    alpha = alpha_lagged + s.alpha_noise_rad * z[:, 1]
    p = (batch.p_true if whole else batch.p_true[rows]) + s.p_noise_rad_s * z[:, 2]
    V = batch.v_true[rows] + s.v_noise_mps * z[:, 3]
    for i, (j, row) in enumerate(zip(good, rows, strict=True)):
        setup, spec, (X, y, u, u_valve) = setups[j], batch.specs[row], outs[j][:4]
        hidden = outs[j][4] if setup.realistic else None
        # With a compliant attachment the hinge moment acts at the surface's own deflection.
        position = hidden[:, 2] if hidden is not None and spec.truth.attachment.enabled else X[:, 0]
        force = Deferred(_truth_force, X[:, 3], position, batch.gain[row], batch.ch_const[row],
                         spec.plant.aero.C_Hdelta, spec.plant.actuator.r)  # fmt: skip
        obs = Observations(t=batch.t[row], x_cmd=batch.x_cmd[row], u=u, y=y, qbar=qbar[i], alpha=alpha[i],
                           p=p[i], V=V[i])  # fmt: skip
        truth = Truth(x=X, fault=batch.fault_on[row], alpha=batch.alpha_true[row], aero_force=force,
                      p=batch.p_true[row], u_valve=u_valve, fault_kind=scenario.fault.kind,
                      fault_values=dict(spec.fault.values), hidden=hidden, dynamics=spec.truth)  # fmt: skip
        results[j] = Trial(scenario_id=scenario.id, run=setup.run, seed=setup.seed, observations=obs,
                           truth=truth, fault_time=spec.fault_time_s,
                           parameters=spec.parameters())  # fmt: skip
    return results
