"""Registry lookups, tuning files, overrides and their one-line errors; broken plugins fail checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fddbench.detect.checks import run_checks
from fddbench.detect.registry import list_tunings, make_detector, registered
from fddbench.detector import StreamingDetector, persistent
from fddbench.errors import InputError


def test_tunings_listed_and_loaded() -> None:
    assert {"default", "paper", "aekf-q"} <= set(list_tunings("ekf"))
    assert {"default", "paper", "boizot"} <= set(list_tunings("aekf"))
    assert make_detector("ekf", "paper").params()["q"] == (1e-5, 1e-3, 1e-3, 1e2)
    assert make_detector("aekf", "paper").params()["q"] == (1e-5, 1e-3, 1e-3, 1e-2)
    # The paper's tunings read Q in normalised state units; the SI reading keeps its own name.
    assert {"paper-si", "aekf-q-si"} <= set(list_tunings("ekf")) and "paper-si" in list_tunings("aekf")
    for det in ("ekf", "aekf"):
        assert make_detector(det, "paper").params()["q_units"] == "normalised"
        assert make_detector(det, "paper-si").params()["q_units"] == "si"
    assert make_detector("ekf", "aekf-q").params()["q_units"] == "normalised"
    # The ekf default is the printed Q in SI units, exactly the paper-si tuning.
    assert make_detector("ekf").params() == make_detector("ekf", "paper-si").params()


def test_overrides_are_coerced_and_reported_by_params() -> None:
    det = make_detector("aekf", "paper", {"gamma1": "7e-10", "q": "1e-5,1e-3,1e-3,2e-2", "substeps": "6"})
    p = det.params()
    assert p["gamma1"] == 7e-10 and p["q"] == (1e-5, 1e-3, 1e-3, 2e-2) and p["substeps"] == 6


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"gamma3": "1"}, "allowed: "),
        ({"substeps": "many"}, "expected int"),
        ({"innovation": "psychic"}, "residual, prediction"),
        ({"gamma0": "9", "gamma1": "8"}, "greater than gamma0"),
        ({"q_units": "imperial"}, "si, normalised"),
        ({"q_scaling": 3}, "boizot, fault-only"),
    ],
)
def test_bad_overrides_are_one_line_errors(overrides, fragment) -> None:
    with pytest.raises(InputError) as info:
        make_detector("aekf", None, overrides)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_choices_are_literal_types_checked_also_when_built_in_python() -> None:
    import typing

    from fddbench.detectors.aekf import AEKFTuning

    from fddbench.detect.tuning import literal_problem, tuning_fields

    fields = tuning_fields(AEKFTuning)
    assert typing.get_args(fields["innovation"]) == ("residual", "prediction")
    assert literal_problem(AEKFTuning()) is None
    assert literal_problem(AEKFTuning(normalisation="sometimes")) == (  # type: ignore[arg-type]
        "normalisation",
        "'sometimes' is not one of none, baseline",
    )


def test_unknown_detector_and_tuning_list_what_exists() -> None:
    with pytest.raises(InputError, match="aekf, ekf, glr-bank, innovation-cusum, linear-residual"):
        make_detector("kalman9000")
    with pytest.raises(InputError, match="default"):
        make_detector("ekf", "fastest")


def test_tuning_file_for_another_detector_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "t.toml"
    f.write_text('detector = "aekf"\n[params]\ngamma0 = 1.0\n')
    with pytest.raises(InputError, match="not 'ekf'"):
        make_detector("ekf", str(f))


PLUGIN = """
import numpy as np
from fddbench.detector import Detector, DetectorOutput, StreamingDetector
from dataclasses import dataclass

@dataclass(frozen=True)
class T:
    threshold: float = 1e-3

class Good(StreamingDetector):
    id = "good"
    summary = "streaming tracking-error test"
    Tuning = T
    def reset(self, model):
        self.count_ = 0
    def step(self, k, u, y, flight):
        err = abs(y)
        return err > self.tuning.threshold, err

class Peeking(Detector):
    id = "peeking"
    summary = "looks at the future"
    Tuning = T
    def run(self, obs, model):
        ind = np.full(obs.n_samples, float(np.mean(obs.y)))
        return DetectorOutput(alarm=np.zeros(obs.n_samples, bool), indicator=ind)

class Short(Detector):
    id = "short"
    summary = "wrong shapes"
    Tuning = T
    def run(self, obs, model):
        return DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3))
