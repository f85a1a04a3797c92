"""Parameter sweeps: Cartesian grids of tuning values and their Pareto front."""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..defaults import DEFAULT_SEED
from ..detect.sandbox import DetectorRef, describe
from ..errors import InputError
from .campaign import Contender

_FORM = re.compile(r"^(linspace|logspace)\(([^,]+),([^,]+),([^,]+)\)$")


def parse_grid_item(
    item: str, option: str = "--grid", max_points: int | None = None
) -> tuple[str, list[str]]:
    """``key=v1,v2`` | ``key=linspace(a,b,n)`` | ``key=logspace(a,b,n)`` -> (key, values as text).

    ``logspace(a, b, n)`` follows numpy: ``n`` values from ``10**a`` to ``10**b``. ``option``
    names the command-line option in error messages.
    """
    key, sep, spec = item.partition("=")
    key, spec = key.strip(), spec.replace(" ", "")
    if not sep or not key or not spec:
        raise InputError(
            option, item, "expected KEY=VALUES", "k=1,2,3 or k=linspace(a,b,n) or k=logspace(a,b,n)"
        )
    m = _FORM.match(spec)
    if m:
        try:
            a, b, n = float(m.group(2)), float(m.group(3)), int(m.group(4))
        except ValueError:
            raise InputError(option, item, "linspace/logspace need numbers a, b and an integer n") from None
        if n < 1:
            raise InputError(option, item, "n must be >= 1")
        if max_points is not None and n > max_points:  # refused before a value is made
            raise InputError(option, item, f"{n} grid points", f"<= {max_points} (--max-grid)")
        if not (math.isfinite(a) and math.isfinite(b)):
            raise InputError(option, item, "linspace/logspace need finite numbers a and b")
        vals = np.linspace(a, b, n) if m.group(1) == "linspace" else np.logspace(a, b, n)
        return key, [repr(float(v)) for v in vals]
    values = spec.split(",")
    if not any(values):
        raise InputError(option, item, "no values")
    if not all(values):
        raise InputError(option, item, "an empty value (two commas in a row, or a trailing comma)", "k=1,2,3")
    return key, values


#: Grid points a sweep may have unless ``max_points`` (``--max-grid``) says otherwise.
MAX_GRID_POINTS = 1000


def parse_grid(grid: list[str], option: str, max_points: int) -> list[tuple[str, list[str]]]:
    """The items of a grid option, each :func:`parse_grid_item`, checked as a whole.

    Raises
    ------
    InputError
        For a bad item, a key given twice, or more than ``max_points`` points (counted before
        any is built).
    """
    items = [parse_grid_item(g, option, max_points) for g in grid]
    keys = [k for k, _ in items]
    if len(set(keys)) != len(keys):
        raise InputError(option, ",".join(keys), "a key is given twice")
    size = math.prod(len(v) for _, v in items)
    if size > max_points:
        raise InputError(
            option,
            " x ".join(str(len(v)) for _, v in items),
            f"{size} grid points",
            f"<= {max_points} (--max-grid)",
        )
    return items


def grid_contenders(
    detector: str, tuning: str | None, grid: list[str], max_points: int = MAX_GRID_POINTS
) -> tuple[list[Contender], list[str]]:
    """One contender per grid point, each validated against the tuning before anything runs.

    Raises
    ------
    InputError
        For a bad key or value, or more than ``max_points`` points (counted before any is built).
    """
    items = parse_grid(grid, "--grid", max_points)
    keys = [k for k, _ in items]
    # Each value alone, against the tuning, in the detector's sandbox: one line for a bad one.
    for key, values in items:
        for v in values:
            describe(DetectorRef(detector, tuning, ((key, v),), "--grid"))
    contenders = []
    for combo in itertools.product(*[v for _, v in items]):
        overrides = tuple(zip(keys, combo, strict=True))
        label = (
            f"{detector}"
            + (f"={tuning}" if tuning else "")
            + "["
            + ",".join(f"{k}={v}" for k, v in overrides)
            + "]"
        )
        contenders.append(Contender(detector, tuning, overrides, label))
    return contenders, keys


def pareto_mask(delay: np.ndarray, far: np.ndarray) -> np.ndarray:
    """Points not dominated in (median delay, false-alarm rate), both to minimise.

    A point without detections has an infinite delay; NaN false-alarm rates count as worst.
    """
    d = np.where(np.isnan(delay), math.inf, delay)
    f = np.where(np.isnan(far), math.inf, far)
    keep = np.ones(len(d), dtype=bool)
    for i in range(len(d)):
        dominated = (d <= d[i]) & (f <= f[i]) & ((d < d[i]) | (f < f[i]))
        keep[i] = not dominated.any()
    return keep


