"""The paper's Figures 1-5 (and the residual tests' statistic) for one run, every alarm episode drawn."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ...detect.sandbox import sandbox_for, trial_payload
from ...detector import DetectorOutput, NominalModel
from ...errors import InputError
from ...score.metrics import DEFAULT_MERGE_GAP_S, alarm_episodes, detection_time
from ...sim.scenario import load_scenario
from ...sim.simulate import simulate
from ...sim.trial import Trial
from ..campaign import Contender
from .common import (
    FALSE_ALARM_COLOUR,
    FAULT_COLOUR,
    PALETTE,
    TRUTH_COLOUR,
    contender_colours,
    legend_outside,
    save,
)


@dataclass
class RunOutputs:
    """One trial and the outputs of the contenders on it."""

    scenario_id: str
    run: int
    seed: int
    trial: Trial
    outputs: dict[str, DetectorOutput]
    params: dict[str, dict]
    merge_gap_s: float = DEFAULT_MERGE_GAP_S
    #: Each contender's detector id (``ekf``, ``path/file.py:Class``), for labels.
    detectors: dict[str, str] = dataclasses.field(default_factory=dict)


def run_detectors(
    scenario: str, run: int, seed: int, contenders: list[Contender], recording: str | Path | None = None
) -> RunOutputs:
    """Simulate one trial (or read ``recording``, with ``scenario`` as its nominal model, else
    the one its sidecar names) and run each contender on it (fitting those that learn first,
    on the default number of training runs)."""
    if recording is not None:
        from ...sim.recording import read_recording

        rec = read_recording(recording)
        model_ref = scenario or rec.model
        if not model_ref:
            raise InputError(
                str(recording), "model", "no nominal model: the sidecar names none", "--scenario"
            )
        sc = load_scenario(model_ref)
        trial = rec.trial()
    else:
        sc = load_scenario(scenario)
        trial = simulate(sc, run=run, seed=seed)
    model = NominalModel.from_scenario(sc, trial.observations)
    outputs, params, detectors = {}, {}, {}
    payload = trial_payload(trial.observations, model)
    # A detector that learns is fitted as a campaign fits it: the scenario's fault-free twin,
    # at the training run indices, in its sandbox.
    from ..campaign.training import fit_contenders

    contenders = list(fit_contenders(contenders, [sc], seed)[0])
    for c in contenders:
        # In the sandbox, like a campaign: the plugin never shares a process with the truth.
        params[c.name] = c.describe()["params"]
        outcome = sandbox_for(c.ref).run(payload, trial.observations.n_samples)
        if outcome.output is None:
            raise InputError("--detector", c.name, f"run {run} {outcome.status}: {outcome.message}")
        outputs[c.name] = outcome.output
        detectors[c.name] = c.detector
    return RunOutputs(sc.id, run, seed, trial, outputs, params, sc.scoring.merge_gap_s, detectors)


def _mark_fault(ax, t_f: float | None) -> None:
    if t_f is not None:
        ax.axvline(t_f, color=FAULT_COLOUR, ls="--", lw=1, label=f"fault ({t_f:g} s)")


def _finish(ax, r: RunOutputs, ylabel: str, what: str, plotted: list[str], fault: bool = True) -> None:
    """Fault marker, axis labels with units, a title naming what is plotted, legend outside."""
    if fault:
        _mark_fault(ax, r.trial.fault_time)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(_title(r, what, plotted))
    legend_outside(ax)
    ax.grid(alpha=0.3)


def _title(r: RunOutputs, what: str, plotted: list[str] | None = None) -> str:
    names = ", ".join(plotted) if plotted else ""
    head = f"{r.scenario_id}, run {r.run}, seed {r.seed}"
    return f"{what}\n{head}: {names}" if names else f"{what}\n{head}"


def episode_table(r: RunOutputs, names: list[str]) -> pd.DataFrame:
    """Every alarm episode of the named contenders: start, end and kind.

    ``kind`` is ``false alarm`` (starts before the fault, or anywhere in a fault-free run),
    ``detection`` (the first episode that starts at or after the fault) or ``after detection``.
    Episodes are merged with the scenario's gap and the detection is the scorer's own
    (:func:`~fddbench.score.metrics.detection_time`), so the figure shows what ``runs.csv`` counts.
    """
    t, t_f = r.trial.observations.t, r.trial.fault_time
    rows = []
    for name in names:
        alarm = r.outputs[name].alarm
        detection = detection_time(t, alarm, t_f, r.merge_gap_s)
        for i0, i1 in alarm_episodes(t, alarm, r.merge_gap_s):
            start, end = float(t[i0]), float(t[i1])
            # Every episode before the detection (or in a run without one) started before the fault.
            if detection is None or start < detection:
                kind = "false alarm"
            elif start == detection:
                kind = "detection"
            else:
                kind = "after detection"
            rows.append({"contender": name, "start_s": start, "end_s": end, "kind": kind})
    return pd.DataFrame(rows, columns=["contender", "start_s", "end_s", "kind"])


def _draw_episodes(ax, r: RunOutputs, episodes: pd.DataFrame, colours: dict[str, tuple]) -> None:
    """Alarm episodes on the x4 trace: detections as open circles, false alarms as red crosses
    with a red bar over their duration, so an early alarm is as visible as the detection."""
    t, t_f = r.trial.observations.t, r.trial.fault_time
    labelled: set[tuple[str, str]] = set()
    for e in episodes.itertuples():
        est = np.asarray(r.outputs[e.contender].estimate)
        i0 = min(int(np.searchsorted(t, e.start_s)), t.size - 1)
        i1 = min(int(np.searchsorted(t, e.end_s)), t.size - 1)
        col = colours[e.contender]
        key = (e.contender, e.kind)
        if e.kind == "detection":
            label = f"{e.contender}: detection at {e.start_s:.2f} s (+{e.start_s - t_f:.2f} s)"
            ax.plot([e.start_s], [est[i0]], "o", color=col, ms=8, mfc="none", mew=1.5, label=label)
        elif e.kind == "false alarm":
            n = int(((episodes.contender == e.contender) & (episodes.kind == "false alarm")).sum())
            label = f"{e.contender}: false alarm ({n} episode{'s' if n != 1 else ''})"
            ax.plot([e.start_s], [est[i0]], "x", color=FALSE_ALARM_COLOUR, ms=8, mew=2,
                    label=None if key in labelled else label)  # fmt: skip
            ax.plot(t[i0 : i1 + 1], est[i0 : i1 + 1], color=FALSE_ALARM_COLOUR, lw=3, alpha=0.6)
        else:
            ax.plot([e.start_s], [est[i0]], "|", color=col, ms=10, mew=1.5,
                    label=None if key in labelled else f"{e.contender}: later alarm episode")  # fmt: skip
        labelled.add(key)


def fig_rod_and_force(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """Paper Fig. 1: rod position [mm] (left axis) and aerodynamic rod force [kN] (right axis).

    The paper normalises both; two axes with units keep the numbers readable, and the CSV also
    holds the normalised series (by the half stroke and by the stall force Ap Ps).
    """
    sc = load_scenario(r.scenario_id)
    t = r.trial.observations.t
    a = sc.plant.actuator
    x1 = r.trial.truth.x[:, 0]
    force = r.trial.truth.aero_force
    fig, ax = plt.subplots(figsize=(8, 4))
    ax2 = ax.twinx()
    c1, c2 = PALETTE[0], PALETTE[1]
    l1 = ax.plot(t, x1 * 1e3, color=c1, lw=1.2, label="rod position x1")
    l2 = ax2.plot(t, force * 1e-3, color=c2, lw=1.2, label="aerodynamic rod force F_aero")
    ax.set_ylabel("rod position x1 [mm]", color=c1)
    ax2.set_ylabel("aerodynamic rod force F_aero [kN]", color=c2)
    lines = l1 + l2
    if r.trial.fault_time is not None:
        lines.append(ax.axvline(r.trial.fault_time, color=FAULT_COLOUR, ls="--", lw=1,
                                label=f"fault ({r.trial.fault_time:g} s)"))  # fmt: skip
    ax.set_xlabel("time [s]")
    ax.set_title(f"Rod position and aerodynamic force\n{r.scenario_id}, run {r.run}, seed {r.seed}")
    ax.legend(typing.cast(Any, lines), [str(ln.get_label()) for ln in lines], loc="upper left",
              bbox_to_anchor=(1.12, 1.0), fontsize=8, borderaxespad=0.0)  # fmt: skip
    ax.grid(alpha=0.3)
    frame = pd.DataFrame(
        {
            "t_s": t,
            "x1_m": x1,
            "aero_force_n": force,
            "x1_over_stroke": x1 / a.stroke_m,
            "aero_force_over_stall": force / a.stall_force_n,
        }
    )
    return save(fig, frame, out, "fig1_rod_and_force", svg)


def _estimators(r: RunOutputs) -> dict[str, DetectorOutput]:
    return {k: v for k, v in r.outputs.items() if v.estimate is not None}


def fig_x4_estimates(
    r: RunOutputs,
    out: Path,
    svg: bool = False,
    stem: str = "fig2_x4_estimates",
    title: str = "Estimate of the augmented state x4",
) -> list[Path]:
    """Paper Fig. 2/3: x4_hat of each filter, the fault, the +-epsilon band and every alarm episode.

    Writes ``STEM.csv`` (the series, with each contender's alarm) and ``STEM_episodes.csv``
    (the episodes drawn: start, end, kind).
    """
    t = r.trial.observations.t
    names = list(_estimators(r))
    colours = contender_colours(names)
    fig, ax = plt.subplots(figsize=(8, 4))
    frame: dict[str, Any] = {"t_s": t, "x4_true": r.trial.truth.x[:, 3]}
    eps = 0.02
    for name in names:
        o = r.outputs[name]
        eps = float(r.params[name].get("epsilon", eps))
        ax.plot(t, np.asarray(o.estimate), color=colours[name], lw=1.2, label=f"{name}: x4_hat")
        frame[f"{name}.x4_hat"] = o.estimate
        frame[f"{name}.alarm"] = o.alarm.astype(int)
    episodes = episode_table(r, names)
    _draw_episodes(ax, r, episodes, colours)
    ax.plot(t, r.trial.truth.x[:, 3], color=TRUTH_COLOUR, lw=1, ls=":", label="x4 true")
    ax.axhspan(-eps, eps, color=FALSE_ALARM_COLOUR, alpha=0.12, label=f"fault band +-{eps:g}")
    _finish(ax, r, "connection parameter x4 [-]", title, names)
    paths = save(fig, pd.DataFrame(frame), out, stem, svg)
    episodes.to_csv(out / f"{stem}_episodes.csv", index=False, float_format="%.9g")
    return [*paths, out / f"{stem}_episodes.csv"]


def fig_error_zoom(
    r: RunOutputs, out: Path, svg: bool = False, before_s: float = 1.0, after_s: float = 4.0
) -> list[Path]:
    """Paper Fig. 4: x4 estimation error around the fault with +-3 sigma bands and the alarms.

    Every alarm episode that overlaps the window is marked on the time axis (false alarms in
    red); ``fig4_error_zoom_episodes.csv`` lists them.
    """
    t = r.trial.observations.t
    t_f = r.trial.fault_time if r.trial.fault_time is not None else t[len(t) // 2]
    win = (t >= t_f - before_s) & (t <= t_f + after_s)
    names = [k for k, o in _estimators(r).items() if o.variance is not None]
    colours = contender_colours(names)
    fig, ax = plt.subplots(figsize=(8, 4))
    frame: dict[str, Any] = {"t_s": t[win]}
    for name in names:
        o, col = r.outputs[name], colours[name]
        err = (np.asarray(o.estimate) - r.trial.truth.x[:, 3])[win]
        s3 = 3.0 * np.sqrt(np.maximum(np.asarray(o.variance)[win], 0.0))
        ax.plot(t[win], err, color=col, label=f"{name}: x4_hat - x4")
        ax.fill_between(t[win], -s3, s3, color=col, alpha=0.15, label=f"{name}: +-3 sqrt(P44)")
        frame[f"{name}.error"], frame[f"{name}.three_sigma"] = err, s3
        frame[f"{name}.alarm"] = o.alarm[win].astype(int)
    lo, hi = float(t[win][0]), float(t[win][-1])
    episodes = episode_table(r, names)
    episodes = episodes[(episodes.end_s >= lo) & (episodes.start_s <= hi)]
    labelled: set[tuple[str, str]] = set()
    for e in episodes.itertuples():
        mark: Any = FALSE_ALARM_COLOUR if e.kind == "false alarm" else colours[str(e.contender)]
        key = (e.contender, e.kind)
        ax.axvspan(max(e.start_s, lo), min(e.end_s, hi) + 0.01, ymin=0.0, ymax=0.04, color=mark,
                   alpha=0.8, label=None if key in labelled else f"{e.contender}: {e.kind}")  # fmt: skip
        labelled.add(key)
    _finish(ax, r, "x4 estimation error [-]", "Estimation error of x4 around the fault", names)
    paths = save(fig, pd.DataFrame(frame), out, "fig4_error_zoom", svg)
    episodes.to_csv(out / "fig4_error_zoom_episodes.csv", index=False, float_format="%.9g")
    return [*paths, out / "fig4_error_zoom_episodes.csv"]


def fig_theta(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """Paper Fig. 5: theta of each adaptive filter, and its innovation statistic against gamma."""
    adaptive = {k: v for k, v in r.outputs.items() if "theta" in v.traces}
    colours = contender_colours(list(adaptive))
    t = r.trial.observations.t
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    frame = {"t_s": t}
    for name, o in adaptive.items():
        col = colours[name]
        p = r.params[name]
        a1.plot(t, o.traces["theta"], color=col, label=f"{name}: theta")
        stat = o.traces["innovation_statistic"]
        # Zero before the window (or the baseline) has filled: not drawn on the log axis.
        a2.semilogy(t, np.where(stat > 0, stat, np.nan), color=col, lw=0.8, label=f"{name}: I")
        a2.axhline(p["gamma0"], color=col, ls=":", lw=1, label=f"{name}: gamma0 = {p['gamma0']:g}")
        a2.axhline(p["gamma1"], color=col, ls="--", lw=1, label=f"{name}: gamma1 = {p['gamma1']:g}")
        frame[f"{name}.theta"], frame[f"{name}.innovation_statistic"] = o.traces["theta"], stat
    for ax in (a1, a2):
        _mark_fault(ax, r.trial.fault_time)
        ax.grid(alpha=0.3)
        legend_outside(ax, 7)
    a1.set_ylabel("theta [-]")
    units = {r.params[n]["normalisation"] for n in adaptive}
    if units == {"baseline"}:
        a2.set_ylabel("I / its baseline [-]")
    elif units == {"none"}:
        a2.set_ylabel("innovation I [m^2 s]")
    else:
        a2.set_ylabel("I [m^2 s] or I / baseline [-]")
    a2.set_xlabel("time [s]")
    a1.set_title(_title(r, "A-EKF adaptation: theta and the innovation statistic I", list(adaptive)))
    return save(fig, pd.DataFrame(frame), out, "fig5_theta", svg)


#: What the ``statistic`` trace of each built-in residual test is (Fig. 6's labels).
STATISTIC_LABELS = {
    "linear-residual": "mean e^2/S over the window",
    "innovation-cusum": "CUSUM max(g+, g-) of the normalised innovation",
}


def _residual_tests(r: RunOutputs) -> dict[str, DetectorOutput]:
    return {k: v for k, v in r.outputs.items() if "statistic" in v.traces and "threshold" in r.params[k]}


def fig_residual_statistic(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """Fig. 6: each residual test's statistic against its threshold, labelled per detector."""
    res = _residual_tests(r)
    colours = contender_colours(list(res))
    t = r.trial.observations.t
    fig, ax = plt.subplots(figsize=(8, 4))
    frame = {"t_s": t}
    for name, o in res.items():
        col = colours[name]
        what = STATISTIC_LABELS.get(r.detectors.get(name, ""), "its test statistic")
        ax.plot(t, o.traces["statistic"], color=col, lw=1, label=f"{name}: {what}")
        ax.axhline(r.params[name]["threshold"], color=col, ls="--", label=f"{name}: threshold")
        frame[f"{name}.statistic"] = o.traces["statistic"]
        frame[f"{name}.alarm"] = o.alarm.astype(int)
    kinds = {r.detectors.get(n, "") for n in res}
    ylabel = "normalised residual energy [-]" if kinds == {"linear-residual"} else "test statistic [-]"
    _finish(ax, r, ylabel, "Residual tests: statistic and threshold", list(res))
    return save(fig, pd.DataFrame(frame), out, "fig6_residual_statistic", svg)


def ekf_with_aekf_q(r: RunOutputs) -> list[Contender]:
    """Fig. 3's contenders: the EKF run with each plotted A-EKF's base Q (its q and q_units).

    With no A-EKF among the contenders, the ``ekf=aekf-q`` tuning (the paper's Q_A-EKF).
    """
    adaptive = [n for n, o in r.outputs.items() if "theta" in o.traces and "q" in r.params[n]]
    if not adaptive:
        return [Contender("ekf", "aekf-q")]
    out = []
    for name in adaptive:
        p = r.params[name]
        overrides = (
            ("q", ",".join(repr(float(v)) for v in p["q"])),
            ("q_units", str(p.get("q_units", "si"))),
            ("epsilon", repr(float(p.get("epsilon", 0.02)))),
        )
        out.append(Contender("ekf", None, overrides, label=f"ekf with the Q of {name}"))
    return out


def default_run_figures_dir(scenario_id: str, run: int, seed: int) -> Path:
    """``results/figures/<scenario>-run<R>-seed<S>``: under results/, never in the package."""
    return Path("results") / "figures" / f"{scenario_id}-run{run}-seed{seed}"


def fig_indicators(r: RunOutputs, names: list[str], out: Path, svg: bool = False) -> list[Path]:
    """Fig. 7, for contenders no other figure draws: each one's indicator and alarm episodes."""
    t = r.trial.observations.t
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.2 + 1.8 * len(names)), sharex=True, squeeze=False)
    frame: dict[str, Any] = {"t_s": t}
    colours = contender_colours(names)
    for ax, name in zip(axes[:, 0], names, strict=True):
        o = r.outputs[name]
        ax.plot(t, o.indicator, color=colours[name], lw=1, label=f"{name}: indicator")
        if o.threshold is not None:
            ax.axhline(o.threshold, color=colours[name], ls="--", lw=1, label=f"{name}: threshold")
        for i0, i1 in alarm_episodes(t, o.alarm, r.merge_gap_s):
            ax.axvspan(float(t[i0]), float(t[i1]), color=FALSE_ALARM_COLOUR, alpha=0.15, lw=0)
        _mark_fault(ax, r.trial.fault_time)
        ax.set_ylabel("indicator [-]")
        ax.grid(alpha=0.3)
        legend_outside(ax, 7)
        frame[f"{name}.indicator"], frame[f"{name}.alarm"] = o.indicator, o.alarm.astype(int)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(_title(r, "Indicator and alarm episodes (shaded)", names))
    return save(fig, pd.DataFrame(frame), out, "fig7_indicators", svg)