"""


@pytest.fixture
def plugin_file(tmp_path: Path) -> Path:
    path = tmp_path / "my_plugin.py"
    path.write_text(PLUGIN)
    return path


def test_file_plugin_streaming_detector_passes(plugin_file: Path) -> None:
    det = make_detector(f"{plugin_file}:Good")
    assert isinstance(det, StreamingDetector)
    results = {r.name: r for r in run_checks(lambda: make_detector(f"{plugin_file}:Good"))}
    assert results["causal"].passed and results["picklable"].passed, results


def test_non_causal_plugin_fails_with_a_clear_message(plugin_file: Path) -> None:
    results = {r.name: r for r in run_checks(lambda: make_detector(f"{plugin_file}:Peeking"))}
    assert not results["causal"].passed
    assert "changes earlier output" in results["causal"].message
    assert "indicator" in results["causal"].message


def test_wrong_shapes_plugin_fails(plugin_file: Path) -> None:
    results = {r.name: r for r in run_checks(lambda: make_detector(f"{plugin_file}:Short"))}
    assert not results["shapes-and-finite"].passed
    assert "shape (3,)" in results["shapes-and-finite"].message


def test_missing_class_lists_the_classes(plugin_file: Path) -> None:
    with pytest.raises(InputError, match="Good"):
        make_detector(f"{plugin_file}:Nope")


def test_duplicate_entry_point_ids_are_an_error(monkeypatch) -> None:
    from importlib import metadata

    real = metadata.entry_points

    class EP:
        def __init__(self, name, value, dist):
            self.name, self.value = name, value
            self.dist = type("D", (), {"name": dist})()

    def fake(group=None):
        if group == "fddbench.detectors":
            return [EP("ekf", "fddbench.detectors.ekf:EKF", "fddbench"), EP("ekf", "other.mod:EKF", "other")]
        return real(group=group)

    monkeypatch.setattr(metadata, "entry_points", fake)
    with pytest.raises(InputError, match="declared twice"):
        registered()


def test_the_zygotes_kept_registry_is_read_once(monkeypatch) -> None:
    from importlib import metadata

    from fddbench.detect import registry

    monkeypatch.setattr(registry, "_KEPT", None)
    registry.keep_registered()
    kept = registered()
    assert "aekf" in kept and "ekf" in kept

    def unread(group=None):
        raise AssertionError("the entry points were read again")

    monkeypatch.setattr(metadata, "entry_points", unread)
    assert registered() == kept
    assert registry.make_detector("ekf").id == "ekf"


def test_persistent_needs_consecutive_samples() -> None:
    cond = np.array([1, 1, 0, 1, 1, 1, 0], dtype=bool)
    assert persistent(cond, 1).tolist() == cond.tolist()
    assert persistent(cond, 3).tolist() == [False, False, False, False, False, True, False]


def _persistent_loop(cond: np.ndarray, samples: int) -> list[bool]:
    """The definition, sample by sample: alarm once the condition has held ``samples`` times."""
    out, count = [], 0
    for c in cond:
        count = count + 1 if c else 0
        out.append(count >= max(samples, 1) if samples > 1 else bool(c))
    return out


@pytest.mark.parametrize("samples", [0, 1, 2, 3, 11, 50])
def test_persistent_equals_the_sample_by_sample_definition(samples: int) -> None:
    rng = np.random.default_rng(samples)
    cases = [np.zeros(0, bool), np.ones(30, bool), np.zeros(30, bool)]
    cases += [rng.random(n) < p for n in (1, 7, 400) for p in (0.3, 0.8, 0.97)]
    for cond in cases:
        assert persistent(cond, samples).tolist() == _persistent_loop(cond, samples)


def test_tunings_beside_a_file_plugin_are_found_by_name(tmp_path: Path) -> None:
    plugin = tmp_path / "mydet.py"
    plugin.write_text(
        "import numpy as np\n"
        "from dataclasses import dataclass\n"
        "from fddbench.detector import Detector, DetectorOutput\n"
        "@dataclass(frozen=True)\nclass T:\n    threshold: float = 1.0\n"
        "class MyDet(Detector):\n    id = 'mydet'\n    summary = 's'\n    Tuning = T\n"
        "    def run(self, o, m):\n"
        "        return DetectorOutput(np.zeros(o.n_samples, bool), np.zeros(o.n_samples))\n"
    )
    (tmp_path / "mydet_tunings").mkdir()
    (tmp_path / "mydet_tunings" / "strict.toml").write_text('detector = "mydet"\n[params]\nthreshold = 9.0\n')
    ref = f"{plugin}:MyDet"
    det = make_detector(ref, "strict")
    assert det.params()["threshold"] == 9.0
    from fddbench.detect.registry import load_detector_class

    assert "strict" in list_tunings("mydet", load_detector_class(ref))
    with pytest.raises(InputError, match="strict"):
        make_detector(ref, "lenient")  # the error lists the tunings that exist
