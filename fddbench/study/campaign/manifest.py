"""A campaign's manifest and its output folder: what ran, and what a resume must match.

The manifest records the fddbench version and git commit, package versions, the compiled
kernels, every scenario's text and hash, every contender's resolved parameters and code
identity, the seed and the scoring settings. ``--resume`` continues a folder only when all of
that is the same, and never deletes rows.
"""

from __future__ import annotations

import csv
import json
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ... import aot
from ...detect.sandbox.confine import isolation_level, landlock_abi
from ...errors import InputError
from ...score.results import RUN_COLUMNS, SCHEMA_VERSION, iter_records, parse_record, verify_runs
from ...sim.scenario import Scenario
from ...sim.toml_tables import read_text_file
from .contenders import Contender
from .training import training_identity


def _git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        res = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
        return res.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("fddbench", "numpy", "scipy", "numba", "control", "pandas", "typer", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def _contender_record(c: Contender) -> dict[str, Any]:
    info = c.describe()
    return {
        "label": c.name,
        "detector": c.detector,
        "tuning": c.tuning_name,
        "tuning_source": info["tuning_source"],
        "tuning_file_values": info["tuning_file_values"],
        "overrides": dict(c.overrides),
        "params": info["params"],
        "code": info["code"],
    }


#: Bump when the same inputs give other numbers (the rows of an older campaign cannot be
#: continued): 2 is the polynomial arcsine of every kernel and the filters' substep on tuples,
#: with which a trial is the same bit for bit alone or in a lockstep batch (1: libm's asin);
#: 3 the multisine command from its carriers (sin(w t) cos(phase) + cos(w t) sin(phase)), the
#: same manoeuvre to the last bits.
NUMERICS_VERSION = 3


def _identity(manifest: dict[str, Any]) -> dict[str, Any]:
    """The parts of a manifest that must match for --resume."""
    return {
        "seed": manifest["seed"],
        "scenarios": [(s["id"], s["sha256"]) for s in manifest["scenarios"]],
        "contenders": [(c["label"], c["detector"], c["tuning"], c["params"]) for c in manifest["contenders"]],
        "code": [(c["label"], c.get("code", {}).get("sha256")) for c in manifest["contenders"]],
        "scoring": manifest.get("scoring"),
        "first_run": manifest.get("first_run", 0),
        "schema": manifest.get("fddbench_schema_version"),
        "numerics": manifest.get("fddbench_numerics_version", 1),
        "recordings": [(r["scenario"], r["run"], r["sha256"]) for r in manifest.get("recordings", [])],
        "training": training_identity(manifest.get("training")),
    }


def _json_roundtrip(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str))


def write_error(path: Path, exc: OSError) -> InputError:
    """One line for a failed write (disk full, permissions): what was written stays."""
    return InputError(
        str(path),
        "",
        f"cannot write: {exc.strerror or exc}; the rows already written are kept",
        "free space or fix permissions, then run the same command with --resume",
    )


