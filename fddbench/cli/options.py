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
