"""Rendering the leaderboard: ``results.csv``, ``results.json`` and the README's tables."""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..._version import __version__
from ...sim.scenario import load_scenario
from .suite import RANK_RULE, Suite


def render_csv(rows: list[dict[str, str]], columns: tuple[tuple[str, str], ...]) -> str:
    """``results.csv`` text: a header and the rows, nothing else (``pandas.read_csv`` loads it)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [n for n, _ in columns]
    w.writerow(names)
    for r in rows:
        w.writerow([r.get(n, "") for n in names])
    return buf.getvalue()


SUITE_FORMAT = """\
## The suite file

A suite is a TOML file; `fddbench leaderboard --suite FILE --out DIR` runs it and writes
`results.csv`, `results.json`, `README.md` and `index.html` into `DIR` (default: the suite's
folder). It never overwrites a file it did not generate: an existing `README.md` of yours stays,
and the command says so in one line. Keys:

| key | meaning | default |
|---|---|---|
| `description` | one paragraph, shown at the top | required |
| `scenarios` | scenario ids or TOML files, evaluated | required |
| `runs` | Monte Carlo runs per scenario | required |
| `seed` | master seed | required |
| `contenders` | `"builtin"` (every built-in detector with each shipped tuning), or a list of `[[contenders]]` tables with `detector` (an id or `path/to/file.py:Class`) and optional `tuning` | `"builtin"` |
| `false_alarm_budget` | share of fault-free calibration runs allowed to alarm; ranking is at this budget | 0.01 |
| `tradeoff_budgets` | more budgets whose detection rates are shown | [0.01, 0.05, 0.1] |
| `calibration_runs` | fault-free runs, pooled, that thresholds are set on (at least 10 / budget) | 1000 |
| `calibration_scenarios` | fault-free scenarios to calibrate on instead of the evaluated scenarios' fault-free twins | the twins |
| `[scoring]` | `merge_gap_s`, `post_window_s` over every scenario's own | the scenarios' |

```toml
description = "My detector against the built-ins on the paper's disconnection"
scenarios = ["addsafe-disconnection", "addsafe-nominal"]
runs = 30
seed = 1
[[contenders]]
detector = "aekf"
[[contenders]]
detector = "plugins/my_detector.py:MyDetector"
tuning = "plugins/my_tuning.toml"
```
"""


def render_readme(
    suite: Suite,
    rows: list[dict[str, str]],
    digest: str,
    changed: str,
    confusion: dict[str, list[list[Any]]] | None = None,
) -> str:
    """``README.md`` text: the headline table, a link to the page, the suite format."""
    from .page import headline_markdown, isolation_markdown

    b = f"{suite.false_alarm_budget:g}"
    twins = suite.twins()
    per_twin = suite.calibration_runs_per_twin()
    duration = float(np.mean([load_scenario(t).duration_s for t in twins]))
    per_hour = -math.log1p(-suite.false_alarm_budget) / (duration / 3600.0)
    lines = [
        f"<!-- {suite.generated_by()}. CI fails when it is stale: `fddbench leaderboard --check`. -->",
        "# fddbench leaderboard",
        "",
        suite.description,
        "",
        "**[The full leaderboard page](index.html)** (open it in a browser): the heatmap of every "
        "contender on every scenario, the trade-off curves, and every table, sortable.",
        "",
        f"- fddbench {__version__}; suite `{suite.label}`: {suite.runs} runs per scenario, "
        f"master seed {suite.seed}, {len(suite.contenders)} contenders (detector=tuning); contenders "
        "whose resolved parameters are identical run once and are listed with their aliases.",
        f"- Inputs last changed: {changed} (inputs hash `{digest}`: suite, scenarios, tunings, "
        "detector code, version).",
        f"- **False-alarm budget {b}**: each contender's threshold on its `indicator` is set so that "
        f"at most a share {b} of the fault-free calibration runs alarm ({per_twin} runs of each of "
        f"{len(twins)} fault-free flight conditions, never the evaluation's; {per_hour:.2g} false "
        f"alarms per flight hour for {duration:g} s runs), and its evaluation runs are re-scored at "
        'that threshold. "FA runs held out" is the share of runs never used to set a threshold '
        "that alarm at it.",
        "- Every run counts: a failed run (`error`, `timeout`, `crashed`) is a miss and a "
        "false-alarm run; a `diverged` run is scored on its samples before the divergence.",
        f"- {RANK_RULE[0].upper()}{RANK_RULE[1:]}. A rank marked `=` is shared: a tie.",
        "- Intervals are 95 % (Wilson for rates). Definitions: `docs/results.md`; how the "
        "leaderboard is made: `docs/leaderboard.md`. Scores are computed by CI from the code; "
        "contributors submit detectors, not numbers.",
        "- Per-sample cost of each contender (measured, so machine-dependent and not checked): "
        "[cost.md](cost.md).",
        "",
        f"## Headline: all fault scenarios, at false-alarm budget {b}",
        "",
        *headline_markdown(suite, rows),
        "",
        *_isolation_section(suite, isolation_markdown(suite, rows, confusion or {})),
        SUITE_FORMAT,
    ]
    return "\n".join(lines)


def _isolation_section(suite: Suite, table: list[str]) -> list[str]:
    if not table:
        return []
    b = f"{suite.false_alarm_budget:g}"
    return [
        f"## Isolation: naming the fault, at false-alarm budget {b}",
        "",
        "Contenders that name a fault kind, ranked by the share of their fault runs detected at the "
        "budget whose first label at or after the detection is the scenario's kind; per kind: right "
        "/ detected runs.",
        "",
        *table,
        "",
    ]


def _previous_date(readme: Path, digest: str) -> str | None:
    if not readme.exists():
        return None
    m = re.search(r"Inputs last changed: (\d{4}-\d{2}-\d{2}) \(inputs hash `([0-9a-f]+)`", readme.read_text())
    return m.group(1) if m and m.group(2) == digest else None
