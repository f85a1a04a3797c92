"""Small typed readers for TOML tables, so every bad value is reported with file and key."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import InputError

_MISSING = object()


def read_text_file(path: Path, what: str, error: type = InputError) -> str:
    """Text of a UTF-8 file; missing, unreadable, a folder or not UTF-8 is one line naming it."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(str(path), "", f"{what} not found") from None
    except IsADirectoryError:
        raise error(str(path), "", f"{what} is a folder, expected a file") from None
    except PermissionError:
        raise error(str(path), "", f"cannot read the {what}: permission denied") from None
    except UnicodeDecodeError as exc:
        raise error(str(path), "", f"{what} is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise error(str(path), "", f"cannot read the {what}: {exc.strerror or exc}") from None


def read_toml_file(path: Path, what: str, error: type = InputError) -> tuple[str, dict[str, Any]]:
    """``(text, table)`` of a TOML file, every failure one line naming the file."""
    text = read_text_file(path, what, error)
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(str(path), "", f"invalid TOML: {exc}") from None


class Table:
    """A TOML table with its file and key prefix, that remembers which keys were read.

    Parameters
    ----------
    data : dict
        The parsed table.
    source : str
        File name for messages.
    prefix : str
        Dotted key of this table inside the file ("" for the top level).
    error : type
        Exception class raised (a subclass of :class:`InputError`).
    """

    def __init__(self, data: dict[str, Any], source: str, prefix: str = "", error: type = InputError) -> None:
        self.data, self.source, self.prefix, self.error = data, source, prefix, error
        self._read: set[str] = set()

    def key(self, name: str) -> str:
        """Dotted key of ``name`` in this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def fail(self, name: str, problem: str, allowed: str | None = None) -> InputError:
        """Build (not raise) the error for key ``name``."""
        return self.error(self.source, self.key(name), problem, allowed)

    def has(self, name: str) -> bool:
        """Whether ``name`` is present."""
        return name in self.data

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """Value of ``name`` without type checks; required when no default is given."""
        self._read.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise self.fail(name, "missing required key")
            return default
        return self.data[name]

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        min: float | None = None,
        max: float | None = None,
        strict_min: bool = False,
    ) -> float:
        """A real number, optionally bounded (``strict_min`` makes the lower bound exclusive)."""
        v = self.raw(name, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(name, f"expected a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(name, f"expected a finite number, got {v!r}")
        low_bad = min is not None and (v <= min if strict_min else v < min)
        if low_bad or (max is not None and v > max):
            lo = "-inf" if min is None else f"{min:g}"
            hi = "inf" if max is None else f"{max:g}"
            bracket = "(" if strict_min else "["
            raise self.fail(name, f"value {v:g} out of range", f"{bracket}{lo}, {hi}]")
        return v

    def integer(self, name: str, default: Any = _MISSING, *, min: int | None = None) -> int:
        """An integer, optionally bounded below."""
        v = self.raw(name, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(name, f"expected an integer, got {type(v).__name__} {v!r}")
        if min is not None and v < min:
            raise self.fail(name, f"value {v} out of range", f">= {min}")
        return v

    def string(self, name: str, default: Any = _MISSING, *, choices: Iterable[str] | None = None) -> str:
        """A string, optionally one of ``choices``."""
        v = self.raw(name, default)
        if not isinstance(v, str):
            raise self.fail(name, f"expected a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in (choices := list(choices)):
            raise self.fail(name, f"unknown value {v!r}", ", ".join(choices))
        return v

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        """A boolean."""
        v = self.raw(name, default)
        if not isinstance(v, bool):
            raise self.fail(name, f"expected true or false, got {v!r}")
        return v

    def numbers(self, name: str, default: Any = _MISSING) -> list[float]:
        """A list of numbers."""
        v = self.raw(name, default)
        if not isinstance(v, list) or any(isinstance(e, bool) or not isinstance(e, int | float) for e in v):
            raise self.fail(name, f"expected a list of numbers, got {v!r}")
        if not all(math.isfinite(e) for e in v):
            raise self.fail(name, f"expected finite numbers, got {v!r}")
        return [float(e) for e in v]

    def table(self, name: str, default: Any = _MISSING) -> Table:
        """A sub-table."""
        v = self.raw(name, {} if default is _MISSING else default)
        if default is _MISSING and name not in self.data:
            raise self.fail(name, "missing required table")
        if not isinstance(v, dict):
            raise self.fail(name, f"expected a table, got {type(v).__name__}")
        return Table(v, self.source, self.key(name), self.error)

    def check_unknown(self, allowed: Iterable[str] | None = None) -> None:
        """Raise for the first key that was neither read nor listed in ``allowed``."""
        known = set(self._read) | set(allowed or ())
        for name in self.data:
            if name not in known:
                raise self.fail(name, "unknown key", ", ".join(sorted(known)) or "none")