def plot_run(
    scenario: str,
    run: int,
    seed: int,
    contenders: list[Contender],
    out: Path | None = None,
    svg: bool = False,
    with_aekf_q: bool = True,
    notes: list[str] | None = None,
    recording: str | Path | None = None,
) -> list[Path]:
    """The paper's Fig. 1-5 for one run, Fig. 6 for residual tests, Fig. 7 for the rest.

    Fig. 2 and 4 draw the contenders with an x4 estimate, Fig. 3 (with ``with_aekf_q``, the
    default) the EKF run with each plotted A-EKF's Q, and only when an adaptive filter is
    plotted; Fig. 5 the adaptive filters, Fig. 6 the contenders with a ``statistic`` trace and a
    threshold. A contender none of these draws gets its indicator and alarms in Fig. 7, and a
    line in ``notes`` saying why. ``out`` defaults to :func:`default_run_figures_dir`. With
    ``recording``, the figures are of that recorded run (its truth, where it has none, is not
    drawn) and ``scenario`` names its nominal model ("" for the one its sidecar names).
    """
    r = run_detectors(scenario, run, seed, contenders, recording)
    out = Path(out) if out is not None else default_run_figures_dir(r.scenario_id, run, seed)
    paths = fig_rod_and_force(r, out, svg)
    estimators = _estimators(r)
    adaptive = [n for n, o in r.outputs.items() if "theta" in o.traces]
    if estimators:
        paths += fig_x4_estimates(r, out, svg)
    if with_aekf_q and adaptive:
        extra = run_detectors(scenario, run, seed, ekf_with_aekf_q(r), recording)
        r3 = RunOutputs(r.scenario_id, r.run, r.seed, r.trial, extra.outputs, extra.params, r.merge_gap_s)
        paths += fig_x4_estimates(
            r3, out, svg, stem="fig3_ekf_with_aekf_q", title="Estimate of x4 by the EKF with the A-EKF's Q"
        )
    if estimators:
        paths += fig_error_zoom(r, out, svg)
    if adaptive:
        paths += fig_theta(r, out, svg)
    tests = _residual_tests(r)
    if tests:
        paths += fig_residual_statistic(r, out, svg)
    rest = [n for n in r.outputs if n not in estimators and n not in tests and n not in adaptive]
    if rest:
        paths += fig_indicators(r, rest, out, svg)
        if notes is not None:
            for name in rest:
                notes.append(
                    f"{name}: no x4 estimate, no theta trace and no 'statistic' trace with a threshold in "
                    "its output, so Fig. 2-6 cannot draw it; its indicator and alarms are in fig7_indicators"
                )
    return paths


# --------------------------------------------------------------------------------------------
