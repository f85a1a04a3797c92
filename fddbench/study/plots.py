"""Figures (matplotlib, Agg backend): the paper's Figures 1-5 for one run, and campaign plots.

Every figure is written as PNG (and SVG on request) with the plotted series beside it as CSV,
so it can be redrawn elsewhere.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..detect.sandbox import sandbox_for, trial_payload
from ..detector import DetectorOutput, NominalModel
from ..errors import InputError
from ..score.metrics import DEFAULT_MERGE_GAP_S, alarm_episodes, detection_time
from ..score.results import read_runs_frame
from ..sim.scenario import load_scenario
from ..sim.simulate import simulate
from ..sim.trial import Trial
from .campaign import Contender

#: Reserved: the fault marker and band, false alarms and the truth keep these; contenders never.
FAULT_COLOUR, FALSE_ALARM_COLOUR, TRUTH_COLOUR = "k", "tab:red", "0.4"
#: tab10 without its red (index 3, false alarms) and grey (index 7, the truth).
_PALETTE = [c for i, c in enumerate(typing.cast(Any, plt.get_cmap("tab10")).colors) if i not in (3, 7)]


def contender_colours(names: list[str]) -> dict[str, tuple]:
    """One colour per contender, never repeated and never a reserved colour.

    tab10 without its red and grey gives 8; beyond that, evenly spaced hues.
    """
    if len(names) <= len(_PALETTE):
        cols = list(_PALETTE[: len(names)])
    else:
        cols = [plt.get_cmap("hsv")(i / len(names)) for i in range(len(names))]
    return dict(zip(names, cols, strict=True))


def _legend_outside(ax, fontsize: int = 8) -> None:
    """Legend to the right of the axes, so it never hides data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=fontsize, borderaxespad=0.0)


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


def run_detectors(scenario: str, run: int, seed: int, contenders: list[Contender]) -> RunOutputs:
    """Simulate one trial and run each contender on it."""
    sc = load_scenario(scenario)
    trial = simulate(sc, run=run, seed=seed)
    model = NominalModel.from_scenario(sc, trial.observations)
    outputs, params = {}, {}
    payload = trial_payload(trial.observations, model)
    for c in contenders:
        # In the sandbox, like a campaign: the plugin never shares a process with the truth.
        params[c.name] = c.describe()["params"]
        outcome = sandbox_for(c.ref).run(payload, trial.observations.n_samples)
        if outcome.output is None:
            raise InputError("--detector", c.name, f"run {run} {outcome.status}: {outcome.message}")
        outputs[c.name] = outcome.output
    return RunOutputs(sc.id, run, seed, trial, outputs, params, sc.scoring.merge_gap_s)


