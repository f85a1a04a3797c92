"""Campaign throughput: runs/s of the benchmark case with EKF + A-EKF at --jobs 1 and 2, and
its ratio to the C -O3 anchor of ``../shared/perf-anchor`` built and run in the same sitting.

The ratio is taken on the work the anchor does: ``addsafe-disconnection-matched``, whose truth
is the paper's eq. (14) as the C program integrates it. The benchmark case proper
(``addsafe-disconnection``, the realistic truth with its eight states) is run in each round too,
at ``--jobs 2``, and its rate and ratio printed beside.

Run: ``python benchmarks/bench_campaign.py [RUNS] [ROUNDS]`` (defaults 400 and 3: the issue's
campaign of 400 runs; the campaign's fixed costs, the sandboxes' start and the summary, weigh
twice as much at 200) on an idle
machine. The development VM's speed drifts by 10-20 % within minutes, so every figure is a
median over ROUNDS rounds, and each round measures its own references next to its campaigns:
the work per run (below), the campaign at ``--jobs 1`` and ``--jobs 2``, and the anchor. The
ratio to the anchor is taken within a round, then the median over rounds is printed.

Scaling is printed twice: ``--jobs 2`` over ``--jobs 1`` as they run (a ``--jobs 1`` campaign
keeps ~1.2 cores busy, its two detectors running side by side in their sandboxes), and over a
``--jobs 1`` campaign whose processes are all pinned to one core (``pinned_campaign``, in a
subprocess): N jobs on N cores.

Harness share: the machine's busy CPU time during a campaign that is not *work*. Work is what
a run needs even without fddbench around it: the compiled plant (``simulate_closed_loop_lanes``,
as campaigns integrate their runs 8 at a time in lockstep) and each detector's ``run`` (its own
code, in its sandbox process). Everything else is harness: the
simulation's Python set-up, the sandbox messages, checks of the outputs, scoring, the CSV, the
pool. The work is counted inside each campaign (the plant kernels' CPU time in the workers, the
CPU time of each ``run`` as its sandbox reports it), so that the share does not move with the
VM's drift; the work of the same runs measured alone, in one process, is printed beside it.
The harness is then split into the parts timed where they run (``PARTS``: the simulation
around the plant kernels, the scoring rows with the output checks, the summary, the CSV, the
sandbox children's work around ``run``) and the rest, split by where it runs: the supervisors
(the main process and its pool workers, from their resource usage, beyond their timed parts:
their side of the sandbox messages, the pool) and what no campaign process counts (the OS,
the children's sends). The first four are the goal's list (simulation bookkeeping,
scoring, CSV) and are printed as such; the children and the rest are the price of the sandbox.
Each round also runs a campaign of :data:`SMALL` runs at each ``--jobs``: the difference gives
the CPU per run beyond the campaign's fixed cost (the sandboxes' and the pool workers' start,
the summary), and the harness share and parts of that per-run cost, printed beside.

The anchor's formula (its README): seconds per run = 200 000 / (10 P) + 2 x 20 000 / E,
with P the C plant's samples/s (10 RK4 steps each) and E its EKF steps/s; runs/s on c cores =
c / that.

Lockstep on and off: each round also runs the ``--jobs 2`` campaign with every run's plant
integrated alone and every trial sent to its detectors alone (``execute.LOCKSTEP = False``;
the same rows), so the gain of the lockstep
batches is measured in the same sitting. The last lines give the fault-free runs one core
computes in an hour and the false-alarm rate they can bound: with no false alarm in N runs,
the one-sided 95 % Clopper-Pearson bound is ``1 - 0.05^(1/N)``.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import fddbench.sim.simulate as simulate_module
from fddbench import load_scenario
from fddbench.detect.registry import make_detector
from fddbench.detect.sandbox import supervisor as sandbox_module
from fddbench.detect.sandbox import wire as wire_module
from fddbench.detector import NominalModel
from fddbench.sim.simulate import simulate_batch
from fddbench.study.campaign import execute as execute_module
from fddbench.study.campaign import run_campaign

DETECTORS = ["ekf", "aekf"]
#: The runs of the small campaign each round also runs: the difference of the two gives the
#: cost per run beyond the campaign's fixed cost (the sandboxes' and the workers' start, the
#: summary).
SMALL = 16
#: The anchor's work: the benchmark case on the matched truth (eq. 14, as the C program has it).
SCENARIO = "addsafe-disconnection-matched"
#: The benchmark case itself, on the realistic truth: its rate and ratio are printed beside.
REALISTIC = "addsafe-disconnection"


def work_cpu_per_run(n: int = 20) -> float:
    """CPU seconds per run of the plant kernel and both detectors' ``run``, no harness [s]."""
    sc = load_scenario(SCENARIO)
    dets = [make_detector(d) for d in DETECTORS]
    # Campaigns integrate their runs' plants in lockstep (fddbench.study.campaign.execute_tasks).
    kernel = simulate_module.simulate_closed_loop_lanes
    plant = [0.0]

    def timed(*args):
        t0 = time.process_time()
        out = kernel(*args)
        plant[0] += time.process_time() - t0
        return out

    simulate_module.simulate_closed_loop_lanes = timed
    try:
        trials = simulate_batch([(sc, run, 1) for run in range(n)])
    finally:
        simulate_module.simulate_closed_loop_lanes = kernel
    models = [NominalModel.from_scenario(sc, t.observations) for t in trials]
    t0 = time.process_time()
    for start in range(0, n, 8):  # as campaigns send them: a work unit's trials in one batch
        obs = [t.observations for t in trials[start : start + 8]]
        for d in dets:
            d.run_batch(obs, models[start : start + 8])
    return (plant[0] + time.process_time() - t0) / n


