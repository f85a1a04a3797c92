"""Robustness studies: the same contenders over a grid of scenario keys, on the same seeds.

``fddbench sweep -d aekf -d ekf --scenario-grid sensor.position_noise_m=2e-5,4e-5,8e-5`` runs
every contender on every base scenario with each grid point's keys set
(:mod:`fddbench.sim.overrides`) and reports, per grid point and contender, the detection rate,
the median delay and the false-alarm-run rate with their intervals: how far a detector's figures
hold when the truth moves away from what its model assumes.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..defaults import DEFAULT_SEED
from ..errors import InputError
from ..sim.overrides import format_ref, split_ref
from ..sim.scenario import load_scenario
from .campaign import Contender, run_campaign
from .sweep import MAX_GRID_POINTS, parse_grid

#: The pooled aggregates a robustness table shows, each with its interval.
METRICS = (
    ("detection_rate", "detection [95 %]", ".2f"),
    ("delay_median_s", "delay median s [95 %]", ".2f"),
    ("false_alarm_rate", "FA runs [95 %]", ".2f"),
)


@dataclass
class Robustness:
    """What a scenario-grid sweep produced (also written to ``out``).

    Attributes
    ----------
    frame : DataFrame
        ``robustness.csv``: per grid point and contender, the grid values and the aggregates
        pooled over the base scenarios (``summary.csv``'s columns).
    keys : list of str
        The grid's scenario keys.
    text : str
        The table for the terminal.
    out : Path
        The folder written.
    figures : list of Path
        Each metric against the first key's value, a line per contender (with ``plot``).
    """

    frame: pd.DataFrame
    keys: list[str]
    text: str
    out: Path
    figures: list[Path] = field(default_factory=list)


def grid_scenarios(
    scenarios: Sequence[str], grid: list[str], max_points: int = MAX_GRID_POINTS
) -> tuple[list[tuple[tuple[str, str], ...]], dict[tuple, list[str]]]:
    """The grid points and, for each, the scenario references with its keys set, validated.

    Raises
    ------
    InputError
        For a malformed item, a key given twice, too many points, or a key or value the scenario
        files refuse (one line naming it, before anything runs).
    """
    items = parse_grid(grid, "--scenario-grid", max_points)
    keys = [k for k, _ in items]
    points = [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*[v for _, v in items])]
    refs: dict[tuple, list[str]] = {}
    for point in points:
        refs[point] = []
        for s in scenarios:
            base, already = split_ref(s)
            clash = {k for k, _ in already} & set(keys)
            if clash:
                raise InputError("--scenario-grid", ",".join(sorted(clash)), f"also set in --scenario {s}")
            ref = format_ref(base, already + point)
            load_scenario(ref)  # every key and value checked as in a file
            refs[point].append(ref)
    return points, refs


def run_scenario_grid(
    contenders: Sequence[str | Contender],
    grid: list[str],
    scenarios: Sequence[str],
    *,
    out: str | Path,
    runs: int = 20,
    seed: int = DEFAULT_SEED,
    jobs: int | None = None,
    force: bool = False,
    max_grid: int = MAX_GRID_POINTS,
    plot: bool = False,
    progress: Callable[[int, int], None] | None = None,
    command_line: str | None = None,
) -> Robustness:
    """Run ``contenders`` on every grid point of scenario keys, on the same seeds.

    Parameters
    ----------
    contenders : sequence of str or Contender
        ``DETECTOR[=TUNING][,KEY=VALUE...]`` or :class:`Contender` objects.
    grid : list of str
        ``KEY=v1,v2`` | ``KEY=linspace(a,b,n)`` | ``KEY=logspace(a,b,n)`` items over dotted
        scenario keys (``sensor.position_noise_m``, ``flight.altitude_m``, ...).
    scenarios : sequence of str
        The base scenarios; the aggregates of a grid point pool them.
    out : path
        Output folder (the campaign's files, ``robustness.csv``, ``figures/``).
    runs, seed, jobs, force, progress, command_line
        As :func:`~fddbench.run_campaign` (``runs`` per base scenario and grid point).
    max_grid : int
        Largest number of grid points allowed.
    plot : bool
        Write each metric against the first key's value.

    Returns
    -------
    Robustness
    """
    from ..score.summary import summarise_group

    parsed = [c if isinstance(c, Contender) else Contender.parse(c) for c in contenders]
    points, refs = grid_scenarios(scenarios, grid, max_grid)
    keys = [k for k, _ in points[0]]
    all_refs = [r for p in points for r in refs[p]]
    res = run_campaign(parsed, all_refs, runs=runs, seed=seed, jobs=jobs, out=out, force=force,
                       progress=progress, command_line=command_line)  # fmt: skip
    ids = {ref: load_scenario(ref).id for ref in all_refs}
    rows = []
    for point in points:
        sids = [ids[r] for r in refs[point]]
        for c in parsed:
            g = res.runs[(res.runs["contender"] == c.name) & res.runs["scenario"].isin(sids)]
            rows.append({**dict(point), **summarise_group(g), "scenario": ", ".join(scenarios)})
    frame = pd.DataFrame(rows)
    out = Path(out)
    frame.to_csv(out / "robustness.csv", index=False)
    figures: list[Path] = []
    if plot:
        figures = plot_robustness(frame, keys, out / "figures", list(scenarios), runs)
    return Robustness(frame, keys, robustness_text(frame, keys), out, figures)


def robustness_text(frame: pd.DataFrame, keys: list[str]) -> str:
    """The grid, a row per point and contender, each metric with its interval."""
    from .terminal import render_table

    head = [*keys, "contender", "runs", *(label for _, label, _ in METRICS)]
    body = []
    for r in frame.to_dict("records"):
        cells = [str(r[k]) for k in keys] + [str(r["contender"]), _runs(r)]
        for name, _, spec in METRICS:
            v, lo, hi = r.get(name), r.get(f"{name}_lo"), r.get(f"{name}_hi")
            cells.append("-" if pd.isna(v) else f"{v:{spec}} [{lo:{spec}}, {hi:{spec}}]")
        body.append(cells)
    caption = (
        "per grid point and contender, pooled over the base scenarios; rates: Wilson 95 %; "
        "delay: bootstrap 95 % over detected runs; every run counts (a failure is a miss and "
        "a false-alarm run)"
    )
    return render_table(head, body, caption, right=tuple(range(len(keys) + 1, len(head))))


def _runs(r: dict) -> str:
    failed = int(r.get("failed_runs") or 0)
    return f"{int(r['runs'])}" + (f" ({failed} failed)" if failed else "")


def plot_robustness(
    frame: pd.DataFrame, keys: list[str], out: Path, scenarios: list[str], runs: int
) -> list[Path]:
    """Each metric against the first key's value (log axis for positive values spanning > 10x),
    one line per contender (and per value of the other keys), with its interval as a band."""
    import matplotlib.pyplot as plt
    import numpy as np

    from .plots.common import contender_colours, save

    x_key, others = keys[0], keys[1:]
    x = pd.to_numeric(frame[x_key], errors="coerce")
    if x.isna().any():
        raise InputError("--scenario-grid", x_key, "the figure needs numeric values of the first key")
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 3.8), sharex=True)
    names = list(dict.fromkeys(frame["contender"]))
    colours = contender_colours(names)
    groups = (
        frame.groupby(["contender", *others], sort=False)
        if others
        else frame.groupby("contender", sort=False)
    )
    for key, g in groups:
        name = key[0] if isinstance(key, tuple) else key
        label = name + (
            ""
            if not others
            else " (" + ", ".join(f"{k}={v}" for k, v in zip(others, key[1:], strict=True)) + ")"
        )
        gx = pd.to_numeric(g[x_key]).to_numpy(float)
        order = np.argsort(gx)
        for ax, (metric, title, _) in zip(axes, METRICS, strict=True):
            v = pd.to_numeric(g[metric], errors="coerce").to_numpy(float)[order]
            lo = pd.to_numeric(g[f"{metric}_lo"], errors="coerce").to_numpy(float)[order]
            hi = pd.to_numeric(g[f"{metric}_hi"], errors="coerce").to_numpy(float)[order]
            ax.plot(gx[order], v, "o-", color=colours[name], label=label)
            ax.fill_between(gx[order], lo, hi, color=colours[name], alpha=0.15, linewidth=0)
            ax.set_title(title.replace(" [95 %]", ""), fontsize=10)
    positive = x[x > 0]
    for ax in axes:
        if len(positive) == len(x) and positive.max() > 10 * positive.min():
            ax.set_xscale("log")
        ax.set_xlabel(x_key)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[2].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"{', '.join(scenarios)}: {runs} runs per scenario and grid point (bands: 95 % intervals)",
        fontsize=10,
    )
    fig.tight_layout()
    return save(fig, frame, out, "robustness", svg=False)
