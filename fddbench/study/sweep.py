"""Parameter sweeps: Cartesian grids of tuning values and their Pareto front."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pandas as pd

from ..detect.sandbox import DetectorRef, describe
from ..errors import InputError
from .campaign import Contender

_FORM = re.compile(r"^(linspace|logspace)\(([^,]+),([^,]+),([^,]+)\)$")


def parse_grid_item(item: str) -> tuple[str, list[str]]:
    """``key=v1,v2`` | ``key=linspace(a,b,n)`` | ``key=logspace(a,b,n)`` -> (key, values as text).

    ``logspace(a, b, n)`` follows numpy: ``n`` values from ``10**a`` to ``10**b``.
    """
    key, sep, spec = item.partition("=")
    key, spec = key.strip(), spec.replace(" ", "")
    if not sep or not key or not spec:
        raise InputError(
            "--grid", item, "expected KEY=VALUES", "k=1,2,3 or k=linspace(a,b,n) or k=logspace(a,b,n)"
        )
    m = _FORM.match(spec)
    if m:
        try:
            a, b, n = float(m.group(2)), float(m.group(3)), int(m.group(4))
        except ValueError:
            raise InputError("--grid", item, "linspace/logspace need numbers a, b and an integer n") from None
        if n < 1:
            raise InputError("--grid", item, "n must be >= 1")
        vals = np.linspace(a, b, n) if m.group(1) == "linspace" else np.logspace(a, b, n)
        return key, [repr(float(v)) for v in vals]
    values = [v for v in spec.split(",") if v]
    if not values:
        raise InputError("--grid", item, "no values")
    return key, values


#: Grid points a sweep may have unless ``max_points`` (``--max-grid``) says otherwise.
MAX_GRID_POINTS = 1000


def grid_contenders(
    detector: str, tuning: str | None, grid: list[str], max_points: int = MAX_GRID_POINTS
) -> tuple[list[Contender], list[str]]:
    """One contender per grid point, each validated against the tuning before anything runs.

    Raises
    ------
    InputError
        For a bad key or value, or more than ``max_points`` points (counted before any is built).
    """
    items = [parse_grid_item(g) for g in grid]
    keys = [k for k, _ in items]
    if len(set(keys)) != len(keys):
        raise InputError("--grid", ",".join(keys), "a key is given twice")
    size = math.prod(len(v) for _, v in items)
    if size > max_points:
        raise InputError(
            "--grid",
            " x ".join(str(len(v)) for _, v in items),
            f"{size} grid points",
            f"<= {max_points} (--max-grid)",
        )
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
