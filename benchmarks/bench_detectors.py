"""Throughput of the detectors: samples/s of each, compiled and reference, and filter substeps/s.

Run: ``python benchmarks/bench_detectors.py``. The substep figure times one RK4 prediction with
Jacobian, Taylor-4 transition and Phi chaining (the unit the detector issue sets its target on).
"""

from __future__ import annotations

import time

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.estimation.kernels import predict_covariance_step


def best_of(fn, repeat: int = 3) -> float:
    """Smallest wall time of ``repeat`` calls [s]."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_substeps(n: int = 200_000) -> float:
    """Filter substeps per second of the compiled prediction kernel."""
    sc = load_scenario("addsafe-disconnection")
    p = sc.plant.vector()
    x = np.array([0.01, 0.02, 0.1, 1.0])
    P = np.eye(4) * 1e-6
    scratch = [np.zeros((4, 4)) for _ in range(2)]
    predict_covariance_step(x, P, 1e-3, 0.2, 75000.0, -0.12, p, sc.plant.actuator.M, 1, *scratch)
    x = np.array([0.01, 0.02, 0.1, 1.0])
    dt = best_of(
        lambda: predict_covariance_step(x, P.copy(), 1e-6, 0.2, 75000.0, -0.12, p, 421.0, n, *scratch)
    )
    return n / dt


def main() -> None:
    """Print the figures."""
    rate = bench_substeps()
    print(f"EKF prediction substep (RK4 + Jacobian + Taylor-4 + Phi chain): {rate:.3g} substeps/s")
    sc = load_scenario("addsafe-disconnection")
    trial = simulate(sc, run=0, seed=0)
    obs = trial.observations
    model = NominalModel.from_scenario(sc, obs)
    n = obs.n_samples
    short = obs.head(200)
    short_model = model.head(200)
    rates: dict[str, float] = {}
    for label, did, overrides in (
        ("ekf", "ekf", {}),
        ("aekf", "aekf", {}),
        ("aekf R=1 (exact)", "aekf", {"prediction_restart": "1"}),
        ("linear-residual", "linear-residual", {}),
        ("ukf", "ukf", {}),
    ):
        det = make_detector(did, None, overrides)
        det.run(obs, model)  # compile / load from cache
        t = best_of(lambda det=det: det.run(obs, model), repeat=5)
        rates[label] = n / t
        line = f"{label:<18} compiled  {n / t:10.4g} samples/s  {t / n * 1e6:6.2f} us/sample"
        if "implementation" in det.params() and not overrides:
            ref = make_detector(did, None, {"implementation": "reference"})
            tr = best_of(lambda ref=ref: ref.run(short, short_model), repeat=1)
            line += f"   reference {200 / tr:10.4g} samples/s   ratio {(n / t) / (200 / tr):8.0f}x"
        print(line)
    # The VM's speed drifts by 10-20 % within seconds, so the ratios come from alternating
    # runs: per round one run of each, the ratio of that round, the median over rounds.
    dets = {
        "aekf": make_detector("aekf"),
        "aekf R=1 (exact)": make_detector("aekf", None, {"prediction_restart": "1"}),
        "ukf": make_detector("ukf"),
    }
    ekf = make_detector("ekf")
    ratios: dict[str, list[float]] = {label: [] for label in dets}
    for _ in range(ROUNDS):
        for label, det in dets.items():
            te = best_of(lambda: ekf.run(obs, model), repeat=1)
            ta = best_of(lambda det=det: det.run(obs, model), repeat=1)
            ratios[label].append(te / ta)
    for label, r in ratios.items():
        q = np.percentile(r, [25, 50, 75])
        goal = "cost <= 3x the EKF's: >= 0.33" if label == "ukf" else ">= 0.5"
        print(f"{label} / ekf samples/s: {q[1]:.2f} (interquartile {q[0]:.2f}-{q[2]:.2f} over "
              f"{ROUNDS} alternating rounds; goal {goal})")  # fmt: skip
    lockstep()
    ukf_filterpy()
    bank_and_pca()


def lockstep() -> None:
    """The EKF and A-EKF on 8 trials: one after another (``run``) and in lockstep
    (``run_batch``, one trial per SIMD lane), us/sample of a trial, and the ratio."""
    sc = load_scenario("addsafe-disconnection")
    trials = [simulate(sc, run=r, seed=0).observations for r in range(8)]
    models = [NominalModel.from_scenario(sc, o) for o in trials]
    samples = sum(o.n_samples for o in trials)
    for did in ("ekf", "aekf"):
        det = make_detector(did)
        det.run_batch(trials, models)  # compile / load
        alone = best_of(lambda det=det: [det.run(o, m) for o, m in zip(trials, models, strict=True)])
        batch = best_of(lambda det=det: det.run_batch(trials, models))
        print(f"{did:<5} 8 trials: alone {alone / samples * 1e6:5.2f} us/sample, in lockstep "
              f"{batch / samples * 1e6:5.2f} us/sample: {alone / batch:.2f}x")  # fmt: skip


def bank_and_pca() -> None:
    """The CUSUM, the GLR bank (on a fault run, where it decides, and a fault-free one) and the
    PCA monitor (fitted on 10 fault-free runs), in-process, us/sample."""
    cases = []
    for sid in ("addsafe-runaway", "addsafe-nominal"):
        sc = load_scenario(sid)
        obs = simulate(sc, run=0, seed=0).observations
        cases.append((sid, obs, NominalModel.from_scenario(sc, obs)))
    nominal = load_scenario("addsafe-nominal")
    train = [simulate(nominal, run=1000 + i, seed=0).observations for i in range(10)]
    pca = make_detector("pca-t2spe")
    pca.fit(train, [NominalModel.from_scenario(nominal, o) for o in train])
    for sid, obs, model in cases:
        for label, det in (("innovation-cusum", make_detector("innovation-cusum")),
                           ("glr-bank", make_detector("glr-bank")), ("pca-t2spe", pca)):  # fmt: skip
            det.run(obs, model)
            t = best_of(lambda det=det, obs=obs, model=model: det.run(obs, model), repeat=5)
            print(f"{label:<18} on {sid:<16} {t / obs.n_samples * 1e6:6.2f} us/sample")


def ukf_filterpy() -> None:
    """The contributor's filterpy UKF (examples/ukf-filterpy) on 300 samples, against ``ukf``."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples" / "ukf-filterpy"))
    try:
        from fddbench_ukf_example import UkfFilterpy
    except ImportError as exc:  # filterpy is a dev dependency
        print(f"ukf-filterpy: not measured ({exc})")
        return
    sc = load_scenario("addsafe-disconnection")
    obs = simulate(sc, run=0, seed=0).observations.head(300)
    model = NominalModel.from_scenario(sc, obs)
    slow = best_of(lambda: UkfFilterpy().run(obs, model), repeat=1) / 300
    ukf = make_detector("ukf")
    ukf.run(obs, model)
    fast = best_of(lambda: ukf.run(obs, model), repeat=5) / 300
    print(f"ukf-filterpy (filterpy, Python) {slow * 1e6:8.1f} us/sample; ukf compiled {fast * 1e6:.2f} "
          f"us/sample: {slow / fast:.0f}x")  # fmt: skip


#: Alternating EKF / A-EKF rounds behind the printed ratios.
ROUNDS = 41


if __name__ == "__main__":
    main()
