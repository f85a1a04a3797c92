"""Figures render headless; each PNG is valid and of a sensible size; the CSV holds the series."""

from __future__ import annotations

import struct
from pathlib import Path

import pandas as pd

from .test_cli_simulate import fddbench


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_plot_run_writes_the_paper_figures_with_data(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    res = fddbench("plot", "run", "--scenario", "addsafe-disconnection", "--run", "0",
                   "-d", "ekf", "-d", "aekf", "-d", "linear-residual",
                   "--aekf-q", "--svg", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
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
    f3 = pd.read_csv(out / "fig3_ekf_with_aekf_q.csv")
    assert "ekf=aekf-q.x4_hat" in f3.columns
    f4 = pd.read_csv(out / "fig4_error_zoom.csv")
    assert {"ekf.error", "ekf.three_sigma", "aekf.three_sigma"} <= set(f4.columns) and f4.t_s.min() >= 9.0
    f5 = pd.read_csv(out / "fig5_theta.csv")
    assert f5["aekf.theta"].min() >= 1.0
    f1 = pd.read_csv(out / "fig1_rod_and_force.csv")
    assert (f1.loc[f1.t_s >= 10.0, "aero_force_over_stall"] == 0).all()
    assert "linear-residual.statistic" in pd.read_csv(out / "fig6_residual_statistic.csv")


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
