"""Progress of a campaign on stderr: a bar on a terminal, a line every few seconds in a log."""

from __future__ import annotations

import sys
from typing import Any


class Progress:
    """Progress on stderr fed by ``progress(done, total)`` callbacks; silent when quiet.

    On a terminal: a rich bar with the rate and the time left. Otherwise (CI logs, pipes): one
    line every ``every_s`` seconds and one at the end, e.g.
    ``runs: 120/400 (30 %), 12.3 runs/s, 23 s left``. One instance can follow several campaigns
    in a row: a display closes when ``done == total``.
    """

    def __init__(self, label: str, quiet: bool = False, every_s: float = 5.0, stream: Any = None) -> None:
        self.label, self.quiet, self.every_s = label, quiet, every_s
        self.stream = stream if stream is not None else sys.stderr
        self._bar: Any = None
        self._task: Any = None
        self._t0 = self._last_line = 0.0
        self._open = False

    def _tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        import time

        now = time.monotonic()
        if not self._open:
            self._open, self._t0, self._last_line = True, now, now
            if self._tty():
                from rich.console import Console
                from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
                from rich.progress import Progress as RichProgress

                self._bar = RichProgress(
                    TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    console=Console(file=self.stream), transient=False,
                )  # fmt: skip
                self._bar.start()
                self._task = self._bar.add_task(self.label, total=total)
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total)
        elif now - self._last_line >= self.every_s or done >= total:
            self._last_line = now
            self.stream.write(self.line(done, total, now - self._t0) + "\n")
            self.stream.flush()
        if done >= total:
            self.close()

    def line(self, done: int, total: int, elapsed_s: float) -> str:
        """``label: done/total (pct), rate/s, time left`` for a log."""
        rate = done / elapsed_s if elapsed_s > 0 else 0.0
        left = (total - done) / rate if rate > 0 else float("nan")
        pct = 100.0 * done / total if total else 100.0
        eta = f"{left:.0f} s left" if left == left else "time left unknown"
        return f"{self.label}: {done}/{total} ({pct:.0f} %), {rate:.1f}/s, {eta}"

    def close(self) -> None:
        """Close an open display (after an error, too)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        self._open = False
