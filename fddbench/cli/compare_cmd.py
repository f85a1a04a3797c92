"""``fddbench compare`` and ``fddbench sweep``."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import typer

from ..defaults import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED
from ..errors import InputError
from .app import app
from .options import Progress
from .run_cmd import default_out, summary_table


@app.command("compare")
def compare_command(
    results: list[Path] = typer.Argument(
        None, help="Existing result folders to compare (instead of --detector)."
    ),
    detector: list[str] = typer.Option(
        [], "--detector", "-d", help="Contender ID[=TUNING][,KEY=VALUE...] (repeatable)."
    ),
    label: list[str] = typer.Option([], "--label", help="Labels for the contenders, in --detector order."),
    scenario: list[str] = typer.Option(
        list(DEFAULT_SCENARIOS), "--scenario", "-s", help="Scenario (repeatable)."
    ),
    runs: int = typer.Option(DEFAULT_RUNS, "--runs", "-n", min=1, help="Evaluation runs per scenario."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", min=0, help="Master seed."),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Local processes (0: all cores)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Output folder."),
    force: bool = typer.Option(False, "--force", help="Overwrite a non-empty --out."),
    calibrate_far: float | None = typer.Option(
        None,
        "--calibrate-far",
        min=0.0,
        max=1.0,
        help="Calibrate each contender's threshold to this false-alarm run rate.",
    ),
    calibration_runs: int = typer.Option(
        100, "--calibration-runs", min=1, help="Fault-free calibration runs."
    ),
    calibration_scenario: str = typer.Option(
        "addsafe-nominal", "--calibration-scenario", help="Fault-free scenario."
    ),
    plot: bool = typer.Option(False, "--plot", help="Write trade-off curves (with --calibrate-far)."),
    merge_gap: float | None = typer.Option(
        None, "--merge-gap", min=0.0, help="Alarm-episode merge gap in s (default: the scenario's, 1 s)."
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Run contenders on the same seeds (or read result folders) and test their paired differences."""
    import pandas as pd

    from ..score.results import RUN_COLUMNS, write_csv_atomic, write_json_atomic
    from ..score.summary import SUMMARY_COLUMNS, summarise
    from ..study.calibration import CalibrationError, calibrate_contenders, tradeoff_curve
    from ..study.campaign import run_campaign
    from ..study.compare import (
        COMPARE_COLUMNS,
        compare_frame,
        format_compare,
        load_result_folders,
        parse_contender_spec,
    )

    calibrated_names: list[str] = []
    if results and detector:
        raise InputError("compare", "", "give result folders or --detector contenders, not both")
    if results:
        if calibrate_far is not None:
            raise InputError(
                "--calibrate-far", "", "needs the indicators: run the contenders with --detector"
            )
        all_runs, names, scenarios = load_result_folders(results)
        out = out or default_out(["compare"])
        out.mkdir(parents=True, exist_ok=True)
    else:
        if len(detector) < 2:
            raise InputError(
                "--detector", "", "compare needs at least two contenders (the first is the baseline)"
            )
        if label and len(label) != len(detector):
            raise InputError("--label", "", f"{len(label)} labels for {len(detector)} contenders")
        contenders = [parse_contender_spec(d, label[i] if label else None) for i, d in enumerate(detector)]
        out = out or default_out(["compare", *detector])
        res = run_campaign(
            contenders,
            scenario,
            runs=runs,
            seed=seed,
            jobs=jobs or os.cpu_count(),
            out=out,
            force=force,
            keep_indicators=calibrate_far is not None,
            progress=Progress("evaluation runs", quiet),
            command_line="fddbench " + " ".join(sys.argv[1:]),
            merge_gap_s=merge_gap,
        )
        all_runs, names = res.runs, [c.name for c in contenders]
        scenarios = list(dict.fromkeys(res.runs["scenario"]))
        if calibrate_far is not None:
            cal = run_campaign(
                contenders,
                [calibration_scenario],
                runs=calibration_runs,
                seed=seed,
                jobs=jobs or os.cpu_count(),
                first_run=runs,
                keep_indicators=True,
                progress=Progress("calibration runs", quiet),
                merge_gap_s=merge_gap,
            )
            try:
                calibrated, record = calibrate_contenders(contenders, res, cal, calibrate_far)
            except CalibrationError as exc:
                typer.echo(f"error: {exc}", err=True)
                raise typer.Exit(1) from None
            curves = []
            gaps = {sid: v["merge_gap_s"] for sid, v in res.manifest["scoring"].items()}
            for c in contenders:
                rec = record[c.name]
                rows = res.runs[(res.runs["contender"] == c.name) & (res.runs["status"] == "ok")]
                samples = rec["persistence_samples"]
                for pt in tradeoff_curve(rows.to_dict("records"), res.indicators, samples, merge_gaps=gaps):
                    curves.append({"contender": c.name, **pt})
            cal_frame = pd.DataFrame(calibrated).reindex(columns=list(RUN_COLUMNS))
            write_csv_atomic(out / "calibrated_runs.csv", cal_frame.to_dict("records"), RUN_COLUMNS)
            pd.DataFrame(curves).to_csv(out / "tradeoff.csv", index=False)
            calibration = {
                "false_alarm_budget": calibrate_far,
                "budget_definition": "share of fault-free calibration runs with at least one alarm",
                "scenario": calibration_scenario,
                "seed": seed,
                "run_indices": [runs, runs + calibration_runs - 1],
                "evaluation_run_indices": [0, runs - 1],
                "contenders": record,
            }
            manifest = json.loads((out / "manifest.json").read_text())
            manifest["calibration"] = calibration
            write_json_atomic(out / "manifest.json", manifest)
            all_runs = pd.concat([all_runs, cal_frame], ignore_index=True)
            calibrated_names = [record[c.name]["calibrated_label"] for c in contenders]
            if plot:
                from ..study.plots import plot_tradeoff

                for p in plot_tradeoff(out / "tradeoff.csv", out / "figures", scenarios, runs):
                    typer.echo(f"wrote {p}")
    cmp = compare_frame(all_runs, names, scenarios)
    if calibrated_names:
        # At equal false-alarm budget: calibrated contenders against the calibrated baseline.
        cmp = pd.concat(
            [cmp, compare_frame(all_runs, calibrated_names, scenarios, calibrated=True)], ignore_index=True
        )
        names = names + calibrated_names
    write_csv_atomic(out / "compare.csv", cmp.to_dict("records"), COMPARE_COLUMNS)
    summary = summarise(all_runs, scenarios, names)
    write_csv_atomic(out / "compare_summary.csv", summary.to_dict("records"), SUMMARY_COLUMNS)
    typer.echo(summary_table(summary))
    typer.echo("")
    typer.echo(format_compare(cmp))
    typer.echo(f"results: {out}")


