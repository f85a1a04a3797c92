"""Ahead-of-time compiled copies of the hot kernels, built when fddbench is installed.

Why: with an empty numba cache, the first ``fddbench run`` spent ~5 s compiling the filter in
the detector sandbox and ~1 s compiling the plant before its first trial. ``pip install``
(``setup.py``) now compiles the same Python sources with ``numba.pycc`` into three extension
modules, ``fddbench._aot_filters``, ``fddbench._aot_truth`` and ``fddbench._aot_plant``, for
this machine's processor (its vector instructions: the lockstep plant runs 4 trials per AVX2
instruction where pycc's generic target would give 2). At run time, :func:`kernel`
returns the compiled copy of a kernel when

- the extension was built from the kernel sources now on disk, on a processor with the same
  instruction set (a fingerprint of those files and of the processor's flags is compiled into
  it: an edited kernel, or a copy of the installed tree on another processor, uses numba's
  JIT until the next install),
- every argument has the exact type the copy was compiled for (float64 C-contiguous writable
  arrays, ...; anything else goes to the JIT, which specialises as usual), and
- the environment variable ``FDDBENCH_AOT`` is not ``0``;

otherwise it returns the JIT dispatcher. Both are the same code compiled by the same compiler
with the same error model, so their outputs are identical bit for bit (a test holds them to
it). Importing this module does not import numba.
"""

from __future__ import annotations

import hashlib
import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

#: Environment variable: ``0`` makes :func:`kernel` always return the JIT dispatcher.
ENV_SWITCH = "FDDBENCH_AOT"

_PACKAGE = Path(__file__).resolve().parent

#: The sources compiled into the extensions (the kernels and the constants they inline).
SOURCES = (
    "plant/kernels.py",
    "plant/elementary.py",
    "plant/lanes.py",
    "plant/realistic.py",
    "plant/realistic_lanes.py",
    "plant/params.py",
    "sim/kernels.py",
    "estimation/kernels.py",
    "estimation/lanes.py",
    "defaults.py",
    "estimation/unscented.py",
    "estimation/bounds.py",
    "estimation/signature_kernels.py",
    "score/kernels.py",
    "score/layout.py",
)

# Argument kinds: numba type of the compiled copy, and the check of a Python value against it.
_KINDS: dict[str, str] = {
    "a1": "f8[::1]",
    "a2": "f8[:,::1]",
    "a3": "f8[:,:,::1]",
    "m1": "b1[::1]",
    "m2": "b1[:,::1]",
    "l1": "i8[::1]",
    "l2": "i8[:,::1]",
    "f": "f8",
    "i": "i8",
    "b": "b1",
}
_ARRAY_KINDS = {
    "a1": (np.dtype(np.float64), 1),
    "a2": (np.dtype(np.float64), 2),
    "a3": (np.dtype(np.float64), 3),
    "m1": (np.dtype(np.bool_), 1),
    "m2": (np.dtype(np.bool_), 2),
    "l1": (np.dtype(np.int64), 1),
    "l2": (np.dtype(np.int64), 2),
}


@dataclass(frozen=True)
class Export:
    """One compiled kernel: its JIT dispatcher (``module:attr``), argument kinds and result."""

    name: str
    jit: str
    args: tuple[str, ...]
    returns: str

    @property
    def signature(self) -> str:
        """The numba signature string the extension is compiled for."""
        return f"{self.returns}({', '.join(_KINDS[a] for a in self.args)})"


_FILTER_ARGS = "a1 a1 a1 a1 a1 f f i a1 f a1 a2 b i f f f f f i i b i i"
_FILTER_LANES_ARGS = "a2 a2 a2 a2 a2 a1 a1 i a2 a1 a2 a3 b i f f f f f i i b i i"
_PLANT_ARGS = "a1 i f a1 a1 f f a1 a1 a1 a1 a1 m1 a1 a1 a1 a1 a1 m1"
_LANES_ARGS = "a2 i a1 a2 a2 a1 a1 a2 a2 a2 a2 a2 m2 a2 a2 a2 a2 a2 m2"
_REALISTIC_ARGS = _PLANT_ARGS + " a1"

