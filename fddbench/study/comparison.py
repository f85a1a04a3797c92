"""A paired comparison as one call: run the contenders on the same seeds (or read result
folders), optionally calibrate each to one false-alarm budget, and test the differences.

``fddbench compare`` is this module plus printing; :func:`compare_contenders` and
:func:`compare_folders` are the same from Python.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..defaults import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED
from ..errors import InputError
from ..score.results import RUN_COLUMNS, read_manifest, write_csv_atomic, write_json_atomic
from .campaign import CampaignResult, Contender, run_campaign

Progress = Callable[[int, int], None]


@dataclass
class Comparison:
    """What a comparison produced (also written to ``out``).

    Attributes
    ----------
    runs : DataFrame
        Every row compared (with ``--calibrate-far``: the calibrated rows too, their contenders
        labelled ``NAME@FA=...``).
    names : list of str
        The contenders compared, the baseline first (then the calibrated ones).
    scenarios : list of str
        The scenarios, in order.
    table : DataFrame
        The paired differences (``compare.csv``).
    summary : DataFrame
        The summary of every contender (``compare_summary.csv``).
    out : Path
        The folder written.
    figures : list of Path
        Trade-off figures written (with ``plot``).
    """

    runs: Any
    names: list[str]
    scenarios: list[str]
    table: Any
    summary: Any
    out: Path
    figures: list[Path] = field(default_factory=list)


def compare_contenders(
    contenders: Sequence[str | Contender],
    scenarios: Sequence[str] = DEFAULT_SCENARIOS,
    *,
    out: str | Path,
    runs: int = DEFAULT_RUNS,
    seed: int = DEFAULT_SEED,
    jobs: int | None = None,
    force: bool = False,
    calibrate_far: float | None = None,
    calibration_runs: int = 100,
    calibration_scenario: str = "addsafe-nominal",
    merge_gap_s: float | None = None,
    plot: bool = False,
    progress: Callable[[str], Progress | None] | None = None,
    command_line: str | None = None,
) -> Comparison:
    """Run ``contenders`` on the same seeds and compare each with the first (the baseline).

    Parameters
    ----------
    contenders : sequence of str or Contender
        At least two, as ``DETECTOR[=TUNING][,KEY=VALUE...]`` or :class:`Contender`.
    scenarios : sequence of str
        Scenario ids or TOML paths.
    out : path
        Output folder (the campaign's files, ``compare.csv``, ``compare_summary.csv``).
    runs, seed, jobs, force
        As :func:`~fddbench.run_campaign`.
    calibrate_far : float, optional
        Calibrate each contender's threshold to this false-alarm run rate on
        ``calibration_runs`` fault-free runs of ``calibration_scenario`` (run indices after the
        evaluation's), and compare the calibrated contenders too.
    merge_gap_s : float, optional
        Alarm-episode merge gap [s] (default: each scenario's).
    plot : bool
        With ``calibrate_far``: write the trade-off curves' figures.
    progress : callable, optional
        ``progress(label)`` gives the progress callback of each campaign (evaluation,
        calibration), or None.
    command_line : str, optional
        Recorded in the manifest.

    Returns
    -------
    Comparison
    """
    parsed = [c if isinstance(c, Contender) else Contender.parse(c) for c in contenders]
    if len(parsed) < 2:
        raise InputError(
            "--detector", "", "compare needs at least two contenders (the first is the baseline)"
        )
    if calibrate_far is not None and not 0.0 <= calibrate_far <= 1.0:
        raise InputError("--calibrate-far", str(calibrate_far), "expected a rate in [0, 1]")
    res = run_campaign(
        parsed,
        scenarios,
        runs=runs,
        seed=seed,
        jobs=jobs,
        out=out,
        force=force,
        keep_indicators=calibrate_far is not None,
        progress=progress("evaluation runs") if progress else None,
        command_line=command_line,
        merge_gap_s=merge_gap_s,
    )
    out = Path(out)
    all_runs, names = res.runs, [c.name for c in parsed]
    scenario_ids = list(dict.fromkeys(res.runs["scenario"]))
    calibrated_names: list[str] = []
    figures: list[Path] = []
    if calibrate_far is not None:
        cal = run_campaign(
            parsed,
            [calibration_scenario],
            runs=calibration_runs,
            seed=seed,
            jobs=jobs,
            first_run=runs,
            keep_indicators=True,
            progress=progress("calibration runs") if progress else None,
            merge_gap_s=merge_gap_s,
        )
        cal_rows, calibrated_names, record = _calibrate(parsed, res, cal, calibrate_far, out)
        _record_calibration(out, calibrate_far, calibration_scenario, seed, runs, calibration_runs, record)
        import pandas as pd

        all_runs = pd.concat([all_runs, cal_rows], ignore_index=True)
        if plot:
            from .plots import plot_tradeoff

            chosen = {n: float(c["threshold"]) for n, c in record.items() if c.get("threshold") is not None}
            figures = plot_tradeoff(out / "tradeoff.csv", out / "figures", scenario_ids, runs, chosen=chosen,
                                    budget=calibrate_far)  # fmt: skip
    return _finish(all_runs, names, calibrated_names, scenario_ids, out, figures)


def compare_folders(folders: Sequence[str | Path], out: str | Path) -> Comparison:
    """Compare existing result folders (refused unless their seeds, scenarios and runs match).

    Parameters
    ----------
    folders : sequence of path
        Results of ``fddbench run`` (or ``compare``); the first folder's first contender is
        the baseline.
    out : path
        Output folder for ``compare.csv`` and ``compare_summary.csv``.

    Returns
    -------
    Comparison
    """
    from .compare import load_result_folders

    all_runs, names, scenarios = load_result_folders([Path(f) for f in folders])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return _finish(all_runs, names, [], scenarios, out, [])


def _calibrate(
    contenders: list[Contender], res: CampaignResult, cal: CampaignResult, budget: float, out: Path
) -> tuple[Any, list[str], dict[str, Any]]:
    """Calibrated rows (written to ``calibrated_runs.csv``) and the trade-off curves
    (``tradeoff.csv``); returns the rows (typed as the campaign's), the calibrated contenders'
    labels and each contender's calibration record."""
    import pandas as pd

    from ..score.load import typed_runs
    from ..score.results import read_runs_frame
    from .calibration import calibrate_contenders, tradeoff_curve

    calibrated, record = calibrate_contenders(contenders, res, cal, budget)
    curves = []
    gaps = {sid: v["merge_gap_s"] for sid, v in res.manifest["scoring"].items()}
    for c in contenders:
        rows = res.runs[res.runs["contender"] == c.name]  # failed runs count in the curve too
        samples = record[c.name]["persistence_samples"]
        for pt in tradeoff_curve(rows.to_dict("records"), res.indicators, samples, merge_gaps=gaps):
            curves.append({"contender": c.name, **pt})
    cal_frame = pd.DataFrame(calibrated).reindex(columns=list(RUN_COLUMNS))
    write_csv_atomic(out / "calibrated_runs.csv", cal_frame.to_dict("records"), RUN_COLUMNS)
    pd.DataFrame(curves).to_csv(out / "tradeoff.csv", index=False)
    typed = typed_runs(read_runs_frame(out / "calibrated_runs.csv"))  # as load_results reads it
    return typed, [record[c.name]["calibrated_label"] for c in contenders], record


def _record_calibration(
    out: Path,
    budget: float,
    scenario: str,
    seed: int,
    runs: int,
    calibration_runs: int,
    record: dict[str, Any],
) -> None:
    """The calibration's settings and per-contender thresholds, into ``manifest.json``."""
    calibration = {
        "false_alarm_budget": budget,
        "budget_definition": "share of fault-free calibration runs with at least one alarm",
        "scenario": scenario,
        "seed": seed,
        "run_indices": [runs, runs + calibration_runs - 1],
        "evaluation_run_indices": [0, runs - 1],
        "contenders": record,
    }
    manifest = read_manifest(out)
    manifest["calibration"] = calibration
    write_json_atomic(out / "manifest.json", manifest)


def _finish(
    all_runs: Any,
    names: list[str],
    calibrated: list[str],
    scenarios: list[str],
    out: Path,
    figures: list[Path],
) -> Comparison:
    """The paired tests and the summary, written to ``out``."""
    import pandas as pd

    from ..score.summary import SUMMARY_COLUMNS, summarise
    from .compare import COMPARE_COLUMNS, compare_frame

    table = compare_frame(all_runs, names, scenarios)
    if calibrated:
        # At equal false-alarm budget: calibrated contenders against the calibrated baseline.
        at_budget = compare_frame(all_runs, calibrated, scenarios, calibrated=True)
        table = pd.concat([table, at_budget], ignore_index=True)
        names = names + calibrated
    write_csv_atomic(out / "compare.csv", table.to_dict("records"), COMPARE_COLUMNS)
    summary = summarise(all_runs, scenarios, names)
    write_csv_atomic(out / "compare_summary.csv", summary.to_dict("records"), SUMMARY_COLUMNS)
    return Comparison(all_runs, names, scenarios, table, summary, out, figures)
