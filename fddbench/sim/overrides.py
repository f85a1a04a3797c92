"""Scenario references with overridden keys: ``ID[key=value,...]``, for robustness studies.

``addsafe-disconnection[sensor.position_noise_m=4e-5]`` is the scenario with that key of its
TOML file set to that value before validation, so every key and value is checked exactly as in
a file (one line naming the key and what is allowed). Values are TOML literals (``4e-5``,
``true``, ``"text"``); a bare word is text. The reference is the scenario's id: workers rebuild
it from the base file's text and the overrides the id carries, on any machine.
"""

from __future__ import annotations

import copy
import re
import tomllib
from typing import Any

from ..errors import ScenarioError

_REF = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<body>[^\[\]]*)\]$")
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")

Overrides = tuple[tuple[str, str], ...]


def split_ref(ref: str) -> tuple[str, Overrides]:
    """``(base reference, overrides)`` of ``ref``; no overrides when it has no ``[...]``.

    Raises
    ------
    ScenarioError
        For an item that is not ``key=value`` or a key that is not dotted names.
    """
    m = _REF.match(str(ref))
    if not m:
        return str(ref), ()
    items: list[tuple[str, str]] = []
    for part in m.group("body").split(","):
        key, sep, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not _KEY.match(key) or not value:
            raise ScenarioError(
                str(ref),
                part,
                "expected key=value (a dotted scenario key)",
                "e.g. sensor.position_noise_m=4e-5",
            )
        items.append((key, value))
    return m.group("base"), tuple(items)


def format_ref(base: str, overrides: Overrides) -> str:
    """The reference of ``base`` with ``overrides`` (``base`` itself when there are none)."""
    return base if not overrides else base + "[" + ",".join(f"{k}={v}" for k, v in overrides) + "]"


def parse_value(text: str) -> Any:
    """A TOML literal (number, boolean, quoted string, array); a bare word as text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: Overrides, source: str) -> dict[str, Any]:
    """A copy of a scenario's TOML tables with each dotted key set (tables made as needed).

    Raises
    ------
    ScenarioError
        When a key goes through a value that is not a table.
    """
    out = copy.deepcopy(data)
    for key, value in overrides:
        *tables, last = key.split(".")
        node = out
        for i, name in enumerate(tables):
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise ScenarioError(
                    source, ".".join(tables[: i + 1]), "is a value, not a table: cannot set " + key
                )
        node[last] = parse_value(value)
    return out
