"""Shared fixtures: scenario files written from dictionaries."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest

from fddbench.sim.scenario import builtin_scenarios


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(e)}" for k, e in v.items()) + " }"
    return repr(v)


def to_toml(data: dict[str, Any]) -> str:
    """Serialise a two-level table (what scenario files use) to TOML text."""
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def builtin_data(sid: str) -> dict[str, Any]:
    """Parsed contents of a built-in scenario file."""
    return tomllib.loads(builtin_scenarios()[sid].read_text())


@pytest.fixture
def scenario_file(tmp_path: Path):
    """Factory: ``scenario_file(base_id, {table: {key: value}}, drop=[...]) -> Path``."""

    def make(
        base: str = "addsafe-disconnection", changes: dict | None = None, drop=(), replace_tables=()
    ) -> Path:
        data = copy.deepcopy(builtin_data(base))
        for k, v in (changes or {}).items():
            if isinstance(v, dict) and isinstance(data.get(k), dict) and k not in replace_tables:
                data[k].update(v)
            else:
                data[k] = v
        for dotted in drop:
            parts = dotted.split(".")
            target = data
            for p in parts[:-1]:
                target = target[p]
            target.pop(parts[-1])
        path = tmp_path / f"{base}-custom.toml"
        path.write_text(to_toml(data))
        return path

    return make
