"""Paired comparison of contenders on the same runs: differences against a baseline, verdicts."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import InputError
from ..score.results import read_manifest, read_runs_frame, verify_runs
from ..score.stats import mcnemar_exact, paired_bootstrap

NSD = "no significant difference at 95 %"
#: False-alarm-run rates whose point estimates differ by more than this are "different" even
#: when the McNemar test on few runs cannot tell them apart.
FA_MARGIN = 0.02
CALIBRATE_HINT = "compare at equal false-alarm rate with --calibrate-far"
COMPARE_COLUMNS = (
    "scenario",
    "contender",
    "baseline",
    "metric",
    "contender_value",
    "baseline_value",
    "difference",
    "ci_lo",
    "ci_hi",
    "p_value",
    "pairs",
    "contender_failed",
    "baseline_failed",
    "verdict",
)


def _verdict_rate(b: int, c: int, p: float, higher_is_better: bool) -> str:
    if p >= 0.05 or b == c:
        return NSD
    contender_more = b > c
    return "better" if contender_more == higher_is_better else "worse"


def paired_differences(
    runs: pd.DataFrame, baseline: str, contender: str, scenario: str, calibrated: bool = False
) -> list[dict[str, Any]]:
    """Detection, false-alarm and delay differences of ``contender`` vs ``baseline`` on one scenario.

    Pairs are the runs (same index, same seed) both have a row for, whatever their status: a
    failure counts as a miss and as a false-alarm run (:func:`fddbench.score.summary.failure_counts`),
    and each row says how many of the pairs each side failed. Detection and
    false-alarm-run differences use the exact McNemar test on the discordant pairs; the delay
    difference is the mean of per-run differences over runs detected by both, with a seeded
    bootstrap 95 % interval. When the false-alarm rates differ, detection and delay verdicts
    say so ("trade-off"), since the two then work at different thresholds.
    """
    from ..score.summary import failure_counts

    sel = runs[runs["scenario"] == scenario]
    a = sel[sel["contender"] == contender].set_index("run")
    b = sel[sel["contender"] == baseline].set_index("run")
    idx = a.index.intersection(b.index)
    a, b = a.loc[idx], b.loc[idx]
    flags_a, flags_b = failure_counts(a), failure_counts(b)
    base = {
        "scenario": scenario,
        "contender": contender,
        "baseline": baseline,
        "pairs": len(idx),
        "contender_failed": int((a["status"].astype(str) != "ok").sum()),
        "baseline_failed": int((b["status"].astype(str) != "ok").sum()),
    }
    out = []
    fault = flags_a["fault"].to_numpy(bool)
    if fault.any():
        da, db = flags_a["detected"].to_numpy(bool)[fault], flags_b["detected"].to_numpy(bool)[fault]
        n_b, n_c = int(np.sum(da & ~db)), int(np.sum(~da & db))
        p = mcnemar_exact(n_b, n_c)
        out.append(
            {
                **base,
                "metric": "detection_rate",
                "contender_value": da.mean(),
                "baseline_value": db.mean(),
                "difference": da.mean() - db.mean(),
                "p_value": p,
                "pairs": int(fault.sum()),
                "verdict": _verdict_rate(n_b, n_c, p, higher_is_better=True),
            }
        )
        both = da & db
        delay_a = a["detection_delay_s"].to_numpy(float)[fault][both]
        delay_b = b["detection_delay_s"].to_numpy(float)[fault][both]
        diffs = delay_a - delay_b
        mean, lo, hi = paired_bootstrap(diffs)
        if diffs.size < 2:
            verdict = "not enough runs detected by both"
        elif hi < 0:
            verdict = "better"
        elif lo > 0:
            verdict = "worse"
        else:
            verdict = NSD
        out.append(
            {
                **base,
                "metric": "detection_delay_s",
                "contender_value": float(np.mean(delay_a)) if both.any() else math.nan,
                "baseline_value": float(np.mean(delay_b)) if both.any() else math.nan,
                "difference": mean,
                "ci_lo": lo,
                "ci_hi": hi,
                "pairs": int(diffs.size),
                "verdict": verdict,
            }
        )
    fa = flags_a["fa_run"].to_numpy(bool)
    fb = flags_b["fa_run"].to_numpy(bool)
    n_b, n_c = int(np.sum(fa & ~fb)), int(np.sum(~fa & fb))
    p = mcnemar_exact(n_b, n_c)
    out.append(
        {
            **base,
            "metric": "false_alarm_rate",
            "contender_value": fa.mean() if len(fa) else math.nan,
            "baseline_value": fb.mean() if len(fb) else math.nan,
            "difference": (fa.mean() - fb.mean()) if len(fa) else math.nan,
            "p_value": p,
            "verdict": _verdict_rate(n_b, n_c, p, higher_is_better=False),
        }
    )
    return _mark_tradeoffs(out, calibrated)


def _mark_tradeoffs(rows: list[dict[str, Any]], calibrated: bool) -> list[dict[str, Any]]:
    """Detection and delay verdicts say "trade-off" when the false-alarm rates differ.

    The rates differ when McNemar's test says so or their point estimates are more than
    :data:`FA_MARGIN` apart. Being faster with more false alarms (or slower with fewer) is then
    an operating point, not a better detector.
    """
    fa = rows[-1]
    diff = fa["difference"]
    if not isinstance(diff, float | int) or math.isnan(diff):
        return rows
    if not (fa["p_value"] < 0.05 or abs(diff) > FA_MARGIN) or diff == 0:
        return rows
    more = diff > 0
    hint = "false-alarm rates differ on these runs" if calibrated else CALIBRATE_HINT
    fa_words = "more false alarms" if more else "fewer false alarms"
    for r in rows[:-1]:
        v = r["verdict"]
        what = "detection" if r["metric"] == "detection_rate" else "delay"
        if (v == "better" and more) or (v == "worse" and not more):
            r["verdict"] = f"trade-off: {v} {what} but {fa_words} ({hint})"
        elif v == NSD:
            r["verdict"] = f"{NSD}, at different false-alarm rates ({hint})"
    return rows


def compare_frame(
    runs: pd.DataFrame, contenders: list[str], scenarios: list[str], calibrated: bool = False
) -> pd.DataFrame:
    """Every contender after the first against the first (the baseline), per scenario.

    ``calibrated`` marks contenders re-scored at a common false-alarm budget (``--calibrate-far``).
    """
    rows = []
    for s in scenarios:
        for c in contenders[1:]:
            rows += paired_differences(runs, contenders[0], c, s, calibrated)
    return pd.DataFrame(rows).reindex(columns=list(COMPARE_COLUMNS))


def compare(results: Any, baseline: str | None = None) -> pd.DataFrame:
    """Paired differences of every contender against ``baseline`` on the same runs.

    Parameters
    ----------
    results : CampaignResult, Results, DataFrame or path
        A campaign's result (``run_campaign``), a loaded folder (``load_results``), its
        ``runs`` table, or a results folder.
    baseline : str, optional
        The contender the others are compared with (default: the first one).

    Returns
    -------
    DataFrame
        The rows of ``compare.csv``: per scenario, contender and metric the difference, its
        interval or exact McNemar p-value, and the verdict.
    """
    if isinstance(results, str | Path):
        from ..score.load import load_results

        results = load_results(results)
    runs = results if isinstance(results, pd.DataFrame) else results.runs
    runs = runs.astype({c: str for c in ("scenario", "contender", "status") if c in runs})
    # Typed (nullable) numbers from load_results become plain floats with NaN for the maths.
    runs = runs.astype({c: float for c in runs if str(runs[c].dtype) in ("Float64", "Int64")})
    if "detected" in runs:
        runs["detected"] = runs["detected"].astype(str).str.lower()
    names = list(dict.fromkeys(runs["contender"]))
    if baseline is not None:
        if baseline not in names:
            raise InputError("baseline", baseline, "not a contender of these results", ", ".join(names))
        names = [baseline] + [n for n in names if n != baseline]
    return compare_frame(runs, names, list(dict.fromkeys(runs["scenario"])))


def load_result_folders(folders: list[Path]) -> tuple[pd.DataFrame, list[str], list[str]]:
    """Merge the run rows of result folders whose seeds, scenarios and runs match.

    Raises
    ------
    InputError
        When the folders were not run on the same seed, scenarios (same contents) and runs.
    """
    frames: list[pd.DataFrame] = []
    contenders: list[str] = []
    key0: Any = None
    scenarios: list[str] = []
    for f in folders:
        f = Path(f)
        if not (f / "runs.csv").exists() or not (f / "manifest.json").exists():
            raise InputError(str(f), "", "not a results folder (needs runs.csv and manifest.json)")
        m = read_manifest(f)
        verify_runs(f, m)
        runs = read_runs_frame(f / "runs.csv")
        key = {
            "seed": m["seed"],
            "scenarios": [(s["id"], s["sha256"]) for s in m["scenarios"]],
            "runs": sorted(set(runs["run"].tolist())),
        }
        if key0 is None:
            key0, scenarios = key, [s["id"] for s in m["scenarios"]]
        else:
            for k in ("seed", "scenarios", "runs"):
                if key[k] != key0[k]:
                    what = {
                        "seed": "master seed",
                        "scenarios": "scenarios (ids or contents)",
                        "runs": "run indices",
                    }[k]
                    raise InputError(
                        str(f / "manifest.json"),
                        k,
                        f"{what} differ from {folders[0]}: the runs are not paired",
                        "result folders made with the same --seed, --scenario and --runs",
                    )
        names = list(dict.fromkeys(runs["contender"]))
        clash = set(names) & set(contenders)
        if clash:
            runs = runs.copy()
            runs["contender"] = runs["contender"].where(
                ~runs["contender"].isin(clash), f.name + ":" + runs["contender"]
            )
            names = list(dict.fromkeys(runs["contender"]))
        contenders += names
        frames.append(runs)
    return pd.concat(frames, ignore_index=True), contenders, scenarios


def format_compare(cmp: pd.DataFrame) -> str:
    """Human-readable paired differences (a table sized to its cells)."""
    from .terminal import render_table

    if cmp.empty:
        return "(only one contender: nothing to compare)"
    rows = []
    for r in cmp.to_dict("records"):
        if r["metric"] == "detection_delay_s":
            ci = f"[{r['ci_lo']:+.2f}, {r['ci_hi']:+.2f}] s" if not pd.isna(r["ci_lo"]) else "-"
            diff = f"{r['difference']:+.2f} s" if not pd.isna(r["difference"]) else "-"
        else:
            ci = f"p = {r['p_value']:.3g}"
            diff = f"{r['difference']:+.3f}" if not pd.isna(r["difference"]) else "-"
        failed = f"{_int(r.get('contender_failed'))} / {_int(r.get('baseline_failed'))}"
        rows.append([str(r["scenario"]), str(r["contender"]), str(r["metric"]), diff, ci,
                     str(_int(r["pairs"])), failed, str(r["verdict"])])  # fmt: skip
    caption = (
        f"baseline: {', '.join(dict.fromkeys(cmp['baseline']))}; differences are contender - baseline "
        "on the same runs; pairs: the runs compared; failed: of the runs both have, how many the "
        "contender / the baseline failed (a failure counts as a miss and a false-alarm run)"
    )
    columns = ["scenario", "contender", "metric", "difference", "95 % CI / p", "pairs", "failed", "verdict"]
    return render_table(columns, rows, caption, right=(3, 4, 5, 6))


def _int(v: Any) -> int:
    return 0 if v is None or pd.isna(v) else int(v)
