"""``fddbench simulate``: write one trial as CSV plus a JSON file of its sampled parameters."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import typer

from ..defaults import DEFAULT_SEED
from ..errors import InputError
from .app import app

TRACE_COLUMNS = (
    "t_s",
    "x_cmd_m",
    "u",
    "y_m",
    "qbar_pa",
    "alpha_rad",
    "alpha_true_rad",
    "p_rad_s",
    "p_true_rad_s",
    "v_mps",
    "x1_m",
    "x2_mps",
    "x3",
    "x4",
    "fault",
)
#: The realistic truth's extra states (``Truth.hidden``), written after :data:`TRACE_COLUMNS`.
HIDDEN_COLUMNS = ("spool", "spool_rate_per_s", "surface_x_m", "surface_v_mps", "sensor_state_m")


@app.command("simulate")
def simulate_command(
    scenario: str = typer.Option("addsafe-disconnection", help="Scenario id or TOML path."),
    run: int = typer.Option(0, min=0, help="Run index within the Monte Carlo campaign."),
    seed: int = typer.Option(DEFAULT_SEED, min=0, help="Master seed (the same default as run)."),
    out: Path = typer.Option(Path("trace.csv"), help="File to write; a .json goes beside it."),
    fmt: str = typer.Option(
        "trace",
        "--format",
        help="trace: observations and truth in one CSV, to inspect; csv or parquet: "
        "a recording to replay (what a detector sees; the truth and labels in files of their own).",
    ),
) -> None:
    """Simulate one run and write its observations and truth (or a recording of it)."""
    import numpy as np
    import pandas as pd

    from ..sim.scenario import load_scenario
    from ..sim.simulate import simulate

    if out.is_dir():
        raise InputError(str(out), "", "--out is a folder, expected a CSV file name", "e.g. --out trace.csv")
    if fmt not in ("trace", "csv", "parquet"):
        raise InputError("--format", fmt, "unknown format", "trace, csv, parquet")
    sc = load_scenario(scenario)
    trial = simulate(sc, run=run, seed=seed)
    if fmt != "trace":
        from ..sim.recording import write_recording

        target = out.with_suffix("." + fmt)
        try:
            written = write_recording(trial, target, sc)
        except ImportError:
            raise InputError(
                "--format", fmt, "writing Parquet needs pyarrow", "pip install 'fddbench[parquet]'"
            ) from None
        except OSError as exc:
            raise InputError(str(target), "", f"cannot write: {exc.strerror or exc}") from None
        n = trial.observations.n_samples
        typer.echo(
            f"wrote {written[0]} ({n} samples), its truth {written[1].name} and labels {written[2].name}"
        )
        return
    o, x = trial.observations, trial.truth.x
    frame = pd.DataFrame(
        {
            "t_s": o.t,
            "x_cmd_m": o.x_cmd,
            "u": o.u,
            "y_m": o.y,
            "qbar_pa": o.qbar,
            "alpha_rad": o.alpha,
            "alpha_true_rad": trial.truth.alpha,
            "p_rad_s": o.p,
            "p_true_rad_s": trial.truth.p,
            "v_mps": o.V,
            "x1_m": x[:, 0],
            "x2_mps": x[:, 1],
            "x3": x[:, 2],
            "x4": x[:, 3],
            "fault": trial.truth.fault.astype(np.int8),
        },
        columns=list(TRACE_COLUMNS),
    )
    hidden = trial.truth.hidden
    if hidden is not None:  # the realistic truth's own states, after the matched ones
        for i, name in enumerate(HIDDEN_COLUMNS):
            frame[name] = hidden[:, i]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(out, index=False, float_format="%.10g")
    except OSError as exc:
        raise InputError(str(out), "", f"cannot write: {exc.strerror or exc}") from None
    meta = {
        "scenario": sc.id,
        "scenario_source": sc.source,
        "scenario_sha256": sc.sha256,
        "run": run,
        "seed": seed,
        "fault_kind": sc.fault.kind,
        "fault_time_s": trial.fault_time,
        "fault_values": trial.truth.fault_values,
        "parameters": trial.parameters,
        "truth_dynamics": dataclasses.asdict(trial.truth.dynamics) if trial.truth.dynamics else None,
    }
    try:
        out.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    except OSError as exc:
        raise InputError(str(out.with_suffix(".json")), "", f"cannot write: {exc.strerror or exc}") from None
    typer.echo(f"wrote {out} ({len(frame)} samples) and {out.with_suffix('.json')}")
