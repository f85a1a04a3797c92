"""Typer application and the error boundary shared by every command."""

from __future__ import annotations

import errno
import sys

import typer

try:  # recent typer vendors click; older ones use the click package
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - depends on the typer version
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

from ..errors import InputError

app = typer.Typer(
    name="fddbench",
    help="Benchmark harness for model-based fault detection of flight-control actuators.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain help: rich markup would eat "[s]" in option help and show flags as "--flag <bool>".
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        from .._version import __version__

        typer.echo(f"fddbench {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Benchmark harness for model-based fault detection of flight-control actuators."""


_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG)


def main() -> None:
    """Entry point: bad input is one line on stderr and exit code 2, never a traceback."""
    from . import (  # noqa: F401  (registers the commands)
        compare_cmd,
        detectors_cmd,
        export_cmd,
        leaderboard_cmd,
        list_cmd,
        plot_cmd,
        replay_cmd,
        report_cmd,
        run_cmd,
        scaffold_cmd,
        simulate_cmd,
        sweep_cmd,
    )

    try:
        code = app(standalone_mode=False, prog_name="fddbench")
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except click_exceptions.NoArgsIsHelpError as err:
        # Rich help is printed while the error is built; plain help comes back as its message.
        if err.format_message().strip():
            print(err.format_message())
        sys.exit(0)
    except click_exceptions.ClickException as err:
        # One line, like our own input errors, instead of click's usage panel.
        ctx = getattr(err, "ctx", None)
        where = f" ({ctx.command_path})" if ctx is not None else ""
        print(f"error{where}: {err.format_message()}", file=sys.stderr)
        sys.exit(err.exit_code)
    except typer.Abort:
        print("aborted", file=sys.stderr)
        sys.exit(130)
    except OSError as err:
        if err.errno not in _WRITE_ERRNOS:
            raise
        # A full disk (or quota, or read-only filesystem) wherever it strikes: one line.
        where = f"{err.filename}: " if err.filename else ""
        print(f"error: {where}cannot write: {err.strerror}; what was written before is kept", file=sys.stderr)
        sys.exit(2)
    sys.exit(code if isinstance(code, int) else 0)
