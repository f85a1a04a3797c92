"""Generating the leaderboard's files and checking that the committed ones are up to date."""

from __future__ import annotations

import csv
import difflib
import io
import json
import tempfile
from datetime import date
from pathlib import Path
from typing import Any

from ..._version import __version__
from .compute import compute
from .page import render_page
from .render import _previous_date, render_csv, render_readme
from .suite import GENERATED_BY, RANK_RULE, Suite, inputs_hash


def generate(
    suite: Suite, out_dir: Path, jobs: int | None = None, date_from: Path | None = None, progress=None
) -> None:
    """Write ``results.csv``, ``results.json`` and ``README.md`` for ``suite`` into ``out_dir``.

    The "inputs last changed" date is the day of the first commit whose ``results.json`` holds
    the current inputs hash (:func:`hash_date`), so a hand-edited date is caught; without that
    history (no git, a shallow clone) it is kept from ``date_from`` (a README) while the hash is
    unchanged; a hash no commit has yet is today's.
    """
    rows, record = compute(suite, jobs, progress)
    cost = record.pop("_cost", [])
    digest = inputs_hash(suite)
    board = (date_from.parent if date_from is not None else out_dir) / "results.json"
    known, from_history = hash_date(board, digest)
    if not from_history:
        known = _previous_date(date_from or out_dir / "README.md", digest)
    changed = known or date.today().isoformat()
    refuse_foreign_files(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.csv").write_text(render_csv(rows, suite.columns()))
    meta = {
        "generated_by": suite.generated_by(),
        "fddbench_version": __version__,
        "inputs_hash": digest,
        "inputs_last_changed": changed,
        "suite": {"runs": suite.runs, "seed": suite.seed, "scenarios": list(suite.scenarios)},
        "rank_rule": RANK_RULE,
        # Thresholds at displayed precision, like every cell, so --check ignores last-bit noise.
        "calibration": {
            **record,
            "thresholds": {
                c: {b: float(f"{v:.6g}") for b, v in per.items()} for c, per in record["thresholds"].items()
            },
        },
        "columns": [n for n, _ in suite.columns()],
    }
    (out_dir / "results.json").write_text(json.dumps(meta, indent=2) + "\n")
    confusion = record.get("confusion_at_budget")
    (out_dir / "README.md").write_text(render_readme(suite, rows, digest, changed, confusion))
    page = render_page(suite, rows, digest, changed, suite.generated_by(), confusion)
    (out_dir / "index.html").write_text(page)
    (out_dir / COST_FILE).write_text(render_cost(suite, cost))


#: Per-sample cost, measured where the leaderboard was generated: written, never checked.
COST_FILE = "cost.md"


def render_cost(suite: Suite, cost: list[dict[str, Any]]) -> str:
    """``cost.md``: each contender's per-sample cost on this machine (not compared by --check)."""
    import os
    import platform

    lines = [
        f"<!-- {suite.generated_by()}; measured, so it differs between machines: "
        "`fddbench leaderboard --check` does not compare it. -->",
        "# Per-sample cost of each contender",
        "",
        "ADDSAFE judged methods on their on-board computational load too. Measured in each "
        "contender's sandbox child over the leaderboard's evaluation runs: the median over runs of "
        "a run's median per-sample cost, and the largest 99.9th percentile. For a streaming "
        "detector (`step` per sample) that is the wall time of one step; for one that takes the "
        "whole trial, its CPU time per sample, so its set-up (Python, arrays) is spread over the "
        "samples and its 99.9th percentile is its median: the two kinds compare only roughly. On "
        f"{platform.machine()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, "
        "at the leaderboard's `--jobs`; relative figures travel better than absolute ones.",
        "",
        "| contender | median, us/sample | worst p99.9, us/sample | x `ekf`'s median | runs |",
        "|---|---|---|---|---|",
    ]
    for r in cost:
        name = f"`{r['contender']}`" + (f" (= {r['aliases']})" if r.get("aliases") else "")
        lines.append(
            f"| {name} | {r['median_us']:.2f} | {r['p999_max_us']:.2f} | {r['ratio']:.1f} | {r['runs']} |"
        )
    return "\n".join(lines) + "\n"


#: The files the leaderboard writes.
FILES = ("results.csv", "results.json", "README.md", "index.html")


def _generated(path: Path) -> bool:
    """Whether ``path`` is a file the leaderboard wrote (it carries :data:`GENERATED_BY`)."""
    if path.name == "results.csv":  # no room for a mark: it goes with its results.json
        return _generated(path.with_name("results.json"))
    try:
        head = path.read_bytes()[:600].decode("utf-8", errors="replace")
    except OSError:
        return False
    return GENERATED_BY in head


def refuse_foreign_files(out_dir: Path) -> None:
    """Refuse, in one line, to overwrite a file in ``out_dir`` that the leaderboard did not write.

    Raises
    ------
    InputError
        Naming the first such file.
    """
    from ...errors import InputError

    for name in (*FILES, COST_FILE):
        path = out_dir / name
        if path.exists() and not _generated(path):
            raise InputError(
                str(path), "", "exists and was not written by `fddbench leaderboard`; it is left untouched",
                "--out DIR: a new folder, or one the leaderboard wrote",
            )  # fmt: skip


def hash_date(results_json: Path, digest: str) -> tuple[str | None, bool]:
    """``(day, True)``: the committer's day of the first commit of ``results_json`` holding the
    inputs hash ``digest`` (None when no commit has it yet); ``(None, False)`` when the file's
    history cannot tell (not in a git repository with its full history, or no git)."""
    import subprocess

    folder = results_json.resolve().parent
    if not folder.is_dir():
        return None, False

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", *args], cwd=folder, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    if git("rev-parse", "--is-shallow-repository") != "false":
        return None, False  # not a repository, or a shallow clone: the first commit is not known
    tracked = git("ls-files", "--error-unmatch", results_json.name)
    if not tracked:
        return None, False
    needle = f'"inputs_hash": "{digest}"'
    days = git("log", "--format=%cs", "--reverse", "-S", needle, "--", results_json.name)
    if days is None:
        return None, False
    return (days.splitlines()[0] if days else None), True


def _first_difference(committed: bytes, fresh: bytes) -> str:
    """Where two texts first differ, for a file equal in every parsed cell but not byte for byte."""
    k = next((i for i, (a, b) in enumerate(zip(committed, fresh, strict=False)) if a != b), None)
    if k is None:
        longer = "committed" if len(committed) > len(fresh) else "regenerated"
        tail = (committed if len(committed) > len(fresh) else fresh)[min(len(committed), len(fresh)) :]
        return f"the {longer} file goes on after the other ends: {tail[:40]!r}"
    a, b = committed[max(0, k - 10) : k + 20], fresh[max(0, k - 10) : k + 20]
    return f"at byte {k}: committed {a!r}, regenerated {b!r}"


def diff_results(committed: str, fresh: str) -> list[str]:
    """Every difference between two ``results.csv`` texts, strictly.

    Line endings, the header (missing, extra or reordered columns), duplicate rows, the row
    order and every cell are compared; rows are named by scenario and contender.
    """
    out: list[str] = []
    if "\r" in committed:
        out.append("line endings: committed file has CR characters (CRLF), expected LF only")
        committed = committed.replace("\r\n", "\n").replace("\r", "\n")

    def parse(text: str) -> tuple[list[str], list[dict[str, str]]]:
        reader = csv.reader(io.StringIO(text))
        header = next(reader, [])
        body = [dict(zip(header, cells, strict=False)) | {"_n": str(len(cells))} for cells in reader]
        return header, body

    (ha, ra), (hb, rb) = parse(committed), parse(fresh)
    if ha != hb:
        missing, extra = [c for c in hb if c not in ha], [c for c in ha if c not in hb]
        if missing:
            out.append(f"header: missing columns {missing}")
        if extra:
            out.append(f"header: extra columns {extra}")
        if not missing and not extra:
            out.append(f"header: columns in a different order (expected {hb})")
    keys_a = [(r.get("scenario", ""), r.get("contender", "")) for r in ra]
    keys_b = [(r.get("scenario", ""), r.get("contender", "")) for r in rb]
    for key in dict.fromkeys(k for k in keys_a if keys_a.count(k) > 1):
        out.append(f"{key[0]} / {key[1]}: duplicate row ({keys_a.count(key)} times)")
    a = {k: r for k, r in zip(keys_a, ra, strict=True)}
    b = {k: r for k, r in zip(keys_b, rb, strict=True)}
    for key in keys_b:
        if key not in a:
            out.append(f"{key[0]} / {key[1]}: new row")
    for key in dict.fromkeys(keys_a):
        if key not in b:
            out.append(f"{key[0]} / {key[1]}: row no longer produced")
    for key in keys_b:
        if key not in a:
            continue
        if a[key]["_n"] != b[key]["_n"]:
            out.append(f"{key[0]} / {key[1]}: {a[key]['_n']} cells, expected {b[key]['_n']}")
        for col in hb:
            if a[key].get(col) != b[key][col]:
                out.append(f"{key[0]} / {key[1]} / {col}: committed {a[key].get(col)!r}, now {b[key][col]!r}")
    common = [k for k in dict.fromkeys(keys_a) if k in b]
    if common != [k for k in keys_b if k in a]:
        out.append("row order differs from the generated ranking")
    return out


def check(suite: Suite, board_dir: Path, jobs: int | None = None, progress=None) -> list[str]:
    """Regenerate into a temporary folder; return the differences (empty when up to date)."""
    problems = []
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        generate(suite, fresh, jobs, date_from=board_dir / "README.md", progress=progress)
        for name in FILES:
            if not (board_dir / name).exists():
                problems.append(f"{board_dir / name}: missing (run `fddbench leaderboard`)")
        if problems:
            return problems
        return compare_boards(board_dir, fresh)


def compare_boards(board_dir: Path, fresh: Path) -> list[str]:
    """Every difference between the committed files in ``board_dir`` and freshly generated ones
    in ``fresh``: cell by cell and line by line where they parse, and byte for byte (a missing
    final newline, a form feed for a newline, a quoted cell) where they do not differ so."""
    problems: list[str] = []
    committed = (board_dir / "results.csv").read_bytes().decode("utf-8", errors="replace")
    found = {"results.csv": diff_results(committed, (fresh / "results.csv").read_text())}
    for name in ("results.json", "README.md", "index.html"):
        old = (board_dir / name).read_bytes().decode("utf-8", errors="replace")
        new = (fresh / name).read_text()
        found[name] = []
        if "\r" in old:
            found[name].append(f"{name}: line endings: CR characters (CRLF), expected LF only")
            old = old.replace("\r\n", "\n")
        if old != new:
            # Split on \n only: str.splitlines() would take a form feed or U+2028 for one.
            delta = difflib.unified_diff(
                old.split("\n"), new.split("\n"), f"committed {name}", "regenerated", lineterm="", n=0
            )
            found[name] += [f"{name}: {ln}" for ln in delta if not ln.startswith(("---", "+++"))]
    for name, listed in found.items():
        old_b, new_b = (board_dir / name).read_bytes(), (fresh / name).read_bytes()
        if old_b != new_b and not listed:  # equal cell by cell, line by line: say where
            where = _first_difference(old_b, new_b)
            listed.append(f"{name}: not byte for byte what the code writes, {where}")
        problems += listed
    return problems
