"""Fitting the detectors that learn: fault-free training trials, fitted in the sandbox, recorded.

A contender whose detector sets ``learns`` is fitted once per campaign, before any run, on the
fault-free twins of the campaign's scenarios (one per distinct flight condition), runs
``TRAIN_FIRST_RUN .. TRAIN_FIRST_RUN + train_runs - 1`` of the campaign's seed: run indices no
evaluation (``0 ..``) and no calibration (past the evaluation's) reaches, which the campaign
checks. The fit runs in the contender's sandbox; what comes back is its fitted instance,
pickled, which this process never unpickles: it travels in the contender (and so in every
task, to every worker, local or on Dask) and each sandbox child builds from it. Its hash is part
of the contender's identity in the manifest, so ``--resume`` refuses a changed training set or
a fit that no longer gives the same state.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from typing import Any

from ...defaults import DEFAULT_TRAIN_RUNS, TRAIN_FIRST_RUN
from ...detect.sandbox import wire
from ...detect.sandbox.fitting import fit_in_sandbox
from ...detect.sandbox.supervisor import sandbox_for
from ...detector import NominalModel
from ...errors import InputError
from ...sim.scenario import Scenario
from ...sim.simulate import simulate
from ...sim.twins import condition_key, fault_free_twin
from .contenders import Contender


def training_scenarios(scenarios: Sequence[Scenario]) -> list[Scenario]:
    """The fault-free twins of ``scenarios``, one per distinct flight condition."""
    out: list[Scenario] = []
    seen: set[str] = set()
    for s in scenarios:
        twin = fault_free_twin(s)
        key = condition_key(twin)
        if key not in seen:
            seen.add(key)
            out.append(twin)
    return out


def check_disjoint(first_run: int, runs: int) -> None:
    """Refuse evaluation (or calibration) run indices that would reach the training runs'."""
    if first_run + runs > TRAIN_FIRST_RUN:
        raise InputError(
            "--runs", "", f"runs {first_run}..{first_run + runs - 1} reach the training runs "
            f"(from {TRAIN_FIRST_RUN:,})", f"run indices below {TRAIN_FIRST_RUN:,}",
        )  # fmt: skip


def fit_contenders(
    contenders: Sequence[Contender],
    scenarios: Sequence[Scenario],
    seed: int,
    train_runs: int = DEFAULT_TRAIN_RUNS,
    time_limit_s: float = 0.0,
) -> tuple[tuple[Contender, ...], dict[str, Any] | None]:
    """Fit every contender that learns; the others are returned as they are.

    Parameters
    ----------
    contenders : sequence of Contender
        The campaign's contenders (a contender already fitted is fitted again).
    scenarios : sequence of Scenario
        The campaign's scenarios; training uses their fault-free twins.
    seed : int
        The campaign's master seed.
    train_runs : int
        Training runs per distinct flight condition.
    time_limit_s : float
        The per-run time limit; the fit may take it once per training trial (0: no limit).

    Returns
    -------
    contenders : tuple of Contender
        With ``fitted`` set for those that learn.
    record : dict or None
        For the manifest: the training runs, scenarios, seed and each fitted state's hash; None
        when no contender learns.

    Raises
    ------
    SandboxError
        When a fit fails: one line naming the detector.
    """
    learning = [c for c in contenders if c.describe().get("learns")]
    if not learning:
        return tuple(contenders), None
    if train_runs < 1:
        raise InputError(
            "--train-runs", "", f"a detector that learns needs training runs >= 1, got {train_runs}"
        )
    twins = training_scenarios(scenarios)
    payloads = []
    for sc in twins:
        for run in range(TRAIN_FIRST_RUN, TRAIN_FIRST_RUN + train_runs):
            obs = simulate(sc, run, seed).observations
            payloads.append(wire.trial_payload(obs, NominalModel.from_scenario(sc, obs)))
    limit = time_limit_s * len(payloads) if time_limit_s > 0 else 0.0
    fitted: dict[str, dict[str, Any]] = {}
    out = []
    for c in contenders:
        if c not in learning:
            out.append(c)
            continue
        state, seconds = fit_in_sandbox(sandbox_for(dataclasses.replace(c, fitted=None).ref), payloads, limit)
        out.append(dataclasses.replace(c, fitted=state))
        fitted[c.name] = {
            "sha256": hashlib.sha256(state).hexdigest(),
            "bytes": len(state),
            "fit_seconds": seconds,
        }
    record = {
        "first_run": TRAIN_FIRST_RUN,
        "runs": train_runs,
        "seed": seed,
        "scenarios": [{"id": s.id, "sha256": s.sha256} for s in twins],
        "fitted": fitted,
    }
    return tuple(out), record


def training_identity(record: dict[str, Any] | None) -> Any:
    """What of a training record ``--resume`` must find unchanged (not the fit's duration)."""
    if not record:
        return None
    return {
        **{k: record[k] for k in ("first_run", "runs", "seed", "scenarios")},
        "fitted": {k: v["sha256"] for k, v in record["fitted"].items()},
    }
