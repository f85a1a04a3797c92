"""Figures (matplotlib, Agg backend): one run's (the paper's Fig. 1-5) and a campaign's.

Every figure is written as PNG (and SVG on request) with the plotted series beside it as CSV,
so it can be redrawn elsewhere.
"""

from __future__ import annotations

from .campaign_figures import _rate_limits, plot_campaign, plot_pareto, plot_tradeoff, readable_parameter
from .common import FALSE_ALARM_COLOUR, FAULT_COLOUR, TRUTH_COLOUR, contender_colours
from .run_figures import RunOutputs, default_run_figures_dir, episode_table, plot_run, run_detectors

__all__ = [
    "FALSE_ALARM_COLOUR",
    "FAULT_COLOUR",
    "TRUTH_COLOUR",
    "RunOutputs",
    "_rate_limits",
    "contender_colours",
    "default_run_figures_dir",
    "episode_table",
    "plot_campaign",
    "plot_pareto",
    "plot_run",
    "plot_tradeoff",
    "readable_parameter",
    "run_detectors",
]