#: CPU seconds counted in a campaign's processes, by part (shared memory: forked workers add to
#: it): the work (plant kernels, detectors' run) and the harness parts that can be timed where
#: they run. The rest of the machine's busy time is the supervisors' side of the sandbox
#: messages, the pool and the OS (split in :func:`campaign`).
PARTS = ("plant", "detectors", "simulation", "scoring", "summary", "csv", "children")
#: The harness parts printed, in order: the first four are the goal's list (simulation
#: bookkeeping, scoring, CSV), ``children`` the sandbox children's own work around ``run``.
HARNESS_PARTS = ("simulation", "scoring", "summary", "csv", "children")
_COUNTS = multiprocessing.Array("d", len(PARTS))


def _count(part: str, seconds: float) -> None:
    with _COUNTS.get_lock():
        _COUNTS[PARTS.index(part)] += seconds


def _timed(inner, part: str):
    def timed(*args, **kwargs):
        t0 = time.thread_time()
        try:
            return inner(*args, **kwargs)
        finally:
            _count(part, time.thread_time() - t0)

    return timed


def count_work_in_campaigns() -> None:
    """Make every campaign process count its CPU time by part into ``_COUNTS``. The workers are
    forked from this process and inherit the wrappers; each sandbox child measures its
    detector's ``run`` and reports it with the run's outcome.

    - plant: the compiled plant kernels;
    - detectors: each detector's ``run``;
    - simulation: the simulation around the plant kernels (draws, command, noise, records);
    - scoring: the rows (metrics, the output checks);
    - summary: reading the CSV back, the summary (its intervals), the typed tables the campaign
      returns and the files it writes at the end (``run._summarise``);
    - csv: writing the rows to ``runs.csv`` and sorting it;
    - children: each sandbox child's CPU time around its detector's ``run`` (receiving and
      reading the trial, checking the inputs, packing the output), as the child reports it.
    """
    import fddbench.study.campaign.execute as campaign_module
    import fddbench.study.campaign.run as run_module

    for name in ("simulate_closed_loop", "simulate_closed_loop_lanes"):
        setattr(simulate_module, name, _timed(getattr(simulate_module, name), "plant"))
    # The simulation's time includes its plant kernel's: subtracted in campaign().
    for name in ("simulate_batch", "simulate"):
        setattr(campaign_module, name, _timed(getattr(campaign_module, name), "simulation"))
    campaign_module._row = _timed(campaign_module._row, "scoring")
    wire_module.output_from_arrays = _timed(wire_module.output_from_arrays, "scoring")
    run_module.read_runs_frame = _timed(run_module.read_runs_frame, "summary")
    # The whole of the campaign's end, not only its intervals: the typing of the tables it returns
    # would otherwise count as the supervisors' (the sandbox's) time.
    run_module._summarise = _timed(run_module._summarise, "summary")
    run_module.sort_rows_file = _timed(run_module.sort_rows_file, "csv")
    run_module.RowWriter.write = _timed(run_module.RowWriter.write, "csv")
    collect = sandbox_module.Sandbox.collect

    def counted(self, *args, **kwargs):
        outcome = collect(self, *args, **kwargs)
        if outcome.status == "ok" and math.isfinite(outcome.cpu_seconds):
            _count("detectors", outcome.cpu_seconds)
            child = getattr(outcome, "child_cpu_seconds", math.nan)  # absent before 2026-12-17
            if math.isfinite(child):
                _count("children", max(0.0, child - outcome.cpu_seconds))
        return outcome

    sandbox_module.Sandbox.collect = counted