#: Extension name -> (numba error model, kernels). The filters run with numpy's error model (a
#: division by zero gives inf / nan, caught by the filters' finite check), the plant with
#: Python's (a truth simulation that divides by zero fails loudly): as their JIT dispatchers.
EXTENSIONS: dict[str, tuple[str, tuple[Export, ...]]] = {
    "_aot_filters": (
        "numpy",
        (
            Export(
                "run_filter",
                "fddbench.estimation.lanes:run_filter",
                tuple(_FILTER_ARGS.split()),
                "Tuple((f8[:,::1], f8[:,::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1]))",
            ),
            Export(
                "run_filter_lanes",
                "fddbench.estimation.lanes:run_filter_lanes",
                tuple(_FILTER_LANES_ARGS.split()),
                "Tuple((f8[:,:,::1], f8[:,:,::1], f8[:,::1], f8[:,::1], f8[:,::1], f8[:,::1], f8[:,::1]))",
            ),
            Export(
                "predict_rod",
                "fddbench.estimation.signature_kernels:predict_rod",
                tuple("f f f a1 a1 a1 a1 f f f f i f".split()),
                "f8[::1]",
            ),
            Export(
                "run_ukf",
                "fddbench.estimation.unscented:run_ukf",
                tuple("a1 a1 a1 a1 a1 f f i a2 f a1 a2 f f f".split()),
                "Tuple((f8[:,::1], f8[:,::1], f8[::1], f8[::1]))",
            ),
        ),
    ),
    # The truth's kernels: numpy's error model too (no test and branch per division in the
    # lockstep loop, which then vectorises); the simulation checks the states are finite.
    "_aot_truth": (
        "numpy",
        (
            Export(
                "simulate_closed_loop",
                "fddbench.plant.kernels:simulate_closed_loop",
                tuple(_PLANT_ARGS.split()),
                "Tuple((f8[:,::1], f8[::1], f8[::1], f8[::1]))",
            ),
            Export(
                "simulate_realistic",
                "fddbench.plant.realistic:simulate_realistic",
                tuple(_REALISTIC_ARGS.split()),
                "Tuple((f8[:,::1], f8[::1], f8[::1], f8[::1], f8[:,::1]))",
            ),
            Export(
                "simulate_closed_loop_lanes",
                "fddbench.plant.lanes:simulate_closed_loop_lanes",
                tuple(_LANES_ARGS.split()),
                "Tuple((f8[:,:,::1], f8[:,::1], f8[:,::1], f8[:,::1]))",
            ),
            Export(
                "simulate_realistic_lanes",
                "fddbench.plant.realistic_lanes:simulate_realistic_lanes",
                tuple((_LANES_ARGS + " a2").split()),
                "Tuple((f8[:,:,::1], f8[:,::1], f8[:,::1], f8[:,::1], f8[:,:,::1]))",
            ),
        ),
    ),
    "_aot_plant": (
        "python",
        (
            Export(
                "first_order_rows",
                "fddbench.sim.kernels:first_order_rows",
                ("a1", "a1", "a2", "a1", "i"),
                "f8[:,::1]",
            ),
            Export(
                "multisine_rows",
                "fddbench.sim.kernels:multisine_rows",
                ("f", "a1", "a2", "a2", "a2", "a2"),
                "f8[:,::1]",
            ),
            Export(
                "spawned_seed_words",
                "fddbench.sim.kernels:spawned_seed_words",
                ("l1", "l2"),
                "i8",
            ),
            Export(
                "all_within",
                "fddbench.score.kernels:all_within",
                ("a1", "f", "f"),
                "b1",
            ),
            Export(
                "score_counts",
                "fddbench.score.kernels:score_counts",
                ("a1", "m1", "a1", "a1", "a1", "f", "f", "f", "f", "f"),
                "f8[::1]",
            ),
        ),
    ),
}


