"""Fault injection: a registry of fault kinds, one module per kind in this package.

Every module here that defines a :class:`Fault` subclass registers it by being imported; the
simulator core (``sim.simulate``, ``plant.kernels``) only applies the generic :class:`Effects`.
"""

from __future__ import annotations

import importlib
import pkgutil

from ..toml_tables import Table
from .base import Effects, Fault, FaultDraw, Key, NoFault

FAULTS: dict[str, type[Fault]] = {}


def register_fault(cls: type[Fault]) -> type[Fault]:
    """Add a fault kind to the registry (usable as a class decorator)."""
    if cls.kind in FAULTS:
        raise ValueError(f"fault kind {cls.kind!r} is already registered")
    FAULTS[cls.kind] = cls
    return cls


register_fault(NoFault)
for _info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    if _info.name != "base":
        importlib.import_module(f"{__name__}.{_info.name}")


def parse_fault(t: Table) -> Fault:
    """Read the ``[fault]`` table."""
    kind = t.string("kind", choices=FAULTS)
    fault = FAULTS[kind].from_table(t)
    t.check_unknown()
    return fault


__all__ = ["FAULTS", "Effects", "Fault", "FaultDraw", "Key", "NoFault", "parse_fault", "register_fault"]
