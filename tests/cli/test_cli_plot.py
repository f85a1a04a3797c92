"""Figures render headless; each PNG is valid and of a sensible size; the CSV holds the series."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fddbench.score.metrics import alarm_episodes

from .test_cli_simulate import fddbench


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_plot_run_writes_the_paper_figures_with_data(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    res = fddbench("plot", "run", "--scenario", "addsafe-disconnection", "--run", "0", "-d", "ekf",
                   "-d", "aekf", "-d", "linear-residual", "--svg", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    # Fig. 3 (the EKF with the A-EKF's Q) is in the default set: the paper's numbering 1-5.
    stems = ["fig1_rod_and_force", "fig2_x4_estimates", "fig3_ekf_with_aekf_q", "fig4_error_zoom",
             "fig5_theta", "fig6_residual_statistic"]  # fmt: skip
    for stem in stems:
        w, h = png_size(out / f"{stem}.png")
        assert 500 < w < 3000 and 300 < h < 3000, (stem, w, h)
        assert (out / f"{stem}.png").stat().st_size > 20_000
        assert (out / f"{stem}.svg").exists()
    f2 = pd.read_csv(out / "fig2_x4_estimates.csv")
    assert {"t_s", "x4_true", "ekf.x4_hat", "aekf.x4_hat", "aekf.alarm"} <= set(f2.columns) and len(
        f2
    ) == 2000
    # Fig. 3 runs the EKF with the plotted A-EKF's own q and q_units.
    f3 = pd.read_csv(out / "fig3_ekf_with_aekf_q.csv")
    assert "ekf with the Q of aekf.x4_hat" in f3.columns
    f4 = pd.read_csv(out / "fig4_error_zoom.csv")
    assert {"ekf.error", "ekf.three_sigma", "aekf.three_sigma"} <= set(f4.columns) and f4.t_s.min() >= 9.0
    f5 = pd.read_csv(out / "fig5_theta.csv")
    assert f5["aekf.theta"].min() >= 1.0
    f1 = pd.read_csv(out / "fig1_rod_and_force.csv")
    assert {"x1_m", "aero_force_n", "x1_over_stroke"} <= set(f1.columns)
    assert (f1.loc[f1.t_s >= 10.0, "aero_force_n"] == 0).all()
    assert "linear-residual.statistic" in pd.read_csv(out / "fig6_residual_statistic.csv")


def test_plot_run_draws_every_alarm_episode_including_false_alarms(tmp_path: Path) -> None:
    # Run 2 of seed 7: the paper EKF wanders into the band several times before the fault.
    res = fddbench("plot", "run", "-s", "addsafe-disconnection", "--run", "2", "--seed", "7",
                   "-d", "ekf=paper", "-d", "aekf", "--out", str(tmp_path))  # fmt: skip
    assert res.returncode == 0, res.stderr
    series = pd.read_csv(tmp_path / "fig2_x4_estimates.csv")
    episodes = pd.read_csv(tmp_path / "fig2_x4_estimates_episodes.csv")
    early = episodes[(episodes.contender == "ekf=paper") & (episodes.kind == "false alarm")]
    assert len(early) >= 1 and (early.start_s < 10.0).all()
    # The drawn episodes are exactly the scorer's episodes of the alarm written beside them.
    t = series.t_s.to_numpy()
    for name in ("ekf=paper", "aekf"):
        spans = alarm_episodes(t, series[f"{name}.alarm"].to_numpy(bool), 1.0)
        drawn = episodes[episodes.contender == name]
        assert np.allclose(drawn.start_s, t[spans[:, 0]]) and np.allclose(drawn.end_s, t[spans[:, 1]])
        assert (drawn.kind == "detection").sum() <= 1
        assert set(drawn[drawn.start_s < 10.0].kind) <= {"false alarm"}
    zoom = pd.read_csv(tmp_path / "fig4_error_zoom_episodes.csv")
    assert (zoom.end_s >= 9.0).all() and (zoom.start_s <= 14.0).all()


def test_plot_run_writes_under_results_by_default(tmp_path: Path) -> None:
    res = fddbench("plot", "run", "-s", "addsafe-paper", "-d", "aekf=paper", "--no-aekf-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "results" / "figures" / "addsafe-paper-run0-seed2026"
    assert (out / "fig2_x4_estimates.png").exists() and not (out / "fig3_ekf_with_aekf_q.png").exists()
    assert not (tmp_path / "figures").exists()


@pytest.mark.slow  # a campaign and three figure sets (~15 s)
def test_plot_campaign_and_run_with_plot(tmp_path: Path) -> None:
    res = fddbench(
        "run", "-d", "ekf", "-d", "aekf", "--runs", "4", "--out", str(tmp_path / "r"), "--quiet", "--plot"
    )
    assert res.returncode == 0, res.stderr
    figs = tmp_path / "r" / "figures"
    for stem in ("campaign_delays", "campaign_rates", "campaign_delay_vs_E_pa"):
        png_size(figs / f"{stem}.png")
        assert (figs / f"{stem}.csv").exists()
    rates = pd.read_csv(figs / "campaign_rates.csv")
    assert {"detection_rate_lo", "false_alarm_rate_hi"} <= set(rates.columns)
    res = fddbench(
        "plot", "campaign", str(tmp_path / "r"), "--param", "fault_time_s", "--out", str(tmp_path / "c")
    )
    assert res.returncode == 0, res.stderr
    assert len(pd.read_csv(tmp_path / "c" / "campaign_delay_vs_fault_time_s.csv")) > 0
    res = fddbench("plot", "campaign", str(tmp_path / "r"), "--param", "colour")
    assert res.returncode == 2 and "E_pa" in res.stderr


def test_plot_run_says_what_it_cannot_draw_and_draws_fig3_only_with_an_adaptive_filter(
    tmp_path: Path,
) -> None:
    fixtures = Path(__file__).resolve().parents[1] / "fixtures"
    out = tmp_path / "figs"
    res = fddbench("plot", "run", "-d", "linear-residual", "-d", "innovation-cusum", "-d",
                   f"{fixtures / 'isolating_detector.py'}:TrackingLoss", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert not (out / "fig3_ekf_with_aekf_q.png").exists()  # no A-EKF asked for
    assert not (out / "fig2_x4_estimates.png").exists() and (out / "fig6_residual_statistic.png").exists()
    notes = [ln for ln in res.stderr.splitlines() if ln.startswith("note:")]
    assert len(notes) == 1 and "tracking-loss" in notes[0] and "fig7_indicators" in notes[0]
    f7 = pd.read_csv(out / "fig7_indicators.csv")
    assert {"t_s", "tracking-loss.indicator", "tracking-loss.alarm"} <= set(f7.columns)
    png_size(out / "fig7_indicators.png")


def test_residual_statistics_are_labelled_per_detector() -> None:
    from fddbench.study.plots import run_figures

    assert set(run_figures.STATISTIC_LABELS) == {"linear-residual", "innovation-cusum"}
    assert "CUSUM" in run_figures.STATISTIC_LABELS["innovation-cusum"]


def test_calibrated_operating_points_are_marked_on_the_tradeoff(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fddbench.study.plots import plot_tradeoff

    csv = tmp_path / "tradeoff.csv"
    curve = {"contender": ["a"] * 3, "threshold": [1.0, 2.0, 3.0], "false_alarm_rate": [0.5, 0.1, 0.0],
             "detection_rate": [1.0, 0.8, 0.2], "delay_median_s": [0.5, 1.0, 3.0]}  # fmt: skip
    pd.DataFrame(curve).to_csv(csv, index=False)
    seen = {}
    real = plt.Figure.savefig

    def spy(fig, *args, **kwargs):
        seen["labels"] = [line.get_label() for ax in fig.axes for line in ax.get_lines()]
        seen["stars"] = [tuple(line.get_xydata()[0]) for ax in fig.axes for line in ax.get_lines()
                         if line.get_marker() == "*"]  # fmt: skip
        return real(fig, *args, **kwargs)

    plt.Figure.savefig = spy  # type: ignore[method-assign]
    try:
        plot_tradeoff(csv, tmp_path / "figs", ["s"], 3, chosen={"a": 2.1}, budget=0.1)
    finally:
        plt.Figure.savefig = real  # type: ignore[method-assign]
    assert "a: calibrated threshold 2.1" in seen["labels"] and "budget 0.1" in seen["labels"]
    assert (0.1, 1.0) in seen["stars"] and (0.1, 0.8) in seen["stars"]
