"""Campaign figures: delay distributions, rates with intervals, delay against a sampled
parameter, trade-off curves and a sweep's Pareto front."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ...score.results import read_manifest, read_runs_frame, verify_runs
from .common import FALSE_ALARM_COLOUR, contender_colours, legend_outside, save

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
    if (results_dir / "manifest.json").exists():  # a folder of fddbench's: its rows as written
        verify_runs(results_dir, read_manifest(results_dir))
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
    paths += save(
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
    legend_outside(a2, 7)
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
    paths += save(fig, summary[cols], out, "campaign_rates", svg)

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
    legend_outside(ax)
    paths += save(fig, rows3, out, f"campaign_delay_vs_{param}", svg)
    if param2 is not None:
        paths += _delay_map(ok, contenders, param, param2, out, svg)
    if (results_dir / "confusion.csv").exists():
        paths += _confusion(pd.read_csv(results_dir / "confusion.csv", dtype=str), out, svg)
    return paths


def _confusion(conf: pd.DataFrame, out: Path, svg: bool) -> list[Path]:
    """The isolating contenders' confusion matrices: true kind (rows) against the kind named
    (columns), counts of detected fault runs; the diagonal is right."""
    conf = conf.assign(runs=pd.to_numeric(conf["runs"]))
    names = list(dict.fromkeys(conf["contender"]))
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names) + 1, 4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        g = conf[conf["contender"] == name]
        kinds = sorted(set(g["true_kind"]) | set(g["isolated_kind"]))
        m = np.zeros((len(kinds), len(kinds)))
        for r in g.itertuples():
            m[kinds.index(r.true_kind), kinds.index(r.isolated_kind)] += r.runs
        ax.imshow(m, cmap="Greens")
        for i in range(len(kinds)):
            for j in range(len(kinds)):
                if m[i, j]:
                    ink = "white" if m[i, j] > 0.5 * m.max() else "black"
                    ax.text(j, i, f"{m[i, j]:.0f}", ha="center", va="center", fontsize=9, color=ink)
        ax.set_xticks(range(len(kinds)), kinds, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(kinds)), kinds, fontsize=8)
        ax.set_xlabel("kind named")
        ax.set_ylabel("true kind")
        ax.set_title(name, fontsize=10)
    fig.suptitle("Isolation: detected fault runs by true and named kind")
    fig.tight_layout()
    return save(fig, conf, out, "campaign_confusion", svg)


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
    return save(fig, frame, out, f"campaign_delay_map_{p1}_{p2}", svg)


def plot_tradeoff(
    tradeoff_csv: Path,
    out: Path,
    scenarios: list[str],
    runs: int,
    svg: bool = False,
    chosen: dict[str, float] | None = None,
    budget: float | None = None,
) -> list[Path]:
    """Trade-off curves: median detection delay and detection rate against the false-alarm rate.

    ``chosen``: each contender's calibrated threshold, drawn as its operating point (a star)
    on both curves, at the point of the curve with the nearest threshold; ``budget``: the
    false-alarm budget it was chosen for (a vertical line).
    """
    curves = pd.read_csv(tradeoff_csv, dtype={"contender": str})
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    colours = contender_colours(list(dict.fromkeys(curves["contender"])))
    for name, g in curves.groupby("contender", sort=False):
        g = g.sort_values("false_alarm_rate")
        col = colours[name]
        a1.plot(g["false_alarm_rate"], g["delay_median_s"], "o-", ms=3, color=col, label=name)
        a2.plot(g["false_alarm_rate"], g["detection_rate"], "o-", ms=3, color=col, label=name)
        threshold = (chosen or {}).get(name)
        if threshold is not None and len(g):
            at = g.iloc[int((g["threshold"] - threshold).abs().to_numpy().argmin())]
            label = f"{name}: calibrated threshold {threshold:.4g}"
            a1.plot([at["false_alarm_rate"]], [at["delay_median_s"]], "*", ms=14, color=col, mec="k")
            a2.plot(
                [at["false_alarm_rate"]], [at["detection_rate"]], "*", ms=14, color=col, mec="k", label=label
            )
    if budget is not None:
        for ax in (a1, a2):
            ax.axvline(budget, color="0.4", ls=":", lw=1, label=f"budget {budget:g}" if ax is a2 else None)
    a1.set_ylabel("median detection delay [s]")
    a2.set_ylabel("detection rate [-]")
    for ax in (a1, a2):
        ax.set_xlabel("false-alarm rate (runs with >= 1 false alarm) [-]")
        ax.margins(0.05)
        ax.grid(alpha=0.3)
    legend_outside(a2)
    fig.suptitle(f"Threshold trade-off on {', '.join(scenarios)} ({runs} runs per scenario)")
    return save(fig, curves, out, "tradeoff", svg)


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
    return save(fig, frame, out, "sweep_pareto", svg)
