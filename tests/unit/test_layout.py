"""The package layout: the plugin API is one module, and stages import downwards only."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import fddbench

PACKAGE = Path(fddbench.__file__).resolve().parent

PLUGIN_NAMES = [
    "Detector",
    "DetectorOutput",
    "FlightSample",
    "NominalModel",
    "Observations",
    "StreamingDetector",
    "band_alarm",
    "initial_state",
    "persistence_samples",
    "persistent",
]

# What each stage may not import (stages import downwards only).
FORBIDDEN = {
    "sim": ("study", "cli", "score", "detect"),
    "plant": ("study", "cli", "score", "detect", "sim"),
    "score": ("study", "cli", "detect"),
    "detect": ("study", "cli"),
    "estimation": ("study", "cli", "score", "detect"),
}


def test_plugin_api_is_one_module() -> None:
    # A fresh interpreter, so nothing imported by another test makes the names appear.
    code = "from fddbench.detector import " + ", ".join(PLUGIN_NAMES)
    subprocess.run([sys.executable, "-c", code], check=True)
    import fddbench.detector as api

    assert sorted(api.__all__) == sorted(PLUGIN_NAMES)


def _imported_stages(path: Path, root: Path = PACKAGE) -> set[str]:
    """Top-level ``fddbench`` sub-packages a module under ``root`` imports (relative or absolute)."""
    rel = path.relative_to(root).with_suffix("").parts
    package = ["fddbench", *rel[:-1]]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = [*base, *(node.module.split(".") if node.module else [])]
                if node.module is None:
                    names = [".".join([*target, a.name]) for a in node.names]
                else:
                    names = [".".join(target)]
            elif node.module:
                names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[0] == "fddbench" and len(parts) > 1:
                found.add(parts[1])
    return found


@pytest.mark.parametrize("stage", sorted(FORBIDDEN))
def test_stages_import_downwards_only(stage: str) -> None:
    bad = []
    for path in sorted((PACKAGE / stage).rglob("*.py")):
        wrong = _imported_stages(path) & set(FORBIDDEN[stage])
        if wrong:
            bad.append(f"{path.relative_to(PACKAGE)} imports {sorted(wrong)}")
    assert not bad, bad


def test_layout_checker_sees_relative_imports(tmp_path: Path) -> None:
    # The checker itself must catch a violation, or the test above proves nothing.
    (tmp_path / "sim").mkdir()
    probe = tmp_path / "sim" / "probe.py"
    probe.write_text("from ..study import campaign\nfrom ..score.metrics import x\nimport fddbench.cli\n")
    assert _imported_stages(probe, tmp_path) == {"study", "score", "cli"}


def test_top_level_namespace_is_the_user_api() -> None:
    for name in fddbench.__all__:
        assert getattr(fddbench, name) is not None
    assert callable(fddbench.run_campaign)
    assert callable(fddbench.load_scenario)


def test_every_subpackage_is_listed_for_the_wheel() -> None:
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(root).parts)
        for p in (root / "fddbench").rglob("__init__.py")
        if "__pycache__" not in p.parts
    }
    assert found <= listed, f"add to pyproject [tool.setuptools] packages: {sorted(found - listed)}"