def source_fingerprint() -> int:
    """A 60-bit hash of the kernel sources (:data:`SOURCES`) and of the processor's instruction
    set (:func:`_cpu_flags`), compiled into the extensions."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode())
        h.update((_PACKAGE / rel).read_bytes())
    h.update(_cpu_flags().encode())
    return int(h.hexdigest()[:15], 16)


@cache
def _cpu_flags() -> str:
    """The processor's feature flags (Linux's /proc/cpuinfo), sorted; "" where unknown."""
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        return ""
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            return " ".join(sorted(line.partition(":")[2].split()))
    return ""


def _conforms(args: tuple[Any, ...], kinds: tuple[str, ...]) -> bool:
    """True when every argument has exactly the type its compiled copy unboxes without a check."""
    if len(args) != len(kinds):
        return False
    for value, kind in zip(args, kinds, strict=True):
        spec = _ARRAY_KINDS.get(kind)
        if spec is not None:
            # ``carray``: C-contiguous, aligned and writeable, in one look at the flags.
            if not (
                isinstance(value, np.ndarray)
                and value.dtype == spec[0]
                and value.ndim == spec[1]
                and value.flags.carray
            ):
                return False
        elif kind == "b":
            if not isinstance(value, bool | np.bool_):
                return False
        elif kind == "i":
            if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_):
                return False
        elif not isinstance(value, float | int | np.floating | np.integer) or isinstance(value, bool):
            return False
    return True


def _jit(export: Export) -> Callable[..., Any]:
    module, attr = export.jit.split(":")
    return getattr(importlib.import_module(module), attr)


class _Kernel:
    """The compiled copy of a kernel, handing calls it was not compiled for to the JIT."""

    def __init__(self, export: Export, compiled: Callable[..., Any]) -> None:
        self.export = export
        self.compiled = compiled
        self.__name__ = export.name
        self.__doc__ = f"Ahead-of-time compiled {export.jit} (see fddbench.aot)."

    def __call__(self, *args: Any) -> Any:
        if _conforms(args, self.export.args):
            return self.compiled(*args)
        return _jit(self.export)(*args)


def _find(name: str) -> tuple[str, Export]:
    for ext, (_, exports) in EXTENSIONS.items():
        for export in exports:
            if export.name == name:
                return ext, export
    raise KeyError(f"no ahead-of-time kernel named {name!r}")


@cache
def _extension(ext: str) -> Any:
    """The built extension if it matches the sources on disk, else None."""
    try:
        module = importlib.import_module(f"fddbench.{ext}")
        built = int(module.fingerprint())
    except Exception:  # absent, or unloadable here (another numpy ABI, ...): the JIT runs instead
        return None
    return module if built == source_fingerprint() else None


def kernel(name: str) -> Callable[..., Any]:
    """The kernel ``name`` of :data:`EXTENSIONS`: its compiled copy if usable, else the JIT.

    Parameters
    ----------
    name : str
        ``run_filter``, ``run_filter_lanes``, ``run_ukf``, ``predict_rod``, ``simulate_closed_loop``,
        ``simulate_closed_loop_lanes``, ``simulate_realistic``, ``simulate_realistic_lanes``,
        ``first_order_rows``, ``multisine_rows``, ``spawned_seed_words``, ``score_counts`` or
        ``all_within``.

    Returns
    -------
    callable
        Same arguments and results as the JIT dispatcher.
    """
    return _kernel(name, _enabled())


def compiled(name: str) -> Callable[..., Any] | None:
    """The compiled copy of kernel ``name`` if usable here (as :func:`kernel` decides), else None.

    For callers that have a numpy path cheaper than a JIT compilation (~1-2 s): the scorer.
    """
    return _compiled(name, _enabled())


@cache
def _compiled(name: str, enabled: bool) -> Callable[..., Any] | None:
    ext, _ = _find(name)
    if not enabled or _extension(ext) is None:
        return None  # without importing the JIT's module (numba)
    return _kernel(name, True)


def compiled_unchecked(name: str) -> Callable[..., Any] | None:
    """:func:`compiled` without the check of each argument's type on each call.

    For a caller that passes exactly the types the kernel was compiled for (its arrays
    C-contiguous, aligned and writeable, of its dtypes and dimensions; Python floats and ints):
    the compiled code reads any other argument as if it were one.
    """
    k = compiled(name)
    return k.compiled if isinstance(k, _Kernel) else k


def all_within(a: np.ndarray, lo: float, hi: float, kernel: Callable[..., Any] | None) -> bool:
    """Whether every value of the real array ``a`` is finite and in ``[lo, hi]``.

    ``kernel`` is ``compiled_unchecked("all_within")``, looked up once by the caller for all
    its arrays (a lookup costs ~1.5 us): one compiled pass when ``a`` is the type it was
    compiled for (float64, C-contiguous, writeable), else numpy's two reductions, into which
    NaN and inf propagate.
    """
    if a.size == 0:
        return True
    if kernel is not None and a.dtype == np.float64 and a.flags.carray:
        return bool(kernel(a.reshape(-1), lo, hi))
    low, high = np.minimum.reduce(a, axis=None), np.maximum.reduce(a, axis=None)
    return bool(np.isfinite(low) and np.isfinite(high) and low >= lo and high <= hi)


def _enabled() -> bool:
    """False when ``FDDBENCH_AOT=0`` asks for the JIT only."""
    return os.environ.get(ENV_SWITCH, "1") != "0"


@cache
def _kernel(name: str, enabled: bool) -> Callable[..., Any]:
    ext, export = _find(name)
    module = _extension(ext) if enabled else None
    if module is None:
        return _jit(export)
    return _Kernel(export, getattr(module, export.name))


def status() -> dict[str, str]:
    """For each extension: ``"compiled"``, ``"stale"`` (built from other sources), ``"absent"``
    or ``"disabled"`` (``FDDBENCH_AOT=0``)."""
    if not _enabled():
        return dict.fromkeys(EXTENSIONS, "disabled")
    out = {}
    for ext in EXTENSIONS:
        try:
            importlib.import_module(f"fddbench.{ext}")
        except Exception:  # not built, or not loadable by this interpreter and numpy
            out[ext] = "absent"
            continue
        out[ext] = "compiled" if _extension(ext) is not None else "stale"
    return out


# --------------------------------------------------------------------------------------------
# Build time (setup.py)


def extensions() -> list[Any]:
    """The setuptools extensions that compile :data:`EXTENSIONS` (imports numba; for setup.py)."""
    fingerprint = source_fingerprint()
    out = []
    for ext, (error_model, exports) in EXTENSIONS.items():
        cc = _error_model_cc()(ext, error_model)
        if _cpu_flags():
            import llvmlite.binding as llvm

            # Compiled for this processor (pycc's default is a generic x86-64: SSE2 only); the
            # fingerprint's flags keep another processor on the JIT.
            cc.target_cpu = llvm.get_host_cpu_name()
        for export in exports:
            cc.export(export.name, export.signature)(_jit(export).py_func)  # type: ignore[attr-defined]
        cc.export("fingerprint", "i8()")(_constant(fingerprint))
        out.append(cc.distutils_extension())
    return out


def _constant(value: int) -> Callable[[], int]:
    namespace: dict[str, Any] = {"__name__": __name__}
    exec(f"def fingerprint():\n    return {value}\n", namespace)
    return namespace["fingerprint"]


def _error_model_cc() -> type:
    from numba.pycc import CC

    class ErrorModelCC(CC):
        """numba.pycc's compiler with the error model of the JIT dispatchers it copies."""

        def __init__(self, name: str, error_model: str) -> None:
            import sys

            super().__init__(name, source_module=sys.modules[__name__])
            self.error_model = error_model

        def _compile_object_files(self, build_dir: str) -> Any:
            # pycc builds its compilation flags inside; its default error model is Python's.
            import numba.pycc.compiler as pcc

            base = pcc.Flags
            model = self.error_model

            class Flags(base):  # type: ignore[misc, valid-type]
                def __init__(self, *args: Any, **kwargs: Any) -> None:
                    super().__init__(*args, **kwargs)
                    self.error_model = model

            pcc.Flags = Flags  # type: ignore[misc]
            try:
                return super()._compile_object_files(build_dir)
            finally:
                pcc.Flags = base  # type: ignore[misc]

    return ErrorModelCC
