"""What every figure shares: the Agg backend, reserved colours, the legend, saving with data."""

from __future__ import annotations

import typing
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

#: Reserved: the fault marker and band, false alarms and the truth keep these; contenders never.
FAULT_COLOUR, FALSE_ALARM_COLOUR, TRUTH_COLOUR = "k", "tab:red", "0.4"
#: tab10 without its red (index 3, false alarms) and grey (index 7, the truth).
PALETTE = [c for i, c in enumerate(typing.cast(Any, plt.get_cmap("tab10")).colors) if i not in (3, 7)]


def contender_colours(names: list[str]) -> dict[str, tuple]:
    """One colour per contender, never repeated and never a reserved colour.

    tab10 without its red and grey gives 8; beyond that, evenly spaced hues.
    """
    if len(names) <= len(PALETTE):
        cols = list(PALETTE[: len(names)])
    else:
        cols = [plt.get_cmap("hsv")(i / len(names)) for i in range(len(names))]
    return dict(zip(names, cols, strict=True))


def legend_outside(ax, fontsize: int = 8) -> None:
    """Legend to the right of the axes, so it never hides data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=fontsize, borderaxespad=0.0)


def save(fig, frame: pd.DataFrame, out: Path, stem: str, svg: bool) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (and ``.svg``) with its plotted series as ``stem.csv``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.csv"]
    fig.savefig(paths[0], dpi=110, bbox_inches="tight", metadata={"Software": None})
    if svg:
        paths.append(out / f"{stem}.svg")
        fig.savefig(paths[-1], bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    frame.to_csv(paths[1], index=False, float_format="%.9g")
    return paths
