"""The package layout: the plugin API is one module, and stages import downwards only."""

from __future__ import annotations

import ast
import re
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
    "band_indicator",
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
    "study/campaign": ("cli",),
    "study/leaderboard": ("cli",),
    "study/plots": ("cli",),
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


def test_the_plugin_api_is_exactly_the_documented_one() -> None:
    import fddbench.detector as api

    page = (PACKAGE.parent / "docs" / "reference" / "plugin-api.rst").read_text()
    documented = set(re.findall(r"^\.\. auto(?:class|function):: (\w+)", page, flags=re.M))
    assert documented == set(api.__all__)


#: The built-in detectors are harness code: the plugin API, and the compiled filter kernels and
#: plant functions they share with the figures; never the stages that hold trials or rows.
BUILTIN_MAY_IMPORT = {"detector", "estimation", "plant"}


def test_built_in_detectors_import_only_the_plugin_api_and_the_kernels() -> None:
    bad = []
    paths = sorted((PACKAGE.parent / "detectors").glob("*.py"))
    siblings = {p.stem for p in paths}  # `from .ekf import EKF`: one built-in extends another
    for path in paths:
        wrong = _imported_stages(path, PACKAGE.parent / "detectors") - BUILTIN_MAY_IMPORT - siblings
        if wrong:
            bad.append(f"detectors/{path.name} imports fddbench.{sorted(wrong)}")
    assert not bad, bad


#: Modules allowed past the size limit: compiled kernels (explicit loops) only.
LONG_MODULES = {"estimation/kernels.py", "plant/kernels.py"}
MAX_MODULE_LINES = 550


def test_no_module_holds_several_jobs() -> None:
    long = [
        f"{p.relative_to(PACKAGE)}: {n} lines"
        for p in sorted(PACKAGE.rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
        and str(p.relative_to(PACKAGE)) not in LONG_MODULES
    ]
    assert not long, long
