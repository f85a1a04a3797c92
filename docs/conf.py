"""Sphinx configuration of the fddbench docs site (built by CI with warnings as errors)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

from fddbench._version import __version__  # noqa: E402

project = "fddbench"
author = "the fddbench developers"
copyright = "2026, the fddbench developers"
release = version = __version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "typer_cli",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "figures/*.csv"]
html_theme = "pydata_sphinx_theme"
html_title = f"fddbench {__version__}"
html_theme_options = {"navigation_with_keys": False, "header_links_before_dropdown": 3}

myst_heading_anchors = 3
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
autodoc_typehints = "none"
autodoc_member_order = "bysource"
suppress_warnings = ["myst.xref_missing"]
intersphinx_mapping = {
    "python": ("https://docs.python.org/3", None),
}
intersphinx_disabled_reftypes = ["*"]
# No network at build time: intersphinx would try to fetch; keep it off.
intersphinx_mapping = {}
