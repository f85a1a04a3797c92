"""Parsing helpers shared by commands: ``--set key=value``."""

from __future__ import annotations

from ..errors import InputError


def parse_sets(items: list[str] | None, option: str = "--set") -> dict[str, str]:
    """``["key=value", ...]`` -> ``{key: value}`` (values stay strings; the tuning coerces them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(option, item, "expected key=value")
        out[key.strip()] = value.strip()
    return out


class Progress:
    """A progress bar on stderr fed by ``progress(done, total)`` callbacks; silent when quiet.

    One instance can follow several campaigns in a row: the bar closes when ``done == total``.
    """

    def __init__(self, label: str, quiet: bool = False) -> None:
        self.label, self.quiet = label, quiet
        self._bar = None
        self._last = 0

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        import sys

        import typer

        if self._bar is None:
            self._bar = typer.progressbar(length=total, label=self.label, file=sys.stderr, show_pos=True)
            self._bar.__enter__()
            self._last = 0
        self._bar.update(done - self._last)
        self._last = done
        if done >= total:
            self.close()

    def close(self) -> None:
        """Close an open bar (after an error, too)."""
        if self._bar is not None:
            self._bar.__exit__(None, None, None)
            self._bar = None
