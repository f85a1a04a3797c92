"""Generating the leaderboard's files and checking that the committed ones are up to date."""

from __future__ import annotations

import csv
import difflib
import io
import json
import tempfile
from datetime import date
from pathlib import Path

from ..._version import __version__
from .compute import compute
from .render import _previous_date, render_csv, render_readme
from .suite import GENERATED_BY, RANK_RULE, Suite, inputs_hash


def generate(
    suite: Suite, out_dir: Path, jobs: int | None = None, date_from: Path | None = None, progress=None
) -> None:
    """Write ``results.csv``, ``results.json`` and ``README.md`` for ``suite`` into ``out_dir``.

    The "inputs last changed" date is kept from ``date_from`` (a README) while the inputs hash
    is unchanged, so regenerating unchanged inputs reproduces the files byte for byte.
    """
    rows, record = compute(suite, jobs, progress)
    digest = inputs_hash(suite)
    changed = _previous_date(date_from or out_dir / "README.md", digest) or date.today().isoformat()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.csv").write_text(render_csv(rows, suite.columns()))
    meta = {
        "generated_by": GENERATED_BY,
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
    (out_dir / "README.md").write_text(render_readme(suite, rows, digest, changed))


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
        for name in ("results.csv", "results.json", "README.md"):
            if not (board_dir / name).exists():
                problems.append(f"{board_dir / name}: missing (run `fddbench leaderboard`)")
        if problems:
            return problems
        committed = (board_dir / "results.csv").read_bytes().decode("utf-8", errors="replace")
        problems += diff_results(committed, (fresh / "results.csv").read_text())
        for name in ("results.json", "README.md"):
            old = (board_dir / name).read_bytes().decode("utf-8", errors="replace")
            new = (fresh / name).read_text()
            if "\r" in old:
                problems.append(f"{name}: line endings: CR characters (CRLF), expected LF only")
                old = old.replace("\r\n", "\n")
            if old != new:
                delta = difflib.unified_diff(
                    old.splitlines(), new.splitlines(), f"committed {name}", "regenerated", lineterm="", n=0
                )
                problems += [f"{name}: {ln}" for ln in delta if not ln.startswith(("---", "+++"))]
    return problems
