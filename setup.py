"""Install-time build of the ahead-of-time compiled kernels (``fddbench/aot.py``); optional.

Everything else about the package is in ``pyproject.toml``. When the kernels cannot be
compiled here (no C compiler, no numba in the build environment, ``FDDBENCH_AOT=0``), the
install goes on without them and fddbench compiles the kernels with numba's JIT on first use.
"""

from __future__ import annotations

import os
import sys

from setuptools import setup
from setuptools.command.build_ext import build_ext

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def aot_extensions() -> list:
    """numba.pycc's extensions for the kernels, or none (with a warning) if they cannot be made."""
    if os.environ.get("FDDBENCH_AOT", "1") == "0":
        return []
    try:
        from fddbench.aot import extensions

        exts = extensions()
    except Exception as exc:  # the JIT is the fallback: never fail the install for this
        print(f"fddbench: ahead-of-time kernels skipped ({type(exc).__name__}: {exc})", file=sys.stderr)
        return []
    for ext in exts:
        # Optional: an extension that failed to build is not copied into an editable install
        # (setuptools copies every non-optional one, and fails on the missing file).
        ext.optional = True
    return exts


class OptionalBuildExt(build_ext):
    """Compile pycc's object files before linking; a failure skips that extension only."""

    def build_extension(self, ext) -> None:  # type: ignore[no-untyped-def]
        try:
            prepare = getattr(ext, "_prepare_object_files", None)
            if prepare is not None:  # pycc's LLVM step (its own build_ext does this)
                prepare(self)
            super().build_extension(ext)
        except Exception as exc:
            print(f"fddbench: {ext.name} not built ({type(exc).__name__}: {exc}); "
                  "its kernels will be compiled on first use", file=sys.stderr)  # fmt: skip


setup(ext_modules=aot_extensions(), cmdclass={"build_ext": OptionalBuildExt})