def busy_core_seconds() -> float:
    """CPU time the whole machine has spent busy since boot [core-s] (Linux; 0 elsewhere)."""
    return _cpu_times()[0]


def _cpu_times() -> tuple[float, float]:
    """(busy, stolen) core-seconds since boot: stolen is time the hypervisor gave to others."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return 0.0, 0.0
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(f) for f in fields[:8])
    tick = os.sysconf("SC_CLK_TCK")
    return (user + nice + system + irq + softirq) / tick, steal / tick


ANCHOR = Path(__file__).resolve().parents[2] / "shared" / "perf-anchor" / "ekf.c"


def build_anchor(folder: str) -> Path | None:
    """Compile the C anchor with gcc -O3 into ``folder`` (None when its source is absent)."""
    if not ANCHOR.is_file():
        return None
    exe = Path(folder) / "ekf_bench"
    subprocess.run(["gcc", "-O3", "-march=native", "-DSTANDALONE", str(ANCHOR), "-o", str(exe), "-lm"],
                   check=True, capture_output=True)  # fmt: skip
    return exe


def anchor_runs_per_s(exe: Path, cores: int) -> float:
    """The anchor's runs/s on ``cores`` cores, from one execution of its benchmark."""
    out = subprocess.run([str(exe), "7"], check=True, capture_output=True, text=True).stdout
    P = float(re.search(r"plant_c samples/s median ([0-9.e+]+)", out).group(1))
    E = float(re.search(r"ekf_c\s+steps/s\s+median ([0-9.e+]+)", out).group(1))
    return cores / (200_000 / (10 * P) + 2 * 20_000 / E)


def realistic_rate(runs: int, jobs: int) -> float:
    """runs/s of the same campaign on :data:`REALISTIC` (the realistic truth)."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_campaign(DETECTORS, scenarios=[REALISTIC], runs=runs, jobs=jobs, out=d)
        return runs / (time.perf_counter() - t0)


def lockstep_off_rate(runs: int, jobs: int) -> float:
    """runs/s of the campaign with every run computed alone, plant and filters (the same rows)."""
    execute_module.LOCKSTEP = False  # the pool's workers are forked after this: they inherit it
    try:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            run_campaign(DETECTORS, scenarios=[SCENARIO], runs=runs, jobs=jobs, out=d)
            return runs / (time.perf_counter() - t0)
    finally:
        execute_module.LOCKSTEP = True


def campaign(runs: int, jobs: int) -> tuple[float, float, float, float, dict[str, float]]:
    """(runs/s, busy core-seconds per run, work CPU seconds per run counted in the campaign,
    stolen share of the cores, CPU seconds per run of each part of :data:`PARTS`) of one
    campaign; the simulation's part excludes its plant kernels."""
    with tempfile.TemporaryDirectory() as d:
        _COUNTS[:] = [0.0] * len(PARTS)
        busy0, steal0 = _cpu_times()
        own0 = _process_cpu()
        t0 = time.perf_counter()
        run_campaign(DETECTORS, scenarios=[SCENARIO], runs=runs, jobs=jobs, out=d)
        dt = time.perf_counter() - t0
        own = _process_cpu() - own0
        busy, steal = (b - a for a, b in zip((busy0, steal0), _cpu_times(), strict=True))
    parts = {k: v / runs for k, v in zip(PARTS, _COUNTS[:], strict=True)}
    timed = sum(parts[k] for k in HARNESS_PARTS[:4])  # the supervisors' parts; simulation with plant
    parts["simulation"] -= parts["plant"]
    # The rest, by where it runs: the supervisors (this process and its pool workers, which
    # the pool has reaped by now) beyond their timed parts; and what no campaign process
    # counts (the OS, the children's sends). /proc/stat's busy time is sampled at each clock
    # tick, the processes' times are exact: at --jobs 1, whose children run in short bursts on
    # an otherwise idle core, the ticks miss ~1 % and the difference goes negative (shown as 0).
    parts["supervisors"] = max(0.0, own / runs - timed)
    parts["os"] = max(0.0, busy / runs - own / runs - parts["detectors"] - parts["children"])
    work = parts["plant"] + parts["detectors"]
    return runs / dt, busy / runs, work, steal / (dt * (os.cpu_count() or 1)), parts