def sweep_frame(summary_overall: pd.DataFrame, contenders: list[Contender], keys: list[str]) -> pd.DataFrame:
    """``sweep.csv`` rows: grid values, pooled aggregates and the Pareto flag."""
    rows = []
    for c in contenders:
        s = summary_overall[summary_overall["contender"] == c.name].iloc[0].to_dict()
        rows.append({**{k: v for k, v in c.overrides}, **s})
    frame = pd.DataFrame(rows)
    frame["pareto"] = pareto_mask(
        frame["delay_median_s"].to_numpy(float), frame["false_alarm_rate"].to_numpy(float)
    )
    first = [*keys, "pareto", "contender"]
    return frame[first + [c for c in frame.columns if c not in first]]


@dataclass
class Sweep:
    """What a sweep produced (also written to ``out``).

    Attributes
    ----------
    frame : DataFrame
        ``sweep.csv``: one row per grid point, its values, pooled aggregates and Pareto flag.
    keys : list of str
        The grid's keys.
    text : str
        The grid as a terminal table, with its Pareto count.
    out : Path
        The folder written.
    figures : list of Path
        The Pareto-front figure (with ``plot``).
    """

    frame: pd.DataFrame
    keys: list[str]
    text: str
    out: Path
    figures: list[Path] = field(default_factory=list)


def run_sweep(
    detector: str,
    grid: list[str],
    scenarios: Sequence[str],
    *,
    out: str | Path,
    tuning: str | None = None,
    runs: int = 20,
    seed: int = DEFAULT_SEED,
    jobs: int | None = None,
    force: bool = False,
    max_grid: int = MAX_GRID_POINTS,
    plot: bool = False,
    progress: Callable[[int, int], None] | None = None,
    command_line: str | None = None,
) -> Sweep:
    """Run every point of a tuning grid on the same seeds and mark the Pareto front.

    Parameters
    ----------
    detector : str
        Detector id or ``path/file.py:Class``.
    grid : list of str
        ``KEY=v1,v2`` | ``KEY=linspace(a,b,n)`` | ``KEY=logspace(a,b,n)`` items.
    scenarios : sequence of str
        Scenario ids or TOML paths.
    out : path
        Output folder (the campaign's files and ``sweep.csv``).
    tuning : str, optional
        Base tuning name or path.
    runs, seed, jobs, force, progress, command_line
        As :func:`~fddbench.run_campaign`.
    max_grid : int
        Largest number of grid points allowed.
    plot : bool
        Write the Pareto-front figure.

    Returns
    -------
    Sweep
    """
    from ..score.summary import summarise_overall
    from .campaign import run_campaign

    contenders, keys = grid_contenders(detector, tuning, grid, max_grid)
    res = run_campaign(
        contenders,
        scenarios,
        runs=runs,
        seed=seed,
        jobs=jobs,
        out=out,
        force=force,
        progress=progress,
        command_line=command_line,
    )
    out = Path(out)
    frame = sweep_frame(summarise_overall(res.runs, [c.name for c in contenders]), contenders, keys)
    frame.to_csv(out / "sweep.csv", index=False)
    figures: list[Path] = []
    if plot:
        from .plots import plot_pareto

        figures = plot_pareto(frame, keys, out / "figures", list(scenarios), runs)
    return Sweep(frame, keys, _sweep_text(frame, keys), out, figures)


def _sweep_text(frame: pd.DataFrame, keys: list[str]) -> str:
    """The grid with its rates, intervals and median delay, and the Pareto count."""
    shown = frame[[*keys, "pareto"]].copy()
    for name, label in (("detection_rate", "detection [95 %]"), ("false_alarm_rate", "FA runs [95 %]")):
        shown[label] = [
            f"{v:.2f} [{lo:.2f}, {hi:.2f}]" if pd.notna(v) else "-"
            for v, lo, hi in zip(frame[name], frame[f"{name}_lo"], frame[f"{name}_hi"], strict=True)
        ]
    shown["delay median s"] = [f"{v:.3g}" if pd.notna(v) else "-" for v in frame["delay_median_s"]]
    shown["failed"] = [f"{int(f)}/{int(n)}" for f, n in zip(frame["failed_runs"], frame["runs"], strict=True)]
    count = (
        f"{int(frame['pareto'].sum())} Pareto-optimal of {len(frame)} points (delay median, false-alarm rate)"
    )
    return shown.to_string(index=False) + "\n" + count
