"""Every ```python block of the READMEs runs as written (in a scratch folder), so none can rot."""

from __future__ import annotations

import os
import re
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
READMES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "detectors" / "README.md",
           *sorted((ROOT / "docs").glob("*.md"))]  # fmt: skip


def _blocks() -> list[tuple[str, int, str]]:
    out = []
    for path in READMES:
        text = path.read_text()
        for m in re.finditer(r"```python\n(.*?)```", text, flags=re.S):
            out.append((path.name, text[: m.start()].count("\n") + 1, m.group(1)))
    return out


def test_there_are_python_blocks() -> None:
    assert any(name == "README.md" for name, _, _ in _blocks())


@pytest.mark.parametrize(("name", "line", "code"), _blocks(), ids=lambda v: str(v)[:30])
def test_python_block_runs(name: str, line: int, code: str, tmp_path: Path) -> None:
    cwd = os.getcwd()
    os.chdir(tmp_path)
    # A module of its own, as a plugin file is: dataclasses look their class's module up.
    module = types.ModuleType("__readme__")
    sys.modules[module.__name__] = module
    try:
        exec(compile(code, f"{name}:{line}", "exec"), module.__dict__)
    finally:
        os.chdir(cwd)
        del sys.modules[module.__name__]
