"""``fddbench report``: one self-contained page for a results folder (run, compare, sweep, replay).

The page shows what the folder holds, read from its files only: the summary with intervals,
the figures (inline SVG), the comparison or sweep tables where there are any, the manifest in
readable form, and every failed run with its message.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from .._version import __version__
from ..errors import InputError
from . import svg
from .html import Cell, definition_list, esc, num_cell, page, table

GENERATOR = f"fddbench report {__version__}"


def _check_folder(folder: Path) -> None:
    """One line for what is not a results folder (no ``manifest.json`` and ``summary.csv``)."""
    if not folder.is_dir():
        raise InputError(
            str(folder), "", "not a folder", "a results folder written by run, compare, sweep or replay"
        )
    if not (folder / "manifest.json").exists() or not (folder / "summary.csv").exists():
        raise InputError(
            str(folder),
            "",
            "not a results folder (no manifest.json and summary.csv)",
            "a folder written by fddbench run, compare, sweep or replay",
        )


def folder_kind(folder: Path, manifest: dict[str, Any] | None = None) -> str:
    """What made ``folder``: ``compare``, ``sweep``, ``replay`` or ``run`` (``manifest``: its
    ``manifest.json`` when the caller has read it already).

    Raises
    ------
    InputError
        When it is not a results folder (no ``manifest.json`` and ``summary.csv``).
    """
    _check_folder(folder)
    if (folder / "compare.csv").exists():
        return "compare"
    if (folder / "sweep.csv").exists():
        return "sweep"
    manifest = _manifest(folder) if manifest is None else manifest
    return "replay" if "recordings" in manifest else "run"


def _manifest(folder: Path) -> dict[str, Any]:
    from ..score.results import read_manifest

    return read_manifest(folder)


def _iv(r: pd.Series, base: str, fmt: str = ".3f") -> Cell:
    v = r.get(base)
    lo, hi = r.get(base + "_lo"), r.get(base + "_hi")
    if v is None or pd.isna(v):
        return Cell("-", math.nan)
    text = format(float(v), fmt)
    if lo is not None and hi is not None and not pd.isna(lo) and not pd.isna(hi):
        text += f" [{float(lo):{fmt}}, {float(hi):{fmt}}]"
    return Cell(text, float(v))


def _summary_section(summary: pd.DataFrame) -> str:
    head = [
        "scenario",
        "contender",
        "runs",
        "failed",
        "detection [95 %]",
        "FA runs [95 %]",
        "FA episodes/h [95 %]",
        "delay median s [95 %]",
        "delay p95 s",
        "x4 RMSE after",
        "s per sample",
    ]
    rows = []
    for _, r in summary.iterrows():
        rows.append(
            [
                Cell(str(r["scenario"]), left=True),
                Cell(str(r["contender"]), left=True),
                num_cell(r["runs"], "d" if float(r["runs"]).is_integer() else "g", str(int(r["runs"]))),
                num_cell(r.get("failed_runs"), ".0f"),
                _iv(r, "detection_rate"),
                _iv(r, "false_alarm_rate"),
                _iv(r, "false_alarms_per_hour", ".1f"),
                _iv(r, "delay_median_s", ".2f"),
                num_cell(r.get("delay_p95_s"), ".2f"),
                num_cell(r.get("rmse_post_fault_mean"), ".4f"),
                num_cell(r.get("detector_s_per_sample_mean"), ".2e"),
            ]
        )
    return (
        "<h2 id='summary'>Summary</h2><p class='note'>One row per scenario and contender. Rates with "
        "their Wilson 95 % interval; false-alarm episodes per pre-fault flight hour; delays over "
        "detected runs, bootstrap 95 %. Click a header to sort.</p>"
        + table(head, rows, sortable=True, ident="summary-table")
    )


def _interval_figure(frame: pd.DataFrame, base: str, title: str, axis: str, upper: float = 1.0) -> str:
    """One row per (scenario, contender) of ``frame``: ``base`` with its ``_lo`` / ``_hi``."""
    labels = [
        f"{s.removeprefix('addsafe-')} / {c}"
        for s, c in zip(frame["scenario"], frame["contender"], strict=True)
    ]
    value, lo, hi = (list(frame[base + suffix]) for suffix in ("", "_lo", "_hi"))
    return svg.interval_chart(labels, value, lo, hi, title, axis, upper=upper)


def _rate_figures(summary: pd.DataFrame) -> str:
    figs = []
    faults = summary[summary["fault_runs"].fillna(0) > 0] if "fault_runs" in summary else summary
    if len(faults):
        figs.append(_interval_figure(faults, "detection_rate", "Detection rate", "share of fault runs"))
    figs.append(_interval_figure(summary, "false_alarm_rate", "False-alarm runs", "share of runs"))
    delays = summary.dropna(subset=["delay_median_s"]) if "delay_median_s" in summary else summary.iloc[:0]
    if len(delays):
        top = float(pd.concat([delays["delay_median_s_hi"], delays["delay_median_s"]]).max())
        figs.append(
            _interval_figure(delays, "delay_median_s", "Median detection delay", "s", upper=max(top, 1e-3))
        )
    return (
        "<h2 id='figures'>Figures</h2><div class='figs'>"
        + "".join(f"<div class='fig'>{f}</div>" for f in figs)
        + "</div>"
    )


def _compare_section(folder: Path, manifest: dict[str, Any]) -> str:
    comp = pd.read_csv(folder / "compare.csv")
    head = [
        "scenario",
        "contender",
        "baseline",
        "metric",
        "contender",
        "baseline",
        "difference [95 %]",
        "p",
        "pairs",
        "failed (contender / baseline)",
        "verdict",
    ]
    rows = []
    for _, r in comp.iterrows():
        diff = num_cell(r["difference"], ".3g")
        if not pd.isna(r.get("ci_lo")) and not pd.isna(r.get("ci_hi")):
            diff = Cell(f"{diff.text} [{r['ci_lo']:.3g}, {r['ci_hi']:.3g}]", diff.value)
        rows.append(
            [
                Cell(str(r["scenario"]), left=True),
                Cell(str(r["contender"]), left=True),
                Cell(str(r["baseline"]), left=True),
                Cell(str(r["metric"]), left=True),
                num_cell(r["contender_value"], ".3g"),
                num_cell(r["baseline_value"], ".3g"),
                diff,
                num_cell(r.get("p_value"), ".3g"),
                num_cell(r.get("pairs"), ".0f"),
                Cell(f"{r.get('contender_failed', 0):.0f} / {r.get('baseline_failed', 0):.0f}"),
                Cell(str(r["verdict"]), left=True),
            ]
        )
    out = (
        "<h2 id='comparison'>Paired comparison</h2><p class='note'>Each contender against the "
        "baseline on the same runs (pairs: runs where both have a value; failed: runs that "
        "failed, counted against the contender that failed).</p>"
        + table(head, rows, sortable=True, ident="compare-table")
    )
    if (folder / "tradeoff.csv").exists():
        out += _tradeoff(folder, manifest)
    return out


def _tradeoff(folder: Path, manifest: dict[str, Any]) -> str:
    curves = pd.read_csv(folder / "tradeoff.csv")
    chosen = (manifest.get("calibration") or {}).get("contenders", {})
    series, marks = [], []
    for name, g in curves.groupby("contender", sort=False):
        g = g.sort_values("false_alarm_rate")
        series.append((str(name), list(g["false_alarm_rate"]), list(g["detection_rate"])))
        threshold = (chosen.get(name) or {}).get("threshold")
        if threshold is not None and len(g):
            at = g.iloc[(g["threshold"] - float(threshold)).abs().argmin()]
            marks.append(
                (
                    f"{name}: calibrated threshold {float(threshold):.4g}",
                    float(at["false_alarm_rate"]),
                    float(at["detection_rate"]),
                )
            )
    budget = (manifest.get("calibration") or {}).get("false_alarm_budget")
    chart = svg.line_chart(
        series,
        "Trade-off on the calibration runs",
        "false-alarm run rate",
        "detection rate",
        marks=marks,
        width=520,
        height=320,
    )
    note = (
        f" The diamonds are the operating points chosen for budget {budget:g}." if budget is not None else ""
    )
    return (
        "<h3>Trade-off curves</h3><p class='note'>Detection against false-alarm rate as the "
        f"threshold moves.{note}</p><div class='fig'>{chart}</div>"
    )


def _sweep_section(folder: Path) -> str:
    frame = pd.read_csv(folder / "sweep.csv")
    known = set(pd.read_csv(folder / "summary.csv", nrows=0).columns) | {"pareto", "point"}
    keys = [c for c in frame.columns if c not in known]
    out = ["<h2 id='sweep'>Sweep</h2>"]
    if not keys:
        return out[0] + "<p>No grid keys in sweep.csv.</p>"
    key = keys[0]
    scope = frame[frame["scenario"] == "overall"] if (frame["scenario"] == "overall").any() else frame
    charts = []
    for metric, label in (
        ("detection_rate", "detection rate"),
        ("false_alarm_rate", "false-alarm run rate"),
        ("delay_median_s", "median delay, s"),
    ):
        if metric not in scope:
            continue
        series = []
        for name, g in scope.groupby("scenario" if scope is frame else "detector", sort=False):
            g = g.sort_values(key)
            series.append((str(name), list(g[key].astype(float)), list(g[metric].astype(float))))
        rng = (0.0, 1.0) if metric.endswith("rate") else None
        charts.append(svg.line_chart(series, f"{label} against {key}", key, label, y_range=rng))
    out.append(
        f"<p class='note'>{len(frame[key].unique())} grid points of <code>{esc(key)}</code>; runs per point "
        "in the table's runs column.</p><div class='figs'>"
        + "".join(f"<div class='fig'>{c}</div>" for c in charts)
        + "</div>"
    )
    head = [*keys, "scenario", "contender", "runs", "detection", "FA runs", "delay median s", "Pareto"]
    rows = []
    for _, r in frame.iterrows():
        rows.append(
            [
                *(num_cell(r[k], "g") for k in keys),
                Cell(str(r["scenario"]), left=True),
                Cell(str(r["contender"]), left=True),
                num_cell(r["runs"], ".0f"),
                _iv(r, "detection_rate"),
                _iv(r, "false_alarm_rate"),
                _iv(r, "delay_median_s", ".2f"),
                Cell(str(r.get("pareto", "")), left=True),
            ]
        )
    out.append(table(head, rows, sortable=True, ident="sweep-table"))
    return "".join(out)


def _manifest_section(m: dict[str, Any]) -> str:
    sandbox = m.get("sandbox") or {}
    items = [
        ("command", str(m.get("command_line", "-"))),
        (
            "started / finished (UTC)",
            f"{m.get('created_utc', '-')} / {m.get('finished_utc', 'not finished')}",
        ),
        ("complete", "yes" if m.get("complete") else "no: continue with --resume"),
        ("rows (failed)", f"{m.get('rows', '-')} ({m.get('failed_rows', '-')})"),
        ("seed", f"{m.get('seed', '-')} ({m.get('seed_derivation', '')})"),
        ("runs", f"{m.get('runs', '-')} per scenario, from run {m.get('first_run', 0)}"),
        ("time limit per run", f"{m.get('time_limit_s', '-')} s"),
        ("sandbox", str(sandbox.get("isolation", "-"))),
        ("git commit", str(m.get("git_commit") or "-")),
        ("versions", ", ".join(f"{k} {v}" for k, v in (m.get("versions") or {}).items())),
    ]
    scen = [
        [
            Cell(str(s.get("id", "")), left=True),
            Cell(str(s.get("source", "")), left=True),
            Cell(str(s.get("sha256", ""))[:16], left=True),
        ]
        for s in m.get("scenarios", [])
    ]
    cont = []
    for c in m.get("contenders", []):
        params = json.dumps(c.get("params", {}), sort_keys=True)
        code = c.get("code") or {}
        cont.append(
            [
                Cell(str(c.get("label", "")), left=True),
                Cell(str(c.get("detector", "")), left=True),
                Cell(str(c.get("tuning", "")), left=True),
                Cell(params, left=True),
                Cell(f"{code.get('class', '')} {str(code.get('sha256', ''))[:12]}", left=True),
            ]
        )
    return (
        "<h2 id='manifest'>What ran</h2>"
        + definition_list(items)
        + "<h3>Scenarios</h3>"
        + table(["scenario", "source", "sha256"], scen)
        + "<h3>Contenders</h3>"
        + table(["contender", "detector", "tuning", "parameters", "code"], cont)
    )


def _failures_section(folder: Path) -> str:
    from ..score.results import read_runs_frame

    if not (folder / "runs.csv").exists():
        return ""
    runs = read_runs_frame(folder / "runs.csv")
    bad = runs[runs["status"].astype(str) != "ok"]
    if bad.empty:
        return "<h2 id='failures'>Failures</h2><p>No failed run.</p>"
    rows = [
        [
            Cell(str(r["scenario"]), left=True),
            Cell(str(r["contender"]), left=True),
            num_cell(r["run"], ".0f"),
            Cell(str(r["status"]), left=True),
            Cell(str(r.get("message", "") or ""), left=True),
        ]
        for _, r in bad.iterrows()
    ]
    return (
        f"<h2 id='failures'>Failures</h2><p class='bad'>{len(bad)} of {len(runs)} runs did not end ok; "
        "each counts as a miss and a false-alarm run.</p>"
        + table(
            ["scenario", "contender", "run", "status", "message"], rows, sortable=True, ident="failures-table"
        )
    )


def render_report(folder: Path) -> str:
    """The report page of results folder ``folder`` (see the module)."""
    from ..score.results import verify_runs

    _check_folder(folder)
    manifest = _manifest(folder)
    kind = folder_kind(folder, manifest)
    verify_runs(folder, manifest)  # a folder with an edited row is refused, in one line
    ids = {c: str for c in ("scenario", "contender", "detector", "tuning")}
    try:
        summary = pd.read_csv(folder / "summary.csv", dtype=ids, keep_default_na=False, na_values=[""])
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(str(folder / "summary.csv"), "", f"not a summary fddbench wrote ({exc})") from None
    for col in ("scenario", "contender", "runs", "detection_rate", "false_alarm_rate"):
        if col not in summary.columns:
            raise InputError(str(folder / "summary.csv"), col, "not a summary fddbench wrote: column missing")
    parts = [
        f"<h1>fddbench {esc(kind)}: {esc(folder.resolve().name)}</h1>"
        f"<p class='lead'><code>{esc(manifest.get('command_line', ''))}</code></p>"
    ]
    if kind == "compare":
        parts.append(_compare_section(folder, manifest))
    if kind == "sweep":
        parts.append(_sweep_section(folder))
    parts += [
        _summary_section(summary),
        _rate_figures(summary),
        _failures_section(folder),
        _manifest_section(manifest),
    ]
    return page(f"fddbench {kind}: {folder.resolve().name}", "\n".join(parts), GENERATOR)


def write_report(folder: Path, out: Path | None = None) -> Path:
    """Write the report page of ``folder`` to ``out`` (default: ``folder/report.html``)."""
    target = out if out is not None else folder / "report.html"
    text = render_report(folder)
    try:
        target.write_text(text)
    except OSError as exc:
        raise InputError(str(target), "", f"cannot write: {exc.strerror or exc}", "a writable path") from None
    return target