def prepare_out(
    out_dir: Path, manifest: dict[str, Any], resume: bool, force: bool
) -> set[tuple[str, str, int]]:
    """Check the output folder; return the (scenario, contender, run) of the rows already
    there when resuming.

    Resume refuses (one line, naming what differs) a campaign whose seed, scenarios, contenders
    (labels, tunings, resolved parameters, code hashes), scoring settings or first run differ,
    and a smaller ``runs``: rows are never deleted.
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(str(out_dir), "", "--out exists and is not a folder")
    non_empty = out_dir.exists() and any(out_dir.iterdir())
    mpath = out_dir / "manifest.json"
    if resume and not mpath.exists() and not (out_dir / "runs.csv").exists():
        # Killed before it wrote its manifest: nothing of it is kept, so resuming is starting.
        resume, non_empty = False, False
    if resume:
        if not mpath.exists():
            raise InputError(
                str(mpath), "", "cannot resume: runs.csv without its manifest.json", "a new --out or --force"
            )
        try:
            old = json.loads(read_text_file(mpath, "manifest"))
            a = _identity(old)
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError(
                str(mpath), "", f"corrupt manifest, cannot resume ({type(exc).__name__})"
            ) from None
        b = _identity(manifest)
        for key in (
            "schema",
            "numerics",
            "seed",
            "first_run",
            "scenarios",
            "recordings",
            "contenders",
            "code",
            "scoring",
            "training",
        ):
            if a[key] != b[key]:
                what = {
                    "code": "contender code (a plugin file or package changed)",
                    "schema": "fddbench_schema_version (rows of another column set)",
                    "numerics": "fddbench_numerics_version (rows computed with other arithmetic)",
                    "recordings": "set of recordings (a file was added, removed or changed)",
                    "training": "training set or fitted state (--train-runs, scenarios or the fit changed)",
                }.get(key, key)
                raise InputError(
                    str(mpath),
                    key,
                    f"--resume with a different {what} than the campaign in this folder "
                    f"(there: {_short(a[key])}; now: {_short(b[key])})",
                    "the same --detector/--tuning/--set, --scenario, --seed and plugin code, or a new --out",
                )
        if manifest["runs"] < old.get("runs", 0):
            raise InputError(
                "--runs",
                str(manifest["runs"]),
                f"smaller than the {old['runs']} runs of the campaign in {out_dir} "
                "(resume never deletes rows)",
                f">= {old['runs']}",
            )
        keys = _existing_keys(out_dir / "runs.csv", manifest)
        verify_runs(out_dir, old)  # a row edited since it was written is refused, not kept
        return keys
    if non_empty and not force:
        raise InputError(
            str(out_dir), "", "--out is not empty", "--resume to continue it or --force to overwrite"
        )
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        if force:
            for name in ("runs.csv", "summary.csv", "manifest.json"):
                (out_dir / name).unlink(missing_ok=True)
        probe = out_dir / ".fddbench-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(str(out_dir), "", f"cannot write the output folder: {exc.strerror or exc}") from None
    return set()


def _existing_keys(path: Path, manifest: dict[str, Any]) -> set[tuple[str, str, int]]:
    """(scenario, contender, run) of the rows of a ``runs.csv`` being resumed, read as a stream;
    a corrupt one is refused, never silently dropped."""
    columns = manifest["columns"]
    labels = {c["label"] for c in manifest["contenders"]}
    scenarios = {s["id"] for s in manifest["scenarios"]}
    recordings = manifest.get("recordings")
    seeds: dict[tuple[str, int], str] = {}
    if recordings is not None:  # a replay: rows carry the recordings' own labels and seeds
        scenarios = {r["scenario"] for r in recordings}
        seeds = {(r["scenario"], int(r["run"])): str(r["seed"]) for r in recordings}
    at = {c: columns.index(c) for c in ("scenario", "contender", "run", "seed")}
    keys: set[tuple[str, str, int]] = set()
    if not path.exists():
        return keys
    try:
        # A record cut by a kill is not yielded here, and RowWriter drops it before appending.
        for i, (_, raw) in enumerate(iter_records(path), start=1):
            cells = parse_record(raw)
            if i == 1:
                if cells != columns:
                    raise InputError(str(path), "line 1", "corrupt header (not the manifest's columns)")
                continue
            if len(cells) != len(columns):
                raise InputError(str(path), f"line {i}", "corrupt row (wrong number of cells or header)")
            r = {c: cells[j] for c, j in at.items()}
            try:
                run = int(r["run"])
            except ValueError:
                raise InputError(
                    str(path), f"line {i}", f"corrupt row: run {r['run']!r} is not an integer"
                ) from None
            if r["contender"] not in labels or r["scenario"] not in scenarios:
                raise InputError(str(path), f"line {i}", "row of a contender or scenario not in the manifest")
            expected = (
                seeds.get((r["scenario"], run), "") if recordings is not None else str(manifest["seed"])
            )
            if r["seed"] != expected:
                raise InputError(
                    str(path),
                    f"line {i}",
                    f"row computed with seed {r['seed']}, the manifest says {expected}",
                )
            keys.add((r["scenario"], r["contender"], run))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(str(path), "", f"cannot read the rows to resume: {exc}") from None
    return keys


def _short(v: Any) -> str:
    if isinstance(v, list) and v and isinstance(v[0], list | tuple) and len(v[0]) == 2:
        return ", ".join(f"{e[0]} {str(e[1])[:12]}" for e in v)  # (label, code hash)
    if isinstance(v, list):
        return ", ".join(str(e[0]) if isinstance(e, (list, tuple)) else str(e) for e in v)
    return str(v)


def build_manifest(
    scenarios: list[Scenario],
    contenders: tuple[Contender, ...],
    *,
    seed: int,
    runs: int,
    first_run: int,
    time_limit_s: float,
    merge_gap_s: float | None,
    post_window_s: float | None,
    command_line: str | None,
) -> dict[str, Any]:
    """The manifest of a campaign about to start (``complete`` False), as JSON would read it.

    Parameters
    ----------
    scenarios : list of Scenario
        The loaded scenarios, in the campaign's order.
    contenders : tuple of Contender
        The contenders; each is described by its sandbox (parameters, code identity).
    seed, runs, first_run : int
        Master seed, runs per scenario and the index of the first run.
    time_limit_s : float
        Per-run, per-detector time limit [s].
    merge_gap_s, post_window_s : float, optional
        Scoring settings that override every scenario's (None: each scenario's own).
    command_line : str, optional
        The command as typed (default: ``sys.argv``).

    Returns
    -------
    dict
        Plain JSON values only.
    """
    manifest = {
        "fddbench_schema_version": SCHEMA_VERSION,
        "fddbench_numerics_version": NUMERICS_VERSION,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command_line": command_line or " ".join(sys.argv),
        "git_commit": _git_commit(),
        "versions": _versions(),
        # Which kernels this process runs (compiled at install or numba's JIT): the same numbers
        # either way, but not the same start-up time.
        "kernels": aot.status(),
        # What the operating system enforces on the detectors' processes on this machine.
        "sandbox": {"isolation": isolation_level(), "landlock_abi": landlock_abi()},
        "seed": seed,
        "runs": runs,
        "first_run": first_run,
        "seed_derivation": "run i of every scenario: numpy.random.SeedSequence(seed).spawn(...)[i]",
        "scenarios": [
            {"id": s.id, "source": s.source, "sha256": s.sha256, "text": s.text} for s in scenarios
        ],
        "contenders": [_contender_record(c) for c in contenders],
        "time_limit_s": time_limit_s,
        "scoring": {
            s.id: {
                "merge_gap_s": s.scoring.merge_gap_s if merge_gap_s is None else merge_gap_s,
                "post_window_s": s.scoring.post_window_s if post_window_s is None else post_window_s,
            }
            for s in scenarios
        },
        "columns": list(RUN_COLUMNS),
        "complete": False,
    }
    return _json_roundtrip(manifest)


def mark_complete(manifest: dict[str, Any], rows: int, failed: int) -> None:
    """Record in ``manifest`` that its campaign finished with ``rows`` rows, ``failed`` not ok."""
    manifest["complete"] = True
    manifest["finished_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
    manifest["rows"] = rows
    manifest["failed_rows"] = failed
