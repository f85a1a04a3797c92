"""A Sphinx directive that writes the CLI reference from the typer app itself.

``.. typer-cli::`` walks ``fddbench``'s command tree and gives each command a section with its
``--help`` text, so the reference cannot drift from the code. (typer vendors its own click, so
``sphinx-click`` does not recognise its commands.)
"""

from __future__ import annotations

from typing import Any

from docutils import nodes
from docutils.parsers.rst import Directive


def _commands(group: Any, ctx: Any, path: list[str]) -> list[tuple[list[str], Any, Any]]:
    """(path, command, context) of every command below ``group``, depth first, in name order."""
    out = []
    for name in sorted(group.list_commands(ctx)):
        cmd = group.get_command(ctx, name)
        if cmd is None or getattr(cmd, "hidden", False):
            continue
        sub = type(ctx)(cmd, info_name=name, parent=ctx)
        out.append(([*path, name], cmd, sub))
        if hasattr(cmd, "list_commands"):
            out.extend(_commands(cmd, sub, [*path, name]))
    return out


class TyperCli(Directive):
    """Every command of ``fddbench`` with its help text."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        import typer.main

        from fddbench.cli import app as app_module
        from fddbench.cli.app import main  # noqa: F401  (the commands register on import)

        for name in ("compare_cmd", "detectors_cmd", "export_cmd", "leaderboard_cmd", "list_cmd",
                     "plot_cmd", "run_cmd", "scaffold_cmd", "simulate_cmd", "sweep_cmd"):  # fmt: skip
            __import__(f"fddbench.cli.{name}")
        root = typer.main.get_command(app_module.app)
        ctx = root.make_context("fddbench", [], resilient_parsing=True)
        found: list[nodes.Node] = []
        for path, cmd, sub in _commands(root, ctx, ["fddbench"]):
            title = " ".join(path)
            section = nodes.section(ids=[nodes.make_id(title)])
            section += nodes.title(text=title)
            text = cmd.get_help(sub)
            section += nodes.literal_block(text, text)
            found.append(section)
        return found


def setup(app: Any) -> dict[str, Any]:
    """Register the directive."""
    app.add_directive("typer-cli", TyperCli)
    return {"parallel_read_safe": True}
