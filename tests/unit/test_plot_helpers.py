"""Readable units and axes of the campaign figures; contender colours never repeat."""

from __future__ import annotations

import pandas as pd
import pytest
from matplotlib.colors import to_rgb

from fddbench.study.plots import FALSE_ALARM_COLOUR, _rate_limits, contender_colours, readable_parameter


@pytest.mark.parametrize(
    ("column", "value", "label", "scale"),
    [
        ("E_pa", 1.0e9, "E [GPa]", 1e-9),
        ("qbar_pa", 1.0e4, "qbar [kPa]", 1e-3),
        ("alpha_rad", 0.04, "alpha [deg]", 57.29577951308232),
        ("C_Halpha_per_rad", 0.3, "C_Halpha [1/rad]", 1.0),
        ("position_noise_m", 2e-5, "position_noise [um]", 1e6),
        ("B_ns_m", 5e4, "B [kN s/m]", 1e-3),
        ("fault_time_s", 10.0, "fault_time [s]", 1.0),
        ("C_H0", 0.1, "C_H0 [-]", 1.0),
    ],
)
def test_sampled_parameters_get_readable_units(column, value, label, scale) -> None:
    assert readable_parameter(column, pd.Series([value, value * 1.1])) == (label, pytest.approx(scale))


def test_rate_axis_is_zoomed_to_the_data_and_its_intervals() -> None:
    s = pd.DataFrame({"false_alarm_rate": [0.0, 0.02], "false_alarm_rate_lo": [0.0, 0.004],
                      "false_alarm_rate_hi": [0.07, 0.1]})  # fmt: skip
    lo, hi = _rate_limits(s, "false_alarm_rate")
    assert lo < 0.0 and 0.1 < hi < 0.2


def test_contender_colours_are_distinct_and_never_the_false_alarm_red() -> None:
    for n in (1, 8, 9, 25):
        names = [f"c{i}" for i in range(n)]
        cols = contender_colours(names)
        assert len(set(cols.values())) == n
    for n in (4, 8):
        rgb = {to_rgb(c) for c in contender_colours([f"c{i}" for i in range(n)]).values()}
        assert to_rgb(FALSE_ALARM_COLOUR) not in rgb and to_rgb("0.4") not in rgb
