"""Code identity: which code a detector runs, for the manifest and for a child's restart.

A campaign records, for every contender, the class it built, the hash of the module file that
defines it and the installed distribution that provides it, so that two result folders can be
told apart by the code that produced them. A file plugin's source is hashed before it is
imported, so that an edited file gets a new sandbox child.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
from typing import Any


def code_identity(obj: Any) -> dict[str, str]:
    """Where the detector ``obj``'s class comes from.

    Parameters
    ----------
    obj : object
        A detector instance.

    Returns
    -------
    dict of str to str
        ``class`` (``module:qualname``), ``sha256`` of the module file that defines it
        (``"unknown"`` when it has none) and, when an installed distribution provides the module,
        ``distribution`` (``"name version"``).
    """
    cls = type(obj)
    out = {"class": f"{cls.__module__}:{cls.__qualname__}"}
    try:
        path = inspect.getsourcefile(cls)
        if path:
            with open(path, "rb") as fh:
                out["sha256"] = hashlib.sha256(fh.read()).hexdigest()
    except (OSError, TypeError):
        out["sha256"] = "unknown"
    try:
        found = distribution_of(cls.__module__.split(".")[0])
        if found:
            out["distribution"] = found
    except Exception:  # metadata is informative only
        pass
    return out


@functools.lru_cache(maxsize=64)
def distribution_of(top: str) -> str | None:
    """``"name version"`` of the installed distribution that provides top-level module ``top``.

    First the distribution named like the module, when its ``top_level.txt`` lists it (cheap);
    otherwise ``packages_distributions()``, which reads every installed distribution's metadata
    (two orders of magnitude dearer, and every sandbox child asks). Cached, and warmed in the
    zygote for the built-ins, so that children inherit the answer.

    Parameters
    ----------
    top : str
        A top-level module name.

    Returns
    -------
    str or None
        ``"name version"``, or None when no installed distribution provides ``top``.
    """
    from importlib.metadata import PackageNotFoundError, distribution, packages_distributions, version

    try:
        dist = distribution(top)
        if top in (dist.read_text("top_level.txt") or "").split():
            return f"{dist.metadata['Name']} {dist.version}"
    except PackageNotFoundError:
        pass
    dists = packages_distributions().get(top, [])
    return f"{dists[0]} {version(dists[0])}" if dists else None


def plugin_file_hash(ref: str) -> str | None:
    """SHA-256 of a file plugin's source, read and not imported.

    Parameters
    ----------
    ref : str
        A detector reference; only ``path/to/file.py:Class`` has a file to hash.

    Returns
    -------
    str or None
        The hex digest, or None for a registered id or an unreadable file.
    """
    path, sep, _ = ref.rpartition(":")
    if not sep or not path.endswith(".py"):
        return None
    try:
        with open(path, "rb") as fh:
            return hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return None
