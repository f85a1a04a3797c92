"""The web pages in a real browser: Debian's Chromium driven by Playwright (system binary).

Each page must load with no console error and no network request, show the numbers of the files
it was made from, sort a table on a header click, and render every figure. A screenshot of each
page is kept in the test's temporary folder. Skipped only when no browser is installed, never in
CI (``FDDBENCH_REQUIRE_BROWSER=1``, set by ``.ci/run``, turns the skip into a failure).
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip


def _browser_path() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.fixture(scope="module")
def browser():
    exe = _browser_path()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None  # type: ignore[assignment]
    if exe is None or sync_playwright is None:
        missing = "no Chromium on PATH" if exe is None else "playwright is not installed"
        if os.environ.get("FDDBENCH_REQUIRE_BROWSER"):
            pytest.fail(
                f"the page tests need a browser: {missing} (apt-get install chromium; pip install playwright)"
            )
        pytest.skip(f"{missing}: apt-get install chromium, pip install playwright")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=ARGS, headless=True)
        yield b
        b.close()


def _open(browser, path: Path, shot: Path):
    """The page at ``path``, with what it logged and requested; a full-page screenshot taken."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    requests: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    url = path.resolve().as_uri()
    page.goto(url)
    page.wait_for_load_state("load")
    page.screenshot(path=str(shot), full_page=True)
    assert shot.stat().st_size > 10_000
    assert errors == [], errors
    assert requests == [url], requests  # the page itself and nothing else
    return page


def _figures_render(page) -> int:
    sizes = page.eval_on_selector_all(
        "svg", "els => els.map(e => [e.getBoundingClientRect().width, e.getBoundingClientRect().height, "
        "e.querySelectorAll('circle,rect,polyline,line,path').length])",
    )  # fmt: skip
    assert sizes, "no figure on the page"
    for w, h, marks in sizes:
        assert w > 50 and h > 20 and marks > 0, (w, h, marks)
    return len(sizes)


def _column(page, table: str, col: int) -> list[str]:
    return page.eval_on_selector_all(
        f"#{table} tbody tr", f"rows => rows.map(r => r.cells[{col}].textContent)"
    )


def _sorts(page, table: str, col: int) -> None:
    """A click on the header sorts by its numbers, ascending, then a second click descending."""
    header = page.locator(f"#{table} thead th").nth(col)
    values = f"rows => rows.map(r => r.cells[{col}].getAttribute('data-v'))"

    def keys() -> list[float]:
        got = page.eval_on_selector_all(f"#{table} tbody tr", values)
        return [float(v) for v in got if v not in (None, "")]

    before = _column(page, table, 1)
    header.click()
    assert header.get_attribute("aria-sort") == "ascending"
    up = keys()
    assert up == sorted(up)
    header.click()
    assert header.get_attribute("aria-sort") == "descending"
    down = keys()
    assert down == sorted(down, reverse=True)
    assert sorted(_column(page, table, 1)) == sorted(before)  # the same rows, reordered


def test_the_leaderboard_page(browser, tmp_path: Path) -> None:
    page = _open(browser, ROOT / "leaderboard" / "index.html", tmp_path / "leaderboard.png")
    with (ROOT / "leaderboard" / "results.csv").open() as fh:
        overall = [r for r in csv.DictReader(fh) if r["scenario"] == "overall"]
    names = [n.split(" (= ")[0] for n in _column(page, "headline-table", 1)]
    assert names == [r["contender"] for r in overall]
    assert page.locator("#headline-table thead th").count() <= 6
    shown = _column(page, "headline-table", 2)
    for row, text in zip(overall, shown, strict=True):
        assert text.startswith(f"{row['detection_rate_at_budget']} [{row['detection_rate_at_budget_lo']}, ")
    ranks = [r["rank"] for r in overall]
    for row, text in zip(overall, _column(page, "headline-table", 0), strict=True):
        assert text == row["rank"] + ("=" if ranks.count(row["rank"]) > 1 else "")
    _sorts(page, "headline-table", 2)
    _sorts(page, "table-addsafe-disconnection", 3)
    assert _figures_render(page) >= 3  # the heatmap, the legend, a trade-off chart per scenario
    page.close()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    from fddbench import run_campaign

    out = tmp_path_factory.mktemp("report") / "run"
    run_campaign(
        ["ekf", "aekf"], ["addsafe-disconnection", "addsafe-nominal"], runs=3, seed=3, jobs=1, out=out
    )
    return out


def test_a_report_page(browser, run_folder: Path, tmp_path: Path) -> None:
    from fddbench.report.folder import write_report

    target = write_report(run_folder, tmp_path / "report.html")
    page = _open(browser, target, tmp_path / "report.png")
    summary = pd.read_csv(run_folder / "summary.csv")
    assert _column(page, "summary-table", 1) == list(summary["contender"])
    shown = _column(page, "summary-table", 4)
    for rate, text in zip(summary["detection_rate"], shown, strict=True):
        assert text == "-" if pd.isna(rate) else text.startswith(f"{rate:.3f}")
    _sorts(page, "summary-table", 5)
    assert _figures_render(page) >= 2
    assert "What ran" in page.content() and "fddbench" in page.title()
    page.close()
