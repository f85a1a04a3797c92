"""Detector registry: entry points in the ``fddbench.detectors`` group, file-path plugins, tunings.

Nothing heavy is imported until a detector is used: listing ids reads entry-point metadata only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import inspect
import sys
from dataclasses import dataclass
from importlib import metadata, resources
from pathlib import Path
from typing import Any

from ..detector import Detector
from ..errors import InputError
from .tuning import make_tuning, read_tuning_file

GROUP = "fddbench.detectors"
DEFAULT_TUNING = "default"


@dataclass(frozen=True)
class DetectorSpec:
    """A registered detector: its id and the ``module:Class`` string of the entry point."""

    id: str
    target: str
    distribution: str

    def load(self) -> type[Detector]:
        """Import and return the detector class."""
        module, _, attr = self.target.partition(":")
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj


#: The entry points as the sandbox zygote found them (:func:`keep_registered`), inherited by
#: every child it forks; None (every other process): read anew at each call.
_KEPT: dict[str, DetectorSpec] | None = None


def keep_registered() -> None:
    """Read the entry points once here and keep them: for the zygote, so that its children
    (each a fresh sandbox of one campaign) do not read every distribution's metadata again,
    which cost ~60 ms of CPU per child."""
    global _KEPT
    _KEPT = None
    _KEPT = registered()


def registered() -> dict[str, DetectorSpec]:
    """All detectors declared in the ``fddbench.detectors`` entry-point group.

    Raises
    ------
    InputError
        When two distributions declare the same id.
    """
    if _KEPT is not None:
        return dict(_KEPT)
    specs: dict[str, DetectorSpec] = {}
    for ep in metadata.entry_points(group=GROUP):
        dist = ep.dist.name if ep.dist is not None else "?"
        spec = DetectorSpec(ep.name, ep.value, dist)
        if ep.name in specs and specs[ep.name].target != spec.target:
            other = specs[ep.name]
            raise InputError(
                "entry points",
                ep.name,
                f"detector id declared twice: {other.target} ({other.distribution}) and "
                f"{spec.target} ({dist})",
            )
        specs[ep.name] = spec
    return dict(sorted(specs.items()))


def _load_from_path(ref: str) -> type[Detector]:
    path_s, _, cls_name = ref.rpartition(":")
    path = Path(path_s)
    if not path.is_file():
        raise InputError("--detector", ref, f"file not found: {path}")
    # A stable module name per file so pickling (e.g. to forked workers) finds the same module.
    name = "fddbench_plugin_" + hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:12]
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise InputError(str(path), "", "cannot be imported as a Python module", "a .py file")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[name]
            raise InputError(str(path), "", f"cannot import plugin: {type(exc).__name__}: {exc}") from None
    module = sys.modules[name]
    cls = getattr(module, cls_name, None)
    if not isinstance(cls, type):
        found = [k for k, v in vars(module).items() if isinstance(v, type) and hasattr(v, "run")]
        raise InputError(str(path), cls_name, "no such class", ", ".join(found) or "none")
    return cls


def is_path_ref(ref: str) -> bool:
    """Whether ``ref`` names a plugin file (``path/to/file.py:ClassName``)."""
    return ".py:" in ref or ref.endswith(".py")


def load_detector_class(ref: str) -> type[Detector]:
    """Class of a registered id or of ``path/to/file.py:ClassName``.

    Raises
    ------
    InputError
        Unknown id, missing file or class, an import that fails, or a class that is not a
        :class:`~fddbench.detector.Detector`.
    """
    if is_path_ref(ref):
        if ":" not in ref:
            raise InputError("--detector", ref, "a file plugin needs its class", "path/to/file.py:ClassName")
        cls = _load_from_path(ref)
    else:
        specs = registered()
        if ref not in specs:
            raise InputError(
                "--detector",
                "",
                f"unknown detector {ref!r}",
                ", ".join(specs) + " or path/to/file.py:ClassName",
            )
        try:
            cls = specs[ref].load()
        except Exception as exc:
            problem = f"cannot import plugin {specs[ref].target}: {type(exc).__name__}: {exc}"
            raise InputError("--detector", ref, problem) from None
    if not (isinstance(cls, type) and issubclass(cls, Detector)):
        raise InputError(
            "--detector",
            ref,
            f"{getattr(cls, '__name__', cls)!s} is not a detector",
            "a fddbench.detector.Detector subclass",
        )
    return cls


def _toml_files(root: Any) -> dict[str, Path]:
    if not root.is_dir():
        return {}
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def tuning_dirs(detector_id: str, cls: type | None = None) -> list[Any]:
    """Where the named tunings of a detector live, first match wins.

    - in-tree: ``detectors/tunings/<id>/``;
    - beside the plugin's module (a file plugin or an installed package): ``<module>_tunings/``
      (``mydet.py`` + ``mydet_tunings/NAME.toml``) and ``tunings/<id>/`` in the module's folder.
    """
    dirs: list[Any] = [resources.files("fddbench.detectors") / "tunings" / detector_id]
    if cls is not None and getattr(cls, "__module__", "").split(".")[:2] != ["fddbench", "detectors"]:
        try:
            module_file = Path(inspect.getfile(cls))
        except (TypeError, OSError):
            module_file = None
        if module_file is not None:
            dirs.append(module_file.parent / f"{module_file.stem}_tunings")
            dirs.append(module_file.parent / "tunings" / detector_id)
    return dirs


def tuning_files(detector_id: str, cls: type | None = None) -> dict[str, Path]:
    """Named tuning files of a detector (see :func:`tuning_dirs`)."""
    found: dict[str, Path] = {}
    for d in reversed(tuning_dirs(detector_id, cls)):
        found.update(_toml_files(d))
    return found


def list_tunings(detector_id: str, cls: type | None = None) -> list[str]:
    """Tuning names of a detector: ``default`` (the Tuning dataclass defaults) and the files.

    Pass the class (``load_detector_class(ref)``) to include the tunings beside a plugin's module.
    """
    if cls is None and detector_id in registered():
        try:
            cls = load_detector_class(detector_id)
        except InputError:
            cls = None
    files = tuning_files(detector_id, cls)
    return [DEFAULT_TUNING, *sorted(n for n in files if n != DEFAULT_TUNING)]


def resolve_tuning(cls: type[Detector], tuning: str | None) -> tuple[str, dict[str, Any], str]:
    """Values of a tuning given by name or path: ``(label, values, source)``."""
    if tuning is None or tuning == DEFAULT_TUNING:
        return DEFAULT_TUNING, {}, "defaults"
    files = tuning_files(cls.id, cls)
    if tuning in files:
        path = files[tuning]
    elif tuning.endswith(".toml") or Path(tuning).is_file():
        path = Path(tuning)
        if not path.is_file():
            raise InputError(tuning, "", "tuning file not found")
    else:
        raise InputError(
            "--tuning",
            "",
            f"unknown tuning {tuning!r} for {cls.id}",
            ", ".join(list_tunings(cls.id, cls)) + " or a path",
        )
    det_id, _, values = read_tuning_file(path)
    if det_id is not None and det_id != cls.id:
        raise InputError(str(path), "detector", f"tuning is for {det_id!r}, not {cls.id!r}")
    return path.stem, values, str(path)


def make_detector(
    ref: str, tuning: str | None = None, overrides: dict[str, Any] | None = None, source: str = "--set"
) -> Detector:
    """Construct a detector from its id or file reference, a tuning name/path and ``key=value`` overrides.

    Parameters
    ----------
    ref : str
        Registered id (``ekf``, ``aekf``, ``linear-residual``, ...) or ``path/to/file.py:Class``.
    tuning : str, optional
        Tuning name (see :func:`list_tunings`) or TOML path; default: the dataclass defaults.
    overrides : dict, optional
        Values that replace the tuning's, as Python values or strings (from ``--set``).
    source : str
        Where the overrides came from, for error messages.
    """
    cls = load_detector_class(ref)
    _, values, tuning_source = resolve_tuning(cls, tuning)
    tuning_obj = make_tuning(cls.Tuning, values, tuning_source)
    if overrides:
        merged = dataclasses.asdict(tuning_obj)
        for k, v in overrides.items():
            if k not in merged:
                make_tuning(cls.Tuning, {k: v}, source)  # raises with the allowed keys
            merged[k] = v
        tuning_obj = make_tuning(cls.Tuning, merged, source)
    try:
        return cls(tuning_obj)
    except InputError:
        raise
    except Exception as exc:
        raise InputError("--detector", ref, f"the constructor raised {type(exc).__name__}: {exc}") from None
