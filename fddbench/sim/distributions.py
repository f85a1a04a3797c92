"""Monte Carlo distributions as written in scenario files.

A value is either a plain number (fixed) or a table::

    {dist = "normal", mean = 1.0, std = 0.05}              # optionally low/high: truncation
    {dist = "uniform", low = 0.9, high = 1.1}
    {dist = "lognormal", median = 1.0, sigma = 0.1}        # sigma of log(value)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .toml_tables import Table

DIST_KINDS = ("fixed", "normal", "uniform", "lognormal")


@dataclass(frozen=True)
class Distribution:
    """A scalar distribution; ``sample`` draws one value from a generator."""

    kind: str
    a: float  # fixed value, mean, low or median
    b: float = 0.0  # std, high or log-sigma
    low: float = -np.inf
    high: float = np.inf

    def sample(self, rng: np.random.Generator) -> float:
        """Draw one value. Truncated normals are drawn by rejection (bounded at 1000 tries)."""
        if self.kind == "fixed":
            return self.a
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.kind == "lognormal":
            return float(self.a * np.exp(self.b * rng.standard_normal()))
        for _ in range(1000):
            v = self.a + self.b * rng.standard_normal()
            if self.low <= v <= self.high:
                return float(v)
        return float(np.clip(self.a, self.low, self.high))

    @property
    def support(self) -> tuple[float, float]:
        """Smallest interval holding every value this distribution can draw."""
        if self.kind == "fixed":
            return self.a, self.a
        if self.kind == "uniform":
            return self.a, self.b
        if self.kind == "lognormal":
            return 0.0, np.inf
        return self.low, self.high

    def describe(self) -> str:
        """Short text form for listings and manifests."""
        if self.kind == "fixed":
            return f"{self.a:g}"
        if self.kind == "uniform":
            return f"U({self.a:g}, {self.b:g})"
        if self.kind == "lognormal":
            return f"LogN(median {self.a:g}, sigma {self.b:g})"
        trunc = "" if np.isinf(self.low) and np.isinf(self.high) else f" in [{self.low:g}, {self.high:g}]"
        return f"N({self.a:g}, {self.b:g}){trunc}"


def parse_distribution(
    parent: Table,
    name: str,
    *,
    min: float | None = None,
    max: float | None = None,
    default: float | None = None,
) -> Distribution:
    """Read key ``name`` of ``parent`` as a number or a distribution table.

    ``min`` and ``max`` bound every drawn value (checked against the support); ``default`` is
    used (as a fixed value) when the key is absent; None makes the key required.
    """
    if default is not None and not parent.has(name):
        parent.raw(name, default)
        return Distribution("fixed", float(default))
    raw = parent.raw(name)
    if not isinstance(raw, dict):
        v = parent.number(name, min=min, max=max)
        return Distribution("fixed", v)
    t = parent.table(name)
    kind = t.string("dist", choices=DIST_KINDS)
    if kind == "fixed":
        d = Distribution("fixed", t.number("value"))
    elif kind == "normal":
        d = Distribution(
            "normal",
            t.number("mean"),
            t.number("std", min=0.0),
            t.number("low", -np.inf),
            t.number("high", np.inf),
        )
        if d.low > d.high or not d.low <= d.a <= d.high:
            raise t.fail("low", f"truncation [{d.low:g}, {d.high:g}] must hold the mean {d.a:g}")
    elif kind == "uniform":
        d = Distribution("uniform", t.number("low"), t.number("high"))
        if d.b < d.a:
            raise t.fail("high", f"high {d.b:g} is below low {d.a:g}")
    else:
        d = Distribution(
            "lognormal", t.number("median", strict_min=True, min=0.0), t.number("sigma", min=0.0)
        )
    t.check_unknown()
    if min is not None and d.support[0] < min:
        raise parent.fail(name, f"distribution {d.describe()} can draw values below {min:g}", f">= {min:g}")
    if max is not None and d.support[1] > max:
        raise parent.fail(name, f"distribution {d.describe()} can draw values above {max:g}", f"<= {max:g}")
    return d