def _save(fig, frame: pd.DataFrame, out: Path, stem: str, svg: bool) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.csv"]
    fig.savefig(paths[0], dpi=110, bbox_inches="tight", metadata={"Software": None})
    if svg:
        paths.append(out / f"{stem}.svg")
        fig.savefig(paths[-1], bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    frame.to_csv(paths[1], index=False, float_format="%.9g")
    return paths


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
    _legend_outside(ax)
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
    c1, c2 = _PALETTE[0], _PALETTE[1]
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
    return _save(fig, frame, out, "fig1_rod_and_force", svg)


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
    paths = _save(fig, pd.DataFrame(frame), out, stem, svg)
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
    paths = _save(fig, pd.DataFrame(frame), out, "fig4_error_zoom", svg)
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
        _legend_outside(ax, 7)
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
    return _save(fig, pd.DataFrame(frame), out, "fig5_theta", svg)


def fig_residual_statistic(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """The linear-residual baseline: its windowed statistic and threshold."""
    res = {k: v for k, v in r.outputs.items() if "statistic" in v.traces and "threshold" in r.params[k]}
    colours = contender_colours(list(res))
    t = r.trial.observations.t
    fig, ax = plt.subplots(figsize=(8, 4))
    frame = {"t_s": t}
    for name, o in res.items():
        col = colours[name]
        ax.plot(t, o.traces["statistic"], color=col, lw=1, label=f"{name}: mean e^2/S over the window")
        ax.axhline(r.params[name]["threshold"], color=col, ls="--", label=f"{name}: threshold")
        frame[f"{name}.statistic"] = o.traces["statistic"]
        frame[f"{name}.alarm"] = o.alarm.astype(int)
    _finish(ax, r, "normalised residual energy [-]", "Linearised residual test", list(res))
    return _save(fig, pd.DataFrame(frame), out, "fig6_residual_statistic", svg)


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


def plot_run(
    scenario: str,
    run: int,
    seed: int,
    contenders: list[Contender],
    out: Path | None = None,
    svg: bool = False,
    with_aekf_q: bool = True,
) -> list[Path]:
    """The paper's Fig. 1-5 for one run (and Fig. 6 for a residual test).

    ``with_aekf_q`` (default) includes Fig. 3, the EKF run with the A-EKF's Q; ``out`` defaults
    to :func:`default_run_figures_dir`.
    """
    r = run_detectors(scenario, run, seed, contenders)
    out = Path(out) if out is not None else default_run_figures_dir(r.scenario_id, run, seed)
    paths = fig_rod_and_force(r, out, svg)
    if _estimators(r):
        paths += fig_x4_estimates(r, out, svg)
    if with_aekf_q:
        extra = run_detectors(scenario, run, seed, ekf_with_aekf_q(r))
        r3 = RunOutputs(r.scenario_id, r.run, r.seed, r.trial, extra.outputs, extra.params, r.merge_gap_s)
        paths += fig_x4_estimates(
            r3, out, svg, stem="fig3_ekf_with_aekf_q", title="Estimate of x4 by the EKF with the A-EKF's Q"
        )
    if _estimators(r):
        paths += fig_error_zoom(r, out, svg)
    if any("theta" in o.traces for o in r.outputs.values()):
        paths += fig_theta(r, out, svg)
    if any("statistic" in o.traces and "threshold" in r.params[k] for k, o in r.outputs.items()):
        paths += fig_residual_statistic(r, out, svg)
    return paths


# --------------------------------------------------------------------------------------------


#: Column suffix -> (quantity unit, [(threshold, factor, unit), ...] largest first).
_UNITS: dict[str, list[tuple[float, float, str]]] = {
    "_pa": [(1e8, 1e-9, "GPa"), (1e5, 1e-6, "MPa"), (1e2, 1e-3, "kPa"), (0.0, 1.0, "Pa")],
    "_rad": [(0.0, 180.0 / np.pi, "deg")],
    "_per_rad": [(0.0, 1.0, "1/rad")],
    "_m": [(0.1, 1.0, "m"), (1e-4, 1e3, "mm"), (0.0, 1e6, "um")],
    "_m_s": [(0.1, 1.0, "m/s"), (0.0, 1e3, "mm/s")],
    "_m3_s": [(0.0, 1e3, "L/s")],
    "_m3": [(0.0, 1e3, "L")],
    "_ns_m": [(1e3, 1e-3, "kN s/m"), (0.0, 1.0, "N s/m")],
    "_kg_m3": [(0.0, 1.0, "kg/m^3")],
    "_kg": [(0.0, 1.0, "kg")],
    "_mps": [(0.0, 1.0, "m/s")],
    "_s": [(0.0, 1.0, "s")],
}


def readable_parameter(column: str, values: pd.Series) -> tuple[str, float]:
    """Axis label and scale factor for a sampled-parameter column (``E_pa`` -> ``E [GPa]``, 1e-9)."""
    finite = pd.to_numeric(values, errors="coerce").abs().dropna()
    size = float(finite.median()) if len(finite) else 0.0
    # Longest suffix first: "_per_rad" before "_rad", "_m3_s" before "_s".
    for suffix in sorted(_UNITS, key=len, reverse=True):
        if column.endswith(suffix):
            name = column[: -len(suffix)]
            for threshold, factor, unit in _UNITS[suffix]:
                if size >= threshold:
                    return f"{name} [{unit}]", factor
    return f"{column} [-]", 1.0


def _rate_limits(summary: pd.DataFrame, base: str) -> tuple[float, float]:
    """A rate axis zoomed to the plotted values and their intervals, inside [0, 1], with margin."""
    cols = [c for c in (base, f"{base}_lo", f"{base}_hi") if c in summary]
    vals = pd.to_numeric(summary[cols].stack(), errors="coerce").dropna().to_numpy(float)
    if vals.size == 0:
        return -0.05, 1.05
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(0.02, 0.08 * (hi - lo))
    return max(-0.02, lo - pad), min(1.02, hi + pad)


def plot_campaign(
    results_dir: Path,
    out: Path | None = None,
    param: str = "E_pa",
    svg: bool = False,
    param2: str | None = None,
) -> list[Path]:
    """Campaign figures from a results folder: delays, rates with intervals, delay vs a parameter.

    With ``param2``, also a map of the fault runs over (``param``, ``param2``): one panel per
    contender, detected runs coloured by their delay, missed runs as red crosses.
    """
    results_dir = Path(results_dir)
    runs = read_runs_frame(results_dir / "runs.csv")
    summary = pd.read_csv(results_dir / "summary.csv", dtype={"scenario": str, "contender": str})
    out = Path(out) if out is not None else results_dir / "figures"
    ok = runs[runs["status"] == "ok"]
    contenders = list(dict.fromkeys(runs["contender"]))
    colours = contender_colours(contenders)
    n_runs = int(runs["run"].max()) + 1 if len(runs) else 0
    paths: list[Path] = []

    # 1. Delay distributions: box per contender and scenario, with the individual runs.
    faulty = ok[ok["detection_delay_s"].notna()]
    scen_f = list(dict.fromkeys(faulty["scenario"]))
    fig, axes = plt.subplots(1, max(1, len(scen_f)), figsize=(4 + 3 * max(1, len(scen_f)), 4), squeeze=False)
    rows = []
    rng = np.random.default_rng(0)
    for ax, sid in zip(axes[0], scen_f or ["(no detections)"], strict=False):
        data = [
            faulty[(faulty.scenario == sid) & (faulty.contender == c)]["detection_delay_s"].to_numpy()
            for c in contenders
        ]
        ax.boxplot([d if len(d) else [np.nan] for d in data], showfliers=False)
        ax.set_xticks(range(1, len(contenders) + 1), contenders, rotation=30, ha="right", fontsize=8)
        for i, d in enumerate(data, start=1):
            ax.plot(
                i + rng.uniform(-0.15, 0.15, len(d)),
                d,
                ".",
                color=colours[contenders[i - 1]],
                alpha=0.6,
                ms=4,
            )
            rows += [{"scenario": sid, "contender": contenders[i - 1], "detection_delay_s": v} for v in d]
        ax.set_ylabel("detection delay [s]")
        ax.set_title(f"Detection delay (detected runs)\n{sid}, {n_runs} runs per contender", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    paths += _save(
        fig,
        pd.DataFrame(rows, columns=["scenario", "contender", "detection_delay_s"]),
        out,
        "campaign_delays",
        svg,
    )

    # 2. Detection and false-alarm rates with their 95 % intervals.
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    scen = list(dict.fromkeys(summary["scenario"]))
    width = 0.8 / max(1, len(contenders))
    for j, c in enumerate(contenders):
        s = summary[summary.contender == c].set_index("scenario").reindex(scen)
        x = np.arange(len(scen)) + j * width
        for ax, base in ((a1, "detection_rate"), (a2, "false_alarm_rate")):
            v = s[base].to_numpy(dtype=float)
            lo, hi = s[f"{base}_lo"].to_numpy(dtype=float), s[f"{base}_hi"].to_numpy(dtype=float)
            ax.errorbar(x, v, yerr=[v - lo, hi - v], fmt="o", capsize=3, color=colours[c], label=c)
    for ax, base, what in (
        (a1, "detection_rate", "detection rate"),
        (a2, "false_alarm_rate", "false-alarm rate (runs with >= 1 false alarm)"),
    ):
        ax.set_xticks(np.arange(len(scen)) + 0.4 - width / 2, scen, rotation=15, fontsize=8)
        ax.set_xlim(-0.5, len(scen) - 0.1)
        ax.set_ylabel(f"{what} [-]")
        ax.set_ylim(*_rate_limits(summary, base))
        ax.grid(alpha=0.3)
    _legend_outside(a2, 7)
    fig.suptitle(f"Rates with Wilson 95 % intervals ({n_runs} runs per scenario)")
    cols = [
        "scenario",
        "contender",
        "detection_rate",
        "detection_rate_lo",
        "detection_rate_hi",
        "false_alarm_rate",
        "false_alarm_rate_lo",
        "false_alarm_rate_hi",
    ]
    paths += _save(fig, summary[cols], out, "campaign_rates", svg)

    # 3. Delay against a sampled parameter: where does a detector struggle?
    fig, ax = plt.subplots(figsize=(8, 4))
    rows3 = (
        faulty[["scenario", "contender", param, "detection_delay_s"]] if param in faulty else pd.DataFrame()
    )
    label, scale = readable_parameter(param, faulty[param] if param in faulty else pd.Series(dtype=float))
    for c in contenders:
        d = faulty[faulty.contender == c]
        if param in d:
            ax.plot(d[param] * scale, d["detection_delay_s"], "o", ms=4, alpha=0.7, color=colours[c], label=c)
    ax.set_xlabel(label)
    ax.set_ylabel("detection delay [s]")
    ax.set_title(f"Detection delay vs sampled {label}\n{', '.join(scen_f) or 'no detections'}")
    ax.margins(0.05)
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    paths += _save(fig, rows3, out, f"campaign_delay_vs_{param}", svg)
    if param2 is not None:
        paths += _delay_map(ok, contenders, param, param2, out, svg)
    return paths


def _delay_map(ok: pd.DataFrame, contenders: list[str], p1: str, p2: str, out: Path, svg: bool) -> list[Path]:
    """Detection delay over two sampled parameters (e.g. the flight envelope)."""
    fault = ok[ok["fault_time_s"].notna()]
    l1, s1 = readable_parameter(p1, fault[p1])
    l2, s2 = readable_parameter(p2, fault[p2])
    fig, axes = plt.subplots(1, len(contenders), figsize=(4.2 * len(contenders) + 1.5, 4), squeeze=False)
    delays = pd.to_numeric(fault["detection_delay_s"], errors="coerce")
    vmax = float(np.nanmax(delays)) if delays.notna().any() else 1.0
    sc = None
    for ax, c in zip(axes[0], contenders, strict=True):
        d = fault[fault.contender == c]
        hit = d["detection_delay_s"].notna()
        x, y, c_delay = d.loc[hit, p1] * s1, d.loc[hit, p2] * s2, d.loc[hit, "detection_delay_s"]
        sc = ax.scatter(x, y, c=c_delay, cmap="viridis", vmin=0.0, vmax=vmax, s=22)
        ax.plot(
            d.loc[~hit, p1] * s1, d.loc[~hit, p2] * s2, "x", color=FALSE_ALARM_COLOUR, ms=6, label="missed"
        )
        ax.set_xlabel(l1)
        ax.set_ylabel(l2)
        ax.set_title(f"{c}: {int(hit.sum())}/{len(d)} detected", fontsize=9)
        ax.margins(0.05)
        ax.grid(alpha=0.3)
        if (~hit).any():
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.15))
    if sc is not None:
        fig.colorbar(sc, ax=axes[0].tolist(), label="detection delay [s]")
    fig.suptitle(f"Detection over {l1} and {l2} ({', '.join(dict.fromkeys(fault['scenario']))})")
    frame = fault[["scenario", "contender", "run", p1, p2, "detected", "detection_delay_s"]]
    return _save(fig, frame, out, f"campaign_delay_map_{p1}_{p2}", svg)


__all__ = ["plot_campaign", "plot_pareto", "plot_run", "plot_tradeoff", "run_detectors"]


def plot_tradeoff(
    tradeoff_csv: Path, out: Path, scenarios: list[str], runs: int, svg: bool = False
) -> list[Path]:
    """Trade-off curves: median detection delay and detection rate against the false-alarm rate."""
    curves = pd.read_csv(tradeoff_csv, dtype={"contender": str})
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    colours = contender_colours(list(dict.fromkeys(curves["contender"])))
    for name, g in curves.groupby("contender", sort=False):
        g = g.sort_values("false_alarm_rate")
        col = colours[name]
        a1.plot(g["false_alarm_rate"], g["delay_median_s"], "o-", ms=3, color=col, label=name)
        a2.plot(g["false_alarm_rate"], g["detection_rate"], "o-", ms=3, color=col, label=name)
    a1.set_ylabel("median detection delay [s]")
    a2.set_ylabel("detection rate [-]")
    for ax in (a1, a2):
        ax.set_xlabel("false-alarm rate (runs with >= 1 false alarm) [-]")
        ax.margins(0.05)
        ax.grid(alpha=0.3)
    _legend_outside(a2)
    fig.suptitle(f"Threshold trade-off on {', '.join(scenarios)} ({runs} runs per scenario)")
    return _save(fig, curves, out, "tradeoff", svg)


def plot_pareto(
    frame: pd.DataFrame, keys: list[str], out: Path, scenarios: list[str], runs: int, svg: bool = False
) -> list[Path]:
    """Sweep points in (false-alarm rate, median delay) with the Pareto front highlighted."""
    fig, ax = plt.subplots(figsize=(8, 5))
    far, delay = frame["false_alarm_rate"].to_numpy(float), frame["delay_median_s"].to_numpy(float)
    ax.plot(far[~frame["pareto"]], delay[~frame["pareto"]], "o", color="0.6", label="grid point")
    front = frame[frame["pareto"]].sort_values("false_alarm_rate")
    ax.plot(front["false_alarm_rate"], front["delay_median_s"], "o-", color="tab:red", label="Pareto front")
    for _, r in front.iterrows():
        ax.annotate(
            ",".join(f"{k}={r[k]}" for k in keys),
            (r["false_alarm_rate"], r["delay_median_s"]),
            fontsize=7,
            xytext=(4, 4),
            textcoords="offset points",
        )
    ax.set_xlabel("false-alarm rate (runs with >= 1 false alarm) [-]")
    ax.set_ylabel("median detection delay [s]")
    ax.set_title(f"Sweep over {', '.join(keys)}\n{', '.join(scenarios)}, {runs} runs per scenario and point")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, frame, out, "sweep_pareto", svg)
