"""Tunings: reading, checking and building a detector's frozen tuning dataclass.

A tuning is a frozen dataclass with a default for every field. Values come from the defaults,
a tuning TOML file (``[params]``) and ``--set key=value`` overrides, each checked against the
field's type with one line naming the source, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

from ..errors import InputError


def tuning_fields(tuning_cls: type) -> dict[str, Any]:
    """Field name -> resolved type of a tuning dataclass."""
    hints = typing.get_type_hints(tuning_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(tuning_cls)}


def _type_name(tp: Any) -> str:
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(map(str, typing.get_args(tp)))
    return getattr(tp, "__name__", str(tp))


def literal_problem(tuning: Any) -> tuple[str, str] | None:
    """``(key, problem)`` for the first field whose value is not one of its ``Literal`` type's."""
    for name, tp in tuning_fields(type(tuning)).items():
        if typing.get_origin(tp) is typing.Literal:
            allowed = typing.get_args(tp)
            value = getattr(tuning, name)
            if value not in allowed:
                return name, f"{value!r} is not one of {', '.join(map(str, allowed))}"
    return None


def _finite(value: Any, source: str, key: str) -> Any:
    """``value`` unchanged, unless it is (or holds) a NaN or an infinity."""
    items = value if isinstance(value, tuple) else (value,)
    if any(isinstance(v, float) and not math.isfinite(v) for v in items):
        raise InputError(source, key, f"expected a finite number, got {value!r}")
    return value


def coerce_value(tuning_cls: type, key: str, value: Any, source: str) -> Any:
    """Check/convert ``value`` for field ``key``; strings (from ``--set``) are parsed."""
    fields_ = tuning_fields(tuning_cls)
    if key not in fields_:
        raise InputError(source, key, f"unknown tuning key for {tuning_cls.__qualname__}", ", ".join(fields_))
    tp = fields_[key]
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        if value in typing.get_args(tp):
            return value
        raise InputError(source, key, f"{value!r} is not allowed", ", ".join(map(str, typing.get_args(tp))))
    try:
        if isinstance(value, str) and tp is not str:
            if tp is bool:
                if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(value)
                return value.lower() in ("true", "1", "yes")
            if origin is tuple:
                parts = [p for p in value.strip("()[]").split(",") if p.strip()]
                return _finite(tuple(float(p) for p in parts), source, key)
            return _finite(tp(value), source, key)
        if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
            return _finite(float(value), source, key)
        if tp is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if tp is bool and isinstance(value, bool):
            return value
        if tp is str and isinstance(value, str):
            return value
        if origin is tuple and isinstance(value, list | tuple):
            return _finite(tuple(float(v) for v in value), source, key)
    except (TypeError, ValueError):
        pass
    raise InputError(source, key, f"expected {_type_name(tp)}, got {value!r}")


def make_tuning(tuning_cls: type, values: dict[str, Any], source: str) -> Any:
    """Build a tuning from defaults plus ``values`` (checked key by key)."""
    coerced = {k: coerce_value(tuning_cls, k, v, source) for k, v in values.items()}
    tuning = tuning_cls(**coerced)
    validate = getattr(tuning, "validate", None)
    problem = literal_problem(tuning) or (validate() if validate is not None else None)
    if problem:
        key, msg = problem
        raise InputError(source, key, msg)
    return tuning


def read_tuning_file(path: Path) -> tuple[str | None, str, dict[str, Any]]:
    """Read a tuning TOML: ``(detector id or None, description, params)``."""
    from ..sim.toml_tables import read_toml_file

    _, data = read_toml_file(path, "tuning file")
    if not data.get("params"):
        raise InputError(str(path), "params", "the tuning file sets no parameter", "a [params] table")
    unknown = set(data) - {"detector", "description", "params"}
    if unknown:
        raise InputError(str(path), sorted(unknown)[0], "unknown key", "detector, description, params")
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise InputError(str(path), "params", "expected a table")
    return data.get("detector"), str(data.get("description", "")), params
