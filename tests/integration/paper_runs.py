"""Shared Monte Carlo runs for the paper's acceptance tests, and the paper-claims table.

Every fact is computed once per session over ``RUNS`` runs (master seed ``SEED``) and feeds
both the assertions of ``test_paper_claims.py`` and the table in ``detectors/README.md``.
Regenerate that table after a change that moves the numbers::

    python tests/integration/paper_runs.py --write
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.score.metrics import consistency, detection_time, false_alarm_episodes, within_3_sigma
from fddbench.score.stats import wilson_interval
from fddbench.sim.trial import Trial

#: Rates are claimed over 50 runs: 0 of 50 still allows a rate up to 7 % at 95 %.
RUNS = 50
SEED = 7
README = Path(__file__).resolve().parents[2] / "detectors" / "README.md"
START, END = "<!-- paper-claims:start -->", "<!-- paper-claims:end -->"

PAPER, PAPER_FF = "addsafe-paper", "addsafe-paper-nominal"
DISC, DISC_FF, QUIET = "addsafe-disconnection", "addsafe-nominal", "addsafe-quiet"
#: The benchmark case on the matched truth (the detectors' own model), and its fault-free twin.
DISC_M, DISC_M_FF = "addsafe-disconnection-matched", "addsafe-disconnection-matched:fault-free"


@cache
def trials(scenario_id: str, runs: int = RUNS) -> tuple[Trial, ...]:
    """The first ``runs`` trials of a scenario under ``SEED``."""
    sc = load_scenario(scenario_id)
    return tuple(simulate(sc, run=run, seed=SEED) for run in range(runs))


@cache
def paper_runs(scenario_id: str, detector: str, tuning: str | None = None, runs: int = RUNS) -> list[dict]:
    """Per-run facts of ``detector`` (tuning ``tuning``) on ``runs`` runs of ``scenario_id``."""
    sc = load_scenario(scenario_id)
    det = make_detector(detector, tuning)
    rows = []
    for trial in trials(scenario_id, runs):
        obs = trial.observations
        out = det.run(obs, NominalModel.from_scenario(sc, obs))
        t, t_f = obs.t, trial.fault_time
        pre = (t >= 2.0) & (t < (t_f if t_f is not None else np.inf))
        post = t >= (t_f if t_f is not None else np.inf)
        theta = out.traces.get("theta")
        windows = {}
        if t_f is not None:
            # Fig. 4 on both sides of the transient: its first 0.5 s, and the 1.5 s after it.
            for name, (a, b) in (("early", (0.0, 0.5)), ("late", (0.5, 2.0))):
                w = (t >= t_f + a - 1e-9) & (t < t_f + b - 1e-9)
                est, var, x4 = out.estimate[w], out.variance[w], trial.truth.x[w, 3]
                err = est - x4
                windows[f"within_3sigma_{name}"] = within_3_sigma(est, var, x4)
                var = np.maximum(var, 1e-300)
                windows[f"nees_{name}"] = float(np.mean(err**2 / var))
        rows.append(
            {
                "t_f": t_f,
                "detection": detection_time(t, out.alarm, t_f),
                "false_alarms": false_alarm_episodes(t, out.alarm, t_f, sc.scoring.merge_gap_s),
                "pre_std": float(np.std(out.estimate[pre])),
                **consistency(t, out.estimate, out.variance, trial.truth.x[:, 3], t_f),
                "theta_pre_max": float(np.max(theta[pre])) if theta is not None else None,
                "theta_post_max": float(np.max(theta[post])) if theta is not None and post.any() else None,
                "theta_end": float(theta[-1]) if theta is not None else None,
                **windows,
            }
        )
    return rows


def delays(rows: list[dict]) -> np.ndarray:
    """Detection delay per run [s], NaN where the run was not detected."""
    return np.array([np.nan if r["detection"] is None else r["detection"] - r["t_f"] for r in rows])


def rate(k: int, n: int) -> str:
    """``k/n (rate [lo, hi])`` with the Wilson 95 % interval."""
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} ({k / n:.2f} [{lo:.2f}, {hi:.2f}])"


def detection_cell(scenario: str, detector: str, tuning: str | None, within_s: float | None = None) -> str:
    """Detected runs with the interval and the median delay."""
    d = delays(paper_runs(scenario, detector, tuning))
    hit = ~np.isnan(d) if within_s is None else ~np.isnan(d) & (d <= within_s)
    med = f"median {np.nanmedian(d):.2f} s" if (~np.isnan(d)).any() else "no detection"
    return f"{rate(int(hit.sum()), d.size)}, {med}"


def false_alarm_cell(fault_free: str, detector: str, tuning: str | None) -> str:
    """Fault-free runs with at least one alarm episode."""
    rows = paper_runs(fault_free, detector, tuning)
    return rate(sum(r["false_alarms"] > 0 for r in rows), len(rows))


def _gap(scenario: str, tunings: tuple[str | None, str | None]) -> str:
    d_e = delays(paper_runs(scenario, "ekf", tunings[0]))
    d_a = delays(paper_runs(scenario, "aekf", tunings[1]))
    both = ~np.isnan(d_e) & ~np.isnan(d_a)
    return f"{np.median(d_a[both] - d_e[both]):+.2f} s" if both.any() else "-"


def _median(scenario: str, detector: str, tuning: str | None, key: str, fmt: str = ".3f") -> str:
    return format(float(np.median([r[key] for r in paper_runs(scenario, detector, tuning)])), fmt)


def _coverage(scenario: str, tuning: str | None) -> str:
    rows = paper_runs(scenario, "aekf", tuning)
    cells = []
    for w in ("early", "late"):
        share = np.mean([r[f"within_3sigma_{w}"] for r in rows])
        cells.append(f"{share:.2f} (NEES median {np.median([r[f'nees_{w}'] for r in rows]):.2g})")
    return " / ".join(cells)


def _late_convergence(scenario: str, tuning: str | None) -> str:
    """Fig. 3 judged over the rest of the run: runs whose x4_hat enters the band at all."""
    d = delays(paper_runs(scenario, "ekf", tuning))
    within = int(np.sum(d <= 5.0))  # NaN (never) compares False
    entered = ~np.isnan(d)
    when = f", after {np.nanmin(d):.1f}-{np.nanmax(d):.1f} s" if entered.any() else ""
    return f"{rate(int(entered.sum()), d.size)}{when} ({within} within 5 s)"


def _theta(scenario: str, tuning: str | None) -> str:
    rows = paper_runs(scenario, "aekf", tuning)
    keys = ("theta_pre_max", "theta_post_max", "theta_end")
    pre, peak, end = (np.median([r[k] for r in rows]) for k in keys)
    return f"{pre:.2f} -> {peak:.1f} -> {end:.2f}"


#: (setting heading, fault scenario, its fault-free twin, ekf tuning, aekf tuning, ekf with the A-EKF's Q)
SETTINGS = (
    (f"`{PAPER}`, `paper` tunings", PAPER, PAPER_FF, "paper", "paper", "aekf-q"),
    (f"`{DISC_M}` (matched truth), `paper` tunings", DISC_M, DISC_M_FF, "paper", "paper", "aekf-q"),
    (f"`{DISC_M}` (matched truth), defaults", DISC_M, DISC_M_FF, None, None, "aekf-q-si"),
    (f"`{DISC}` (realistic truth), defaults", DISC, DISC_FF, None, None, "aekf-q-si"),
)


def claims_table() -> str:
    """The paper-claims table (markdown), one column per setting of :data:`SETTINGS`."""
    rows: list[tuple[str, str, list[str]]] = [
        ("EKF detects the disconnection (Fig. 2)", "detects (Fig. 2, one run)",
         [detection_cell(sc, "ekf", e) for _, sc, _, e, _, _ in SETTINGS]),
        ("A-EKF detects the disconnection (Fig. 2)", "detects (Fig. 2, one run)",
         [detection_cell(sc, "aekf", a) for _, sc, _, _, a, _ in SETTINGS]),
        ("both detect at the same time: median per-run delay A-EKF - EKF", "the same time",
         [_gap(sc, (e, a)) for _, sc, _, e, a, _ in SETTINGS]),
        ("EKF: fault-free runs with a false alarm (twin scenario)", "none in its one run",
         [false_alarm_cell(ff, "ekf", e) for _, _, ff, e, _, _ in SETTINGS]),
        ("A-EKF: fault-free runs with a false alarm (twin scenario)", "none in its one run",
         [false_alarm_cell(ff, "aekf", a) for _, _, ff, _, a, _ in SETTINGS]),
        ("A-EKF steadier before the fault: pre-fault std of x4_hat, A-EKF / EKF",
         "more constant for the A-EKF",
         [f"{_median(sc, 'aekf', a, 'pre_std')} / {_median(sc, 'ekf', e, 'pre_std')}"
          for _, sc, _, e, a, _ in SETTINGS]),
        ("EKF with the A-EKF's Q does not converge to 0 (Fig. 3): runs whose x4_hat enters the band "
         "after the fault, over the rest of the run", "would not converge to zero anymore",
         [_late_convergence(sc, q) for _, sc, _, _, _, q in SETTINGS]),
        ("A-EKF error inside +-3 sqrt(P44) (Fig. 4): share of [t_f, t_f + 0.5 s] / of "
         "[t_f + 0.5 s, t_f + 2 s]", "remains within the bounds",
         [_coverage(sc, a) for _, sc, _, _, a, _ in SETTINGS]),
        ("theta rises at the fault and returns to 1 (Fig. 5): pre-fault max -> peak -> at 20 s",
         "rises at the fault, returns to 1",
         [_theta(sc, a) for _, sc, _, _, a, _ in SETTINGS]),
    ]  # fmt: skip
    head = "| claim | paper | " + " | ".join(s[0] for s in SETTINGS) + " |"
    sep = "|---" * (2 + len(SETTINGS)) + "|"
    body = [f"| {claim} | {paper} | " + " | ".join(cells) + " |" for claim, paper, cells in rows]
    note = (
        f"\n{RUNS} runs per scenario, master seed {SEED}; rates with Wilson 95 % intervals, medians over "
        "runs; ekf `aekf-q` / `aekf-q-si` is the EKF with the A-EKF's base Q in the normalised / SI "
        "reading. Generated by `python tests/integration/paper_runs.py --write`."
    )
    return "\n".join([head, sep, *body]) + "\n" + note


def readme_table() -> str:
    """The table as it stands in ``detectors/README.md``."""
    text = README.read_text()
    return text[text.index(START) + len(START) : text.index(END)].strip()


def write_readme_table() -> None:
    """Replace the table in ``detectors/README.md`` with a freshly computed one."""
    text = README.read_text()
    i, j = text.index(START) + len(START), text.index(END)
    README.write_text(text[:i] + "\n" + claims_table() + "\n" + text[j:])


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write_readme_table()
    else:
        print(claims_table())
