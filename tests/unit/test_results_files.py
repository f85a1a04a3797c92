"""Streaming results-file helpers (records, repair, external sort) and bounded task submission."""

from __future__ import annotations

import csv
import io
from concurrent.futures import Future
from pathlib import Path

from fddbench.score.results import iter_records, parse_record, repair_partial_line, sort_rows_file
from fddbench.study.campaign import executors as campaign

ROWS = [
    ["scenario", "run", "message"],
    ["b", "2", "plain"],
    ["a", "1", 'two\nlines, a "quote"'],
    ["a", "0", ""],
    ["b", "2", "replaces the first b,2"],
]


def _write(path: Path, rows: list[list[str]]) -> None:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    path.write_text(buf.getvalue())


def test_records_keep_quoted_newlines_and_offsets(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    _write(path, ROWS)
    records = list(iter_records(path))
    assert [parse_record(raw) for _, raw in records] == ROWS
    data = path.read_bytes()
    for offset, raw in records:
        assert data[offset : offset + len(raw)] == raw


def test_repair_drops_a_cut_record_even_inside_quotes(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    _write(path, ROWS)
    whole = path.read_bytes()
    cut = whole.index(b"two\n") + 4  # the kill came after the quoted newline
    path.write_bytes(whole[:cut])
    repair_partial_line(path)
    assert [parse_record(raw) for _, raw in iter_records(path)] == ROWS[:2]
    _write(path, ROWS)
    repair_partial_line(path)  # a whole file is left alone
    assert path.read_bytes() == whole


def test_sort_rows_file_orders_filters_and_keeps_the_last_duplicate(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    _write(path, [*ROWS, ["z", "9", "not in this campaign"]])

    def key(cells: list[str]) -> tuple[str, int] | None:
        return None if cells[0] == "z" else (cells[0], int(cells[1]))

    assert sort_rows_file(path, key) == 3
    with path.open(newline="") as fh:
        got = list(csv.reader(fh))
    assert got == [ROWS[0], ROWS[3], ROWS[2], ROWS[4]]


class _Pool:
    """Records submissions; futures complete only when the test says so."""

    def __init__(self) -> None:
        self.submitted: list[list[int]] = []

    def submit(self, fn, units) -> Future:
        self.submitted.append(units)
        return Future()


def test_top_up_keeps_a_bounded_number_in_flight() -> None:
    pool, futures = _Pool(), {}
    pending = {i: i * 10 for i in range(1000)}
    queue = campaign._batches(list(pending), 8)
    assert campaign._top_up(pool, futures, queue, pending, limit=8) is False  # more to come
    size = campaign.UNITS_PER_BATCH
    assert len(futures) == 8 and pool.submitted[0] == [i * 10 for i in range(size)]
    assert [u for batch in pool.submitted for u in batch] == [i * 10 for i in range(8 * size)]
    for fut in list(futures)[:3]:
        del futures[fut]
    campaign._top_up(pool, futures, queue, pending, limit=8)
    assert len(futures) == 8 and len(pool.submitted) == 11
    futures.clear()
    assert campaign._top_up(pool, futures, queue, pending, limit=1000) is True  # all submitted
    assert [u for batch in pool.submitted for u in batch] == [i * 10 for i in range(1000)]


def test_batches_cover_every_unit_once_in_order() -> None:
    """Full batches when there are enough units to keep twice the in-flight batches going,
    smaller ones (down to single units) for small campaigns."""
    for n, in_flight, size in [(1000, 8, campaign.UNITS_PER_BATCH), (40, 8, 2), (10, 8, 1), (0, 8, 1)]:
        batches = list(campaign._batches(list(range(n)), in_flight))
        assert [i for b in batches for i in b] == list(range(n))
        assert all(len(b) == size for b in batches[:-1]) and all(0 < len(b) <= size for b in batches)
    assert all(len(b) == 1 for b in campaign._batches(list(range(100)), 8, most=1))  # after a restart
