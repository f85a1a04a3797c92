"""Figures (matplotlib, Agg backend): the paper's Figures 1-5 for one run, and campaign plots.

Every figure is written as PNG (and SVG on request) with the plotted series beside it as CSV,
so it can be redrawn elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..detect.sandbox import sandbox_for, trial_payload
from ..detector import DetectorOutput, NominalModel
from ..errors import InputError
from ..score.metrics import detection_time
from ..score.results import read_runs_frame
from ..sim.scenario import load_scenario
from ..sim.simulate import simulate
from ..sim.trial import Trial
from .campaign import Contender

COLOURS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


@dataclass
class RunOutputs:
    """One trial and the outputs of the contenders on it."""

    scenario_id: str
    run: int
    seed: int
    trial: Trial
    outputs: dict[str, DetectorOutput]
    params: dict[str, dict]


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
    return RunOutputs(sc.id, run, seed, trial, outputs, params)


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
        ax.axvline(t_f, color="k", ls="--", lw=1, label=f"fault ({t_f:g} s)")


def _finish(ax, r: RunOutputs, ylabel: str, what: str, fault: bool = True) -> None:
    """Fault marker, axis labels with units, a title naming scenario, run and contenders, legend."""
    if fault:
        _mark_fault(ax, r.trial.fault_time)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(_title(r, what))
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)


def _title(r: RunOutputs, what: str) -> str:
    tunings = ", ".join(r.outputs) if r.outputs else ""
    return f"{what}\n{r.scenario_id}, run {r.run} (seed {r.seed}); {tunings}"


def fig_rod_and_force(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """Paper Fig. 1: normalised rod position and aerodynamic force."""
    sc = load_scenario(r.scenario_id)
    t = r.trial.observations.t
    stroke = sc.plant.actuator.stroke_m
    stall = sc.plant.actuator.stall_force_n
    x1n = r.trial.truth.x[:, 0] / stroke
    fn = r.trial.truth.aero_force / stall
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, x1n, label="rod position x1 / stroke")
    ax.plot(t, fn, label="aerodynamic force / stall force Ap Ps")
    _mark_fault(ax, r.trial.fault_time)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normalised value [-]")
    ax.set_title(f"Rod position and aerodynamic force\n{r.scenario_id}, run {r.run} (seed {r.seed})")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    frame = pd.DataFrame({"t_s": t, "x1_over_stroke": x1n, "aero_force_over_stall": fn})
    return _save(fig, frame, out, "fig1_rod_and_force", svg)


def _estimators(r: RunOutputs) -> dict[str, DetectorOutput]:
    return {k: v for k, v in r.outputs.items() if v.estimate is not None}


def fig_x4_estimates(
    r: RunOutputs, out: Path, svg: bool = False, stem: str = "fig2_x4_estimates"
) -> list[Path]:
    """Paper Fig. 2/3: x4_hat of each filter, the fault, the +-epsilon band and each detection."""
    t = r.trial.observations.t
    t_f = r.trial.fault_time
    fig, ax = plt.subplots(figsize=(8, 4))
    frame = {"t_s": t, "x4_true": r.trial.truth.x[:, 3]}
    eps = 0.02
    for i, (name, o) in enumerate(_estimators(r).items()):
        col = COLOURS[i % len(COLOURS)]
        eps = float(r.params[name].get("epsilon", eps))
        ax.plot(t, o.estimate, color=col, lw=1.2, label=f"{name}: x4_hat")
        frame[f"{name}.x4_hat"] = o.estimate
        frame[f"{name}.alarm"] = o.alarm.astype(int)
        td = detection_time(t, o.alarm, t_f)
        if td is not None:
            ax.plot(
                [td],
                [o.estimate[np.searchsorted(t, td)]],
                "o",
                color=col,
                ms=7,
                mfc="none",
                label=f"{name}: detection at {td:.2f} s (+{td - t_f:.2f} s)",
            )
    ax.plot(t, r.trial.truth.x[:, 3], color="0.4", lw=1, ls=":", label="x4 true")
    ax.axhspan(-eps, eps, color="tab:red", alpha=0.15, label=f"fault band +-{eps:g}")
    _finish(ax, r, "connection parameter x4 [-]", "Estimate of the augmented state x4")
    return _save(fig, pd.DataFrame(frame), out, stem, svg)


def fig_error_zoom(
    r: RunOutputs, out: Path, svg: bool = False, before_s: float = 1.0, after_s: float = 4.0
) -> list[Path]:
    """Paper Fig. 4: x4 estimation error around the fault with +-3 sigma bands."""
    t = r.trial.observations.t
    t_f = r.trial.fault_time if r.trial.fault_time is not None else t[len(t) // 2]
    win = (t >= t_f - before_s) & (t <= t_f + after_s)
    fig, ax = plt.subplots(figsize=(8, 4))
    frame = {"t_s": t[win]}
    for i, (name, o) in enumerate(_estimators(r).items()):
        if o.variance is None:
            continue
        col = COLOURS[i % len(COLOURS)]
        err = (o.estimate - r.trial.truth.x[:, 3])[win]
        s3 = 3.0 * np.sqrt(np.maximum(o.variance[win], 0.0))
        ax.plot(t[win], err, color=col, label=f"{name}: x4_hat - x4")
        ax.fill_between(t[win], -s3, s3, color=col, alpha=0.15, label=f"{name}: +-3 sqrt(P44)")
        frame[f"{name}.error"], frame[f"{name}.three_sigma"] = err, s3
    _finish(ax, r, "x4 estimation error [-]", "Estimation error of x4 around the fault")
    return _save(fig, pd.DataFrame(frame), out, "fig4_error_zoom", svg)


def fig_theta(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """Paper Fig. 5: theta of each adaptive filter, and its innovation statistic against gamma."""
    adaptive = {k: v for k, v in r.outputs.items() if "theta" in v.traces}
    t = r.trial.observations.t
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    frame = {"t_s": t}
    for i, (name, o) in enumerate(adaptive.items()):
        col = COLOURS[i % len(COLOURS)]
        p = r.params[name]
        a1.plot(t, o.traces["theta"], color=col, label=f"{name}: theta")
        stat = o.traces["innovation_statistic"]
        # Zero before the window (or the baseline) has filled: not drawn on the log axis.
        a2.semilogy(
            t, np.where(stat > 0, stat, np.nan), color=col, lw=0.8, label=f"{name}: innovation statistic"
        )
        a2.axhline(p["gamma0"], color=col, ls=":", lw=1, label=f"{name}: gamma0 = {p['gamma0']:g}")
        a2.axhline(p["gamma1"], color=col, ls="--", lw=1, label=f"{name}: gamma1 = {p['gamma1']:g}")
        frame[f"{name}.theta"], frame[f"{name}.innovation_statistic"] = o.traces["theta"], stat
    for ax in (a1, a2):
        _mark_fault(ax, r.trial.fault_time)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    a1.set_ylabel("theta [-]")
    unit = (
        "ratio to baseline [-]"
        if adaptive and next(iter(r.params[n] for n in adaptive))["normalisation"] == "baseline"
        else "m^2 s"
    )
    a2.set_ylabel(f"innovation I [{unit}]")
    a2.set_xlabel("time [s]")
    a1.set_title(_title(r, "A-EKF adaptation: theta and the innovation statistic"))
    return _save(fig, pd.DataFrame(frame), out, "fig5_theta", svg)


def fig_residual_statistic(r: RunOutputs, out: Path, svg: bool = False) -> list[Path]:
    """The linear-residual baseline: its windowed statistic and threshold."""
    res = {k: v for k, v in r.outputs.items() if "statistic" in v.traces and "threshold" in r.params[k]}
    t = r.trial.observations.t
    fig, ax = plt.subplots(figsize=(8, 4))
    frame = {"t_s": t}
    for i, (name, o) in enumerate(res.items()):
        col = COLOURS[i % len(COLOURS)]
        ax.plot(t, o.traces["statistic"], color=col, lw=1, label=f"{name}: mean e^2/S over the window")
        ax.axhline(r.params[name]["threshold"], color=col, ls="--", label=f"{name}: threshold")
        frame[f"{name}.statistic"] = o.traces["statistic"]
        frame[f"{name}.alarm"] = o.alarm.astype(int)
    _finish(ax, r, "normalised residual energy [-]", "Linearised residual test")
    return _save(fig, pd.DataFrame(frame), out, "fig6_residual_statistic", svg)


def plot_run(
    scenario: str,
    run: int,
    seed: int,
    contenders: list[Contender],
    out: Path,
    svg: bool = False,
    with_aekf_q: bool = False,
) -> list[Path]:
    """All run figures; ``with_aekf_q`` adds Fig. 3 (the EKF run with the A-EKF's Q)."""
    r = run_detectors(scenario, run, seed, contenders)
    paths = fig_rod_and_force(r, out, svg)
    if _estimators(r):
        paths += fig_x4_estimates(r, out, svg)
        paths += fig_error_zoom(r, out, svg)
    if with_aekf_q:
        extra = run_detectors(scenario, run, seed, [Contender("ekf", "aekf-q")])
        r3 = RunOutputs(
            r.scenario_id,
            r.run,
            r.seed,
            r.trial,
            {**_estimators(r), **extra.outputs},
            {**r.params, **extra.params},
        )
        paths += fig_x4_estimates(r3, out, svg, stem="fig3_ekf_with_aekf_q")
    if any("theta" in o.traces for o in r.outputs.values()):
        paths += fig_theta(r, out, svg)
    if any("statistic" in o.traces and "threshold" in r.params[k] for k, o in r.outputs.items()):
        paths += fig_residual_statistic(r, out, svg)
    return paths


# --------------------------------------------------------------------------------------------


def plot_campaign(
    results_dir: Path, out: Path | None = None, param: str = "E_pa", svg: bool = False
) -> list[Path]:
    """Campaign figures from a results folder: delays, rates with intervals, delay vs a parameter."""
    results_dir = Path(results_dir)
    runs = read_runs_frame(results_dir / "runs.csv")
    summary = pd.read_csv(results_dir / "summary.csv", dtype={"scenario": str, "contender": str})
    out = Path(out) if out is not None else results_dir / "figures"
    ok = runs[runs["status"] == "ok"]
    contenders = list(dict.fromkeys(runs["contender"]))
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
                color=COLOURS[(i - 1) % len(COLOURS)],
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
            ax.errorbar(
                x, v, yerr=[v - lo, hi - v], fmt="o", capsize=3, color=COLOURS[j % len(COLOURS)], label=c
            )
    for ax, what in ((a1, "detection rate"), (a2, "false-alarm rate (runs with >= 1 false alarm)")):
        ax.set_xticks(np.arange(len(scen)) + 0.4 - width / 2, scen, rotation=15, fontsize=8)
        ax.set_ylabel(f"{what} [-]")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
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
    for j, c in enumerate(contenders):
        d = faulty[faulty.contender == c]
        if param in d:
            ax.plot(
                d[param],
                d["detection_delay_s"],
                "o",
                ms=4,
                alpha=0.7,
                color=COLOURS[j % len(COLOURS)],
                label=c,
            )
    ax.set_xlabel(param.replace("_", " "))
    ax.set_ylabel("detection delay [s]")
    ax.set_title(f"Detection delay vs sampled {param} ({', '.join(scen_f) or 'no detections'})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths += _save(fig, rows3, out, f"campaign_delay_vs_{param}", svg)
    return paths


__all__ = ["plot_campaign", "plot_pareto", "plot_run", "plot_tradeoff", "run_detectors"]


def plot_tradeoff(
    tradeoff_csv: Path, out: Path, scenarios: list[str], runs: int, svg: bool = False
) -> list[Path]:
    """Trade-off curves: median detection delay and detection rate against the false-alarm rate."""
    curves = pd.read_csv(tradeoff_csv, dtype={"contender": str})
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for j, (name, g) in enumerate(curves.groupby("contender", sort=False)):
        g = g.sort_values("false_alarm_rate")
        col = COLOURS[j % len(COLOURS)]
        a1.plot(g["false_alarm_rate"], g["delay_median_s"], "o-", ms=3, color=col, label=name)
        a2.plot(g["false_alarm_rate"], g["detection_rate"], "o-", ms=3, color=col, label=name)
    a1.set_ylabel("median detection delay [s]")
    a2.set_ylabel("detection rate [-]")
    for ax in (a1, a2):
        ax.set_xlabel("false-alarm rate (runs with >= 1 false alarm) [-]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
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
