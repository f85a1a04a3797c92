"""``fddbench list detectors|tunings`` and ``fddbench check-detector`` from the shell."""

from __future__ import annotations

from pathlib import Path

from .test_cli_simulate import fddbench


def test_list_detectors_and_tunings() -> None:
    res = fddbench("list", "detectors")
    assert res.returncode == 0, res.stderr
    for did in ("ekf", "aekf", "linear-residual"):
        assert did in res.stdout
    assert "paper" in res.stdout
    res = fddbench("list", "tunings", "aekf")
    assert res.returncode == 0 and "boizot" in res.stdout and "Boizot" in res.stdout


def test_check_detector_passes_for_builtin() -> None:
    res = fddbench("check-detector", "aekf")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "all 7 checks passed" in res.stdout
    for name in (
        "constructs",
        "deterministic",
        "causal",
        "picklable",
        "fault-free-alarms",
        "shapes-and-finite",
    ):
        assert name in res.stdout


def test_check_detector_fault_free_check_is_a_rate_over_runs() -> None:
    res = fddbench("check-detector", "aekf", "--runs", "5")
    assert res.returncode == 0, res.stdout + res.stderr
    line = next(ln for ln in res.stdout.splitlines() if "fault-free-alarms" in ln)
    assert "of 5 fault-free runs" in line and "at 95 %" in line and line.startswith("PASS")
    assert "fault-free runs" in res.stderr  # the progress line


def test_check_detector_warns_on_a_noisy_plugin_and_fails_a_stuck_alarm(tmp_path) -> None:
    noisy = str(Path(__file__).resolve().parents[1] / "fixtures" / "noisy_detector.py") + ":FastNoisy"
    res = fddbench("check-detector", noisy, "--runs", "4", "--quiet")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "WARN  fault-free-alarms" in res.stdout and "4 of 4 fault-free runs" in res.stdout
    path = tmp_path / "stuck.py"
    path.write_text(
        "import numpy as np\n"
        "from dataclasses import dataclass\n"
        "from fddbench.detector import Detector, DetectorOutput\n"
        "@dataclass(frozen=True)\nclass T:\n    k: float = 1.0\n"
        "class Stuck(Detector):\n    id='stuck'\n    summary='always on'\n    Tuning=T\n"
        "    def run(self, obs, model):\n"
        "        n = obs.n_samples\n"
        "        return DetectorOutput(alarm=np.ones(n, bool), indicator=np.ones(n))\n"
    )
    res = fddbench("check-detector", f"{path}:Stuck", "--runs", "3", "--quiet")
    assert res.returncode == 1
    assert "FAIL  fault-free-alarms" in res.stdout and "never turns off" in res.stdout


def test_check_detector_fails_an_indicator_that_disagrees_with_its_alarm(tmp_path) -> None:
    # Its alarm is the one-sided "x4_hat below 0.5" while its indicator is two-sided: a
    # threshold calibrated on that indicator would not be this detector's decision.
    path = tmp_path / "disagrees.py"
    path.write_text(
        "import numpy as np\n"
        "from dataclasses import dataclass\n"
        "from fddbench.detector import Detector, DetectorOutput\n"
        "@dataclass(frozen=True)\nclass T:\n    k: float = 1.0\n"
        "class Disagrees(Detector):\n    id='disagrees'\n    summary='one-sided alarm'\n    Tuning=T\n"
        "    def run(self, obs, model):\n"
        "        x = np.linspace(1.0, -1.0, obs.n_samples)\n"
        "        return DetectorOutput(alarm=x < 0.5, indicator=-np.abs(x), threshold=-0.5)\n"
    )
    res = fddbench("check-detector", f"{path}:Disagrees", "--runs", "2", "--quiet")
    assert res.returncode == 1
    line = next(ln for ln in res.stdout.splitlines() if "indicator-matches-alarm" in ln)
    assert line.startswith("FAIL") and "differs from alarm at sample" in line
    path.write_text(path.read_text().replace("threshold=-0.5", "threshold=None"))
    res = fddbench("check-detector", f"{path}:Disagrees", "--runs", "2", "--quiet")
    assert "declares no threshold" in res.stdout and res.returncode == 1


def test_check_detector_bad_set_is_exit_2_one_line() -> None:
    res = fddbench("check-detector", "ekf", "--set", "q44=3")
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "allowed: q, q_units, r_scale" in res.stderr


def test_check_detector_broken_plugin_exits_1(tmp_path) -> None:
    path = tmp_path / "bad.py"
    path.write_text(
        "import numpy as np\n"
        "from dataclasses import dataclass\n"
        "from fddbench.detector import Detector, DetectorOutput\n"
        "@dataclass(frozen=True)\nclass T:\n    k: float = 1.0\n"
        "class Bad(Detector):\n    id='bad'\n    summary='future'\n    Tuning=T\n"
        "    def run(self, obs, model):\n"
        "        v = np.full(obs.n_samples, obs.y[-1])\n"
        "        return DetectorOutput(alarm=np.zeros(obs.n_samples, bool), indicator=v)\n"
    )
    res = fddbench("check-detector", f"{path}:Bad")
    assert res.returncode == 1
    assert "FAIL  causal" in res.stdout