def _process_cpu() -> float:
    """CPU seconds of this process and of its reaped children (the pool's workers) [s]."""
    import resource

    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


_PINNED = """
import os, sys
os.sched_setaffinity(0, {cores})  # before any process starts: the workers, the sandbox's children
sys.path.insert(0, {here!r})
from bench_campaign import DETECTORS, SCENARIO, campaign, run_campaign
run_campaign(DETECTORS, scenarios=[SCENARIO], runs=2, jobs={jobs})  # compile caches, start the sandbox
print(*campaign({runs}, {jobs})[:2])
"""


def pinned_campaign(runs: int, jobs: int) -> tuple[float, float] | None:
    """(runs/s, busy core-seconds per run) of :func:`campaign` with every process pinned to the
    first ``jobs`` cores (Linux; None elsewhere or with fewer cores): ``--jobs N`` on N cores."""
    if not hasattr(os, "sched_setaffinity") or (os.cpu_count() or 1) < jobs:
        return None
    code = _PINNED.format(cores=set(range(jobs)), jobs=jobs, runs=runs, here=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    rate, cpu = (float(x) for x in out.split()[-2:])
    return rate, cpu


def main(runs: int = 400, rounds: int = 3) -> None:
    """Print runs/s at 1 and 2 jobs, the harness share, and the ratio to the C anchor."""
    cores = min(2, os.cpu_count() or 1)
    count_work_in_campaigns()
    run_campaign(DETECTORS, scenarios=[SCENARIO], runs=2, jobs=1)  # compile caches, start the sandbox
    work_cpu_per_run(4)
    keys = ("work", "r1", "r2", "c1", "c2", "w1", "w2", "h1", "h2", "p1", "pc1", "anchor", "ratio")
    fig: dict[str, list[float]] = {k: [] for k in keys}
    with tempfile.TemporaryDirectory() as build:
        exe = build_anchor(build)
        for i in range(rounds):
            fig["work"].append(work_cpu_per_run())
            stolen = []
            for jobs in (1, 2):
                rate, cpu, work, steal, parts = campaign(runs, jobs)
                for k in (*HARNESS_PARTS, "supervisors", "os"):
                    if cpu > 0:
                        fig.setdefault(f"{k}{jobs}", []).append(parts[k] / cpu)
                _, cpu_s, _, _, parts_s = campaign(SMALL, jobs)
                if cpu > 0 and runs > SMALL:
                    # Per run beyond the fixed cost, from the difference of the two campaigns.
                    marginal = (cpu * runs - cpu_s * SMALL) / (runs - SMALL)
                    fig.setdefault(f"m{jobs}", []).append(marginal)
                    fig.setdefault(f"fixed{jobs}", []).append((cpu - marginal) * runs)
                    fig.setdefault(f"mh{jobs}", []).append(max(0.0, 1 - work / marginal))
                    for k in (*HARNESS_PARTS, "supervisors", "os"):
                        per_run = (parts[k] * runs - parts_s[k] * SMALL) / (runs - SMALL)
                        fig.setdefault(f"m{k}{jobs}", []).append(per_run / marginal)
                fig[f"r{jobs}"].append(rate)
                fig[f"c{jobs}"].append(cpu)
                fig[f"w{jobs}"].append(work)
                if cpu > 0:
                    fig[f"h{jobs}"].append(max(0.0, 1 - work / cpu))
                stolen.append(steal)
            pinned = pinned_campaign(runs, 1) if cores >= 2 else None
            if pinned is not None:
                fig["p1"].append(pinned[0])
                fig["pc1"].append(pinned[1])
            fig["work"].append(work_cpu_per_run())
            line = f"round {i + 1}: work {1e3 * fig['work'][-1]:.1f}-{1e3 * fig['work'][-2]:.1f} ms CPU/run; "
            line += f"jobs 1 {fig['r1'][-1]:.1f}, jobs 2 {fig['r2'][-1]:.1f} runs/s"
            if pinned is not None:
                line += f" (jobs 1 on one core {pinned[0]:.1f})"
            if fig["h2"]:
                line += f", harness {fig['h1'][-1]:.0%} / {fig['h2'][-1]:.0%}"
            # Time the hypervisor gave to other guests: this VM's drift shows up here.
            line += f" (stolen {stolen[0]:.0%} / {stolen[1]:.0%})"
            fig.setdefault("off", []).append(lockstep_off_rate(runs, cores))
            line += f"; lockstep off jobs {cores} {fig['off'][-1]:.1f}"
            fig.setdefault("real", []).append(realistic_rate(runs, cores))
            line += f"; realistic truth jobs {cores} {fig['real'][-1]:.1f} runs/s"
            if exe is not None:
                fig["anchor"].append(anchor_runs_per_s(exe, cores))
                fig["ratio"].append(fig[f"r{cores}"][-1] / fig["anchor"][-1])
                fig.setdefault("real_ratio", []).append(fig["real"][-1] / fig["anchor"][-1])
                line += f"; anchor {fig['anchor'][-1]:.1f} runs/s, ratio {fig['ratio'][-1]:.2f}"
            print(line, flush=True)
    med = {k: statistics.median(v) for k, v in fig.items() if v}
    split: dict[int, tuple[float, float]] = {}  # per --jobs: the goal's list, the sandbox
    print(f"\nmedians over {rounds} rounds of {runs} runs ({SCENARIO}, {' + '.join(DETECTORS)}):")
    print(f"work (plant kernel + both detectors' run): {1e3 * med['work']:.1f} ms CPU per run")
    for jobs in (1, 2):
        cpu = med[f"c{jobs}"]
        line = f"--jobs {jobs}: {med[f'r{jobs}']:7.1f} runs/s"
        if cpu > 0:
            # The detectors run in their own sandbox processes (side by side even at --jobs 1),
            # so the harness is measured in CPU time of the whole machine, not in wall time.
            busy_cores = cpu * med[f"r{jobs}"]
            line += f"; {1e3 * cpu:.1f} ms CPU/run ({busy_cores:.2f} cores busy),"
            line += f" harness share {med[f'h{jobs}']:.0%} (rounds "
            line += ", ".join(f"{h:.0%}" for h in fig[f"h{jobs}"])
            line += f"; work {1e3 * med[f'w{jobs}']:.1f} ms counted in the campaign;"
            line += f" {max(0.0, 1 - med['work'] / cpu):.0%} with the work measured alone)"
            # The parts timed where they run; the rest is the supervisors' side of the sandbox
            # messages (payloads, sends, receives), the pool, the sandboxes' sends and the OS.
            shares = {k: med[f"{k}{jobs}"] for k in HARNESS_PARTS}
            rest = med[f"h{jobs}"] - sum(shares.values())
            listed = sum(shares[k] for k in HARNESS_PARTS[:4])
            line += "\n           harness by part (share of the busy CPU): "
            line += ", ".join(f"{k} {v:.1%}" for k, v in shares.items())
            line += f", the rest {rest:.1%}: the supervisors' sandbox messages and pool"
            line += f" {med[f'supervisors{jobs}']:.1%}, the OS and the children's sends"
            line += f" {med[f'os{jobs}']:.1%}"
            split[jobs] = (listed, med[f"h{jobs}"] - listed)
            line += (
                f"\n           the goal's list (simulation bookkeeping, scoring, summary, CSV): {listed:.1%}"
            )
            line += f"; the sandbox (children + the rest): {med[f'h{jobs}'] - listed:.1%}"
            if f"m{jobs}" in med:
                m_listed = sum(med[f"m{k}{jobs}"] for k in HARNESS_PARTS[:4])
                fixed = med[f"fixed{jobs}"]
                line += f"\n           per run, beyond the campaign's fixed cost of {fixed:.2f} core-s"
                line += f" ({fixed / (cpu * runs):.0%} of this campaign's CPU; the"
                line += f" difference to a {SMALL}-run campaign): {1e3 * med[f'm{jobs}']:.1f} ms CPU/run,"
                line += f" harness share {med[f'mh{jobs}']:.0%}: the goal's list {m_listed:.1%}"
                line += f", the sandbox {med[f'mh{jobs}'] - m_listed:.1%}"
        print(line)
    line = f"scaling jobs 2 / jobs 1: {med['r2'] / med['r1']:.2f}x"
    if med["c1"] > 0 and med["c2"] > 0:
        # runs/s = busy cores / CPU per run: the scaling is the product of the two ratios. At
        # --jobs 1 a run's detectors already run side by side, in their own processes.
        busy = (med["c2"] * med["r2"]) / (med["c1"] * med["r1"])
        line += f" = busy cores x{busy:.2f} * CPU per run x{med['c1'] / med['c2']:.2f}"
    print(line)
    if "p1" in med:
        # --jobs N on N cores: every process of the --jobs 1 campaign pinned to one core, so
        # that its detectors no longer borrow the second core.
        print(f"--jobs 1 pinned to one core: {med['p1']:.1f} runs/s, {1e3 * med['pc1']:.1f} ms CPU/run; "
              f"scaling jobs 2 (two cores) / jobs 1 (one core): {med['r2'] / med['p1']:.2f}x")  # fmt: skip
    if "ratio" in med:
        print(f"C anchor: {med['anchor']:.1f} runs/s on {cores} cores")
        print(f"ratio campaign (--jobs {cores}) / C anchor: {med['ratio']:.2f} "
              f"(per round {', '.join(f'{r:.2f}' for r in fig['ratio'])}; goal >= 1.0)")  # fmt: skip
    if "off" in med:
        print(f"lockstep off (each run's plant and filters alone), --jobs {cores}: {med['off']:.1f} runs/s; "
              f"lockstep on is {med[f'r{cores}'] / med['off']:.2f}x")  # fmt: skip
    if "real" in med:
        line = f"{REALISTIC} (realistic truth), --jobs {cores}: {med['real']:.1f} runs/s"
        line += f", {med['real'] / med[f'r{cores}']:.2f}x the matched campaign"
        if "real_ratio" in med:
            line += f", ratio to the C anchor {med['real_ratio']:.2f} (the anchor: the matched truth)"
        print(line)

    per_core = med["p1"] if "p1" in med else med[f"r{cores}"] / cores
    hour = per_core * 3600
    print(f"one core: {hour:,.0f} fault-free runs an hour; with no false alarm among them, the "
          f"false-alarm rate per run is below {1 - 0.05 ** (1 / hour):.1e} (95 %, one-sided)")  # fmt: skip
    print(_verdicts(med.get("ratio"), split))


def _verdicts(ratio: float | None, split: dict[int, tuple[float, float]]) -> str:
    """The goals at a glance: the ratio to the anchor (>= 1.0), the harness apart from the
    sandbox (under 10 %) and the sandbox (within its own 10 % budget), at each --jobs."""

    def verdict(ok: bool) -> str:
        return "met" if ok else "NOT met"

    parts = []
    if ratio is not None:
        parts.append(f"ratio >= 1.0 {verdict(ratio >= 1.0)} ({ratio:.2f})")
    for name, i in (("the goal's list < 10 %", 0), ("the sandbox <= 10 %", 1)):
        shares = {jobs: pair[i] for jobs, pair in split.items()}
        if shares:
            figures = " / ".join(f"{v:.1%}" for v in shares.values())
            ok = all(v < 0.10 if i == 0 else v <= 0.10 for v in shares.values())
            parts.append(f"{name} {verdict(ok)} ({figures} at --jobs {' / '.join(map(str, shares))})")
    return "goals: " + "; ".join(parts)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