@app.command("sweep")
def sweep_command(
    detector: str = typer.Option(..., "--detector", "-d", help="Detector id or path."),
    tuning: str | None = typer.Option(None, "--tuning", help="Base tuning name or path."),
    grid: list[str] = typer.Option(
        ..., "--grid", help="KEY=v1,v2 | KEY=linspace(a,b,n) | KEY=logspace(a,b,n)."
    ),
    scenario: list[str] = typer.Option(
        list(DEFAULT_SCENARIOS), "--scenario", "-s", help="Scenario (repeatable)."
    ),
    runs: int = typer.Option(20, "--runs", "-n", min=1, help="Runs per scenario and grid point."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", min=0, help="Master seed."),
    jobs: int = typer.Option(0, "--jobs", "-j", min=0, help="Local processes (0: all cores)."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Output folder."),
    force: bool = typer.Option(False, "--force", help="Overwrite a non-empty --out."),
    plot: bool = typer.Option(False, "--plot", help="Write the Pareto-front figure."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    max_grid: int = typer.Option(1000, "--max-grid", min=1, help="Largest number of grid points allowed."),
) -> None:
    """Run the Cartesian product of tuning values; mark the Pareto front of (delay p50, FA rate)."""
    import pandas as pd

    from ..score.summary import summarise_overall
    from ..study.campaign import run_campaign
    from ..study.sweep import grid_contenders, sweep_frame

    contenders, keys = grid_contenders(detector, tuning, grid, max_grid)
    out = out or default_out(["sweep", detector])
    res = run_campaign(
        contenders,
        scenario,
        runs=runs,
        seed=seed,
        jobs=jobs or os.cpu_count(),
        out=out,
        force=force,
        progress=Progress("sweep runs", quiet),
        command_line="fddbench " + " ".join(sys.argv[1:]),
    )
    frame = sweep_frame(summarise_overall(res.runs, [c.name for c in contenders]), contenders, keys)
    frame.to_csv(out / "sweep.csv", index=False)
    shown = frame[[*keys, "pareto"]].copy()
    for name, label in (("detection_rate", "detection [95 %]"), ("false_alarm_rate", "FA runs [95 %]")):
        shown[label] = [
            f"{v:.2f} [{lo:.2f}, {hi:.2f}]" if pd.notna(v) else "-"
            for v, lo, hi in zip(frame[name], frame[f"{name}_lo"], frame[f"{name}_hi"], strict=True)
        ]
    shown["delay median s"] = [f"{v:.3g}" if pd.notna(v) else "-" for v in frame["delay_median_s"]]
    typer.echo(shown.to_string(index=False))
    typer.echo(
        f"{int(frame['pareto'].sum())} Pareto-optimal of {len(frame)} points (delay median, false-alarm rate)"
    )
    if plot:
        from ..study.plots import plot_pareto

        for p in plot_pareto(frame, keys, out / "figures", scenario, runs):
            typer.echo(f"wrote {p}")
    typer.echo(f"results: {out}")
