"""The detector sandbox, as a hostile contributor or a careless user would hit it.

Each test runs the campaign (API or CLI) with a plugin from ``tests/fixtures/`` and checks the
exit code, the one-line message and that no honest contender's row is lost or changed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from fddbench.detect.sandbox import DetectorRef, SandboxError, describe
from fddbench.detect.sandbox.confine import FULL, isolation_level
from fddbench.score.results import TIMING_COLUMNS
from fddbench.study.campaign import Contender, run_campaign

HOSTILE = Path(__file__).resolve().parents[1] / "fixtures" / "hostile_detectors.py"
SCEN = ["addsafe-disconnection"]


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fddbench", *args], capture_output=True, text=True, check=False, **kw
    )


@pytest.fixture(scope="module")
def dask_scheduler():
    """A Dask LocalCluster's address, shared by this module's cluster variants (~9 s to start)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield cluster.scheduler_address


#: Where a campaign runs: in this process, on two local workers, on a Dask cluster (slow).
WHERE = [1, 2, pytest.param("dask", marks=pytest.mark.slow)]


def _where(where: int | str, request: pytest.FixtureRequest) -> dict:
    if where == "dask":
        return {"scheduler": request.getfixturevalue("dask_scheduler")}
    return {"jobs": where}


def _hostile(name: str, label: str, **tuning: str) -> Contender:
    return Contender(f"{HOSTILE}:{name}", overrides=tuple(tuning.items()), label=label)


@pytest.mark.slow  # waits out time limits (~10 s)
def test_time_limit_on_a_compiled_detector_is_a_timeout_row_not_a_segfault(tmp_path: Path) -> None:
    for jobs in ("1", "2"):
        res = _cli("run", "-d", "aekf", "-s", "addsafe-disconnection", "--runs", "3", "--jobs", jobs,
                   "--time-limit", "0.001", "--out", str(tmp_path / jobs), "--quiet")  # fmt: skip
        assert res.returncode == 1, res.stderr  # failed runs, not a crash (139) or a traceback
        assert "Traceback" not in res.stderr
        rows = pd.read_csv(tmp_path / jobs / "runs.csv")
        assert len(rows) == 3 and set(rows["status"]) == {"timeout"}
        assert rows["message"].str.contains("0.001 s time limit").all()


@pytest.mark.parametrize("jobs", [1, 2])
def test_crashing_plugins_are_rows_and_honest_rows_are_kept(jobs: int) -> None:
    contenders = [
        _hostile("ExitsProcess", "exits"),
        _hostile("Segfaults", "segv"),
        _hostile("RaisesSystemExit", "sysexit"),
        _hostile("Hangs", "hangs"),
        Contender("aekf"),
    ]
    alone = run_campaign(["aekf"], SCEN, runs=3, seed=4, jobs=1)
    res = run_campaign(contenders, SCEN, runs=3, seed=4, jobs=jobs, time_limit_s=1.0)
    by = {c: g.reset_index(drop=True) for c, g in res.runs.groupby("contender")}
    assert set(by["exits"]["status"]) == {"crashed"} and by["exits"]["message"].str.contains("code 7").all()
    assert set(by["segv"]["status"]) == {"crashed"} and by["segv"]["message"].str.contains("SIGSEGV").all()
    assert (
        set(by["sysexit"]["status"]) == {"error"}
        and by["sysexit"]["message"].str.contains("SystemExit").all()
    )
    assert set(by["hangs"]["status"]) == {"timeout"}
    cols = ["run", "status", "detected", "detection_delay_s", "false_alarm_episodes", "rmse_post_fault"]
    pd.testing.assert_frame_equal(
        by["aekf"][cols], alone.runs[cols].reset_index(drop=True), check_dtype=False
    )


@pytest.mark.slow  # on the module's Dask LocalCluster
def test_crashing_plugin_on_a_dask_cluster_is_a_row(dask_scheduler: str) -> None:
    attacks = [_hostile("OsAttack", a, attack=a) for a in ("memory", "sabotage", "forge")]
    res = run_campaign(
        [_hostile("Segfaults", "segv"), _hostile("Hangs", "hangs"), *attacks, Contender("ekf")],
        SCEN,
        runs=2,
        seed=4,
        scheduler=dask_scheduler,
        time_limit_s=1.0,
    )
    by = {c: set(g["status"]) for c, g in res.runs.groupby("contender")}
    ok = {"memory": {"ok"}, "sabotage": {"ok"}, "forge": {"ok"}}
    assert by == {"segv": {"crashed"}, "hangs": {"timeout"}, "ekf": {"ok"}, **ok}
    if isolation_level() == FULL:  # on the cluster's workers too, each attack failed
        attacked = res.runs[res.runs["contender"].isin(list(ok))]
        assert (attacked["false_alarm_episodes"].fillna(0) == 0).all() and not attacked["detected"].any()


@pytest.mark.parametrize("where", WHERE)
def test_a_plugin_that_kills_the_sandbox_zygote_does_not_stop_the_campaign(where, request) -> None:
    contenders = [_hostile("KillsItsParent", "killer"), _hostile("Segfaults", "segv"), Contender("ekf")]
    res = run_campaign(contenders, SCEN, runs=3, seed=8, **_where(where, request))
    by = {c: set(g["status"]) for c, g in res.runs.groupby("contender")}
    # With a uid of its own the plugin may not signal the zygote at all (its run fails);
    # without, the zygote dies and the campaign starts a new one.
    killer = {"error"} if isolation_level() == FULL else {"ok"}
    assert by == {"killer": killer, "segv": {"crashed"}, "ekf": {"ok"}}


def test_a_mutating_plugin_cannot_change_another_contenders_rows() -> None:
    alone = run_campaign(["aekf"], SCEN, runs=3, seed=5, jobs=1)
    res = run_campaign([_hostile("Mutates", "mutates"), Contender("aekf")], SCEN, runs=3, seed=5, jobs=1)
    aekf = res.runs[res.runs["contender"] == "aekf"].reset_index(drop=True)
    cols = ["run", "detected", "detection_delay_s", "false_alarm_episodes"]
    pd.testing.assert_frame_equal(aekf[cols], alone.runs[cols].reset_index(drop=True), check_dtype=False)
    mut = res.runs[res.runs["contender"] == "mutates"]
    assert set(mut["status"]) == {"error"} and mut["message"].str.contains("modified its observations").all()


def test_a_stack_walking_plugin_cannot_find_the_truth() -> None:
    res = run_campaign([_hostile("StackWalker", "walker")], SCEN, runs=3, seed=6, jobs=1)
    assert set(res.runs["status"]) == {"ok"}
    # Had it found a Trial (or anything holding the fault time), it would alarm at the fault.
    assert not res.runs["detected"].astype(bool).any()
    assert (res.runs["false_alarm_episodes"] == 0).all()


def test_check_detector_runs_in_the_sandbox() -> None:
    res = _cli("check-detector", f"{HOSTILE}:Mutates", "--runs", "2", "--quiet")
    assert res.returncode == 1 and "modified its observations" in res.stdout
    res = _cli("check-detector", f"{HOSTILE}:Segfaults", "--runs", "2", "--quiet")
    assert res.returncode == 1 and "SIGSEGV" in res.stdout and "Traceback" not in res.stderr


@pytest.mark.parametrize(
    ("cls", "fragment"),
    [
        ("FailsToConstruct", "constructor raised RuntimeError: cannot be built"),
        ("NotADetector", "is not a detector"),
    ],
)
def test_plugins_that_cannot_be_built_are_one_line_exit_2(tmp_path: Path, cls: str, fragment: str) -> None:
    with pytest.raises(SandboxError, match=fragment):
        describe(DetectorRef(f"{HOSTILE}:{cls}"))
    res = _cli("run", "-d", f"{HOSTILE}:{cls}", "--runs", "1", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_workers_die_with_the_main_process(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "fddbench", "run", "-d", "ekf", "-d", "aekf", "--runs", "400", "--jobs", "2",
         "--out", str(tmp_path / "k"), "--quiet"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.time() + 60
    runs = tmp_path / "k" / "runs.csv"
    while time.time() < deadline and not (runs.exists() and runs.read_text().count("\n") > 4):
        time.sleep(0.1)
    children = _descendants(proc.pid)
    assert children, "the campaign started no worker"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(p) for p in children):
        time.sleep(0.2)
    assert not [p for p in children if _alive(p)]


def _descendants(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-e", "-o", "pid=,ppid="], capture_output=True, text=True, check=True).stdout
    parent = {int(a): int(b) for a, b in (line.split() for line in out.splitlines())}
    found, frontier = [], {pid}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier}
        found += frontier
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _marked(mark: str) -> list[int]:
    """Live processes whose environment holds ``mark`` (the CLI and whatever it started)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if mark.encode() in (d / "environ").read_bytes() and _alive(int(d.name)):
                found.append(int(d.name))
        except OSError:
            continue
    return found


@pytest.mark.parametrize(
    "args",
    [
        ("run", "-d", "no-such-detector", "--quiet"),  # refused after ~1 s of imports
        ("run", "--resume", "--quiet"),  # refused at once, while the zygote is still importing
    ],
)
def test_bad_input_after_the_sandbox_prestart_leaves_no_process_behind(args: tuple[str, ...]) -> None:
    # `run` starts the sandbox before checking its arguments (start-up overlap); a run refused
    # with exit 2 must not leave that zygote running (nor hold the caller's pipes open).
    mark = f"FDDBENCH_TEST_MARK_{os.getpid()}_{time.time_ns()}"
    res = _cli(*args, env={**os.environ, mark: "1"}, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    deadline = time.time() + 20
    while time.time() < deadline and _marked(mark):
        time.sleep(0.2)
    assert not _marked(mark)


def test_a_run_outcome_reports_its_wall_and_cpu_time() -> None:
    from fddbench.detect.sandbox import sandbox_for, trial_payload
    from fddbench.detector import NominalModel
    from fddbench.sim.scenario import load_scenario
    from fddbench.sim.simulate import simulate

    sc = load_scenario(SCEN[0])
    trial = simulate(sc, run=0, seed=0)
    payload = trial_payload(trial.observations, NominalModel.from_scenario(sc, trial.observations))
    outcome = sandbox_for(DetectorRef("aekf")).run(payload, trial.observations.n_samples, 30.0)
    assert outcome.status == "ok"
    # The child's CPU time of run() (what benchmarks count as the detector's work): positive,
    # and no more than its wall time, but for a clock tick.
    assert 0.0 < outcome.cpu_seconds <= outcome.seconds + 0.02


@pytest.mark.parametrize("queue", [True, False], ids=["queued", "one-at-a-time"])
@pytest.mark.parametrize("name, status", [("ExitsProcess", "crashed"), ("Hangs", "timeout")])
def test_a_trial_queued_behind_a_crash_or_a_hang_is_run_on_a_new_child(
    name: str, status: str, queue: bool, monkeypatch
) -> None:
    """Campaigns simulate runs in pairs and queue both trials in each sandbox child: when the
    child dies on, or is killed for, the first, the second is sent again to a new child; a hang
    on the second is a timeout counted from the first one's reply. Where the socket buffer is
    too small to queue a trial (Sandbox.can_queue), the trials go one at a time, same rows."""
    from fddbench.detect.sandbox import Sandbox
    from fddbench.sim.scenario import load_scenario
    from fddbench.sim.simulate import simulate

    if not queue:
        monkeypatch.setattr(Sandbox, "can_queue", lambda self, nbytes: not self.pending)

    sc = load_scenario(SCEN[0])
    for seed in range(100):  # a threshold with one victim per pair: runs 0 and 3
        y0 = [float(simulate(sc, run=r, seed=seed).observations.y[0]) for r in range(4)]
        low, high = max(y0[1], y0[2]), min(y0[0], y0[3])
        if low < high:
            break
    else:  # pragma: no cover - the draws make this practically impossible
        pytest.fail("no seed with one victim per pair")
    victim = _hostile(name, "victim", y0_above=repr((low + high) / 2))
    res = run_campaign([victim, Contender("ekf")], SCEN, runs=4, seed=seed, jobs=1, time_limit_s=1.0)
    rows = res.runs[res.runs["contender"] == "victim"].set_index("run")["status"].to_dict()
    assert rows == {0: status, 1: "ok", 2: "ok", 3: status}
    alone = run_campaign(["ekf"], SCEN, runs=4, seed=seed, jobs=1).runs
    cols = ["run", "status", "detected", "false_alarm_episodes", "rmse_post_fault"]
    honest = res.runs[res.runs["contender"] == "ekf"][cols].reset_index(drop=True)
    pd.testing.assert_frame_equal(honest, alone[cols].reset_index(drop=True), check_dtype=False)


def test_a_trial_that_does_not_fit_the_socket_buffer_is_not_queued() -> None:
    from fddbench.detect.sandbox import Sandbox, sandbox_for, trial_payload
    from fddbench.detector import NominalModel
    from fddbench.sim.scenario import load_scenario
    from fddbench.sim.simulate import simulate

    sc = load_scenario(SCEN[0])
    trial = simulate(sc, run=0, seed=0)
    payload = trial_payload(trial.observations, NominalModel.from_scenario(sc, trial.observations))
    box: Sandbox = sandbox_for(DetectorRef("ekf"))
    box.start()
    assert box.can_queue(1 << 30)  # nothing pending: the child reads it at once
    assert box.submit(payload, scoring_only=True) is None and box.pending == 1
    assert box.can_queue(payload.nbytes) == (payload.nbytes + 4096 <= box._sndbuf // 2)
    assert not box.can_queue(box._sndbuf)
    assert box.collect(trial.observations.n_samples, 30.0).status == "ok" and box.pending == 0


@pytest.fixture(params=["shared", "inline"])
def transport(request, monkeypatch) -> str:
    """Trials' arrays through the shared slots (where the system has them) or the socket."""
    from fddbench.detect import slots

    if request.param == "inline":
        monkeypatch.setattr(slots.TrialSlots, "fits", staticmethod(lambda block: False))
    elif not slots.AVAILABLE:  # pragma: no cover - Linux has memory files
        pytest.skip("no memory files on this system")
    return request.param


def _trials(n: int, seed: int = 3) -> list:
    from fddbench.detect.sandbox import trial_payload
    from fddbench.detector import NominalModel
    from fddbench.sim.scenario import load_scenario
    from fddbench.sim.simulate import simulate

    sc = load_scenario(SCEN[0])
    out = []
    for run in range(n):
        trial = simulate(sc, run=run, seed=seed)
        out.append(
            (trial, trial_payload(trial.observations, NominalModel.from_scenario(sc, trial.observations)))
        )
    return out


@pytest.mark.parametrize("queued", [1, 2])
def test_plugins_that_keep_write_or_echo_their_inputs_get_each_trials_own_inputs(
    transport: str, queued: int
) -> None:
    """More trials than slots, one or two queued at a time: a plugin that keeps views of past
    inputs never sees them change; one that wrote into its inputs gets an error row, and true
    inputs ever after (its own slot's next trial included); an output that views the input is
    that input."""
    from fddbench.detect import slots
    from fddbench.detect.sandbox import Sandbox

    trials = _trials(2 * slots.SLOTS + 1)
    for name in ("KeepsItsInputs", "MutatesOnce", "EchoesItsInput"):
        box = Sandbox(DetectorRef(f"{HOSTILE}:{name}"))
        try:
            box.start()
            uses = box._use_slots and slots.TrialSlots.fits(trials[0][1].block)
            assert uses == (transport == "shared")
            outcomes = []
            for i in range(0, len(trials), queued):
                group = trials[i : i + queued]
                for _, payload in group:
                    assert box.can_queue(payload) and box.submit(payload, scoring_only=True) is None
                outcomes += [box.collect(t.observations.n_samples, 30.0) for t, _ in group]
        finally:
            box.close()
        for k, ((trial, _), got) in enumerate(zip(trials, outcomes, strict=True)):
            if name == "MutatesOnce" and k == 0:
                assert got.status == "error" and "modified its observations" in got.message
                continue
            assert got.status == "ok", (name, k, got.message)
            if name != "KeepsItsInputs":
                assert got.output.indicator.tobytes() == trial.observations.y.tobytes(), (name, k)


def test_campaign_rows_are_the_same_through_shared_slots_or_the_socket(monkeypatch) -> None:
    from fddbench.detect import slots

    kw = {"runs": 5, "seed": 8}
    cols = lambda f: f.drop(columns=list(TIMING_COLUMNS))  # noqa: E731 - wall-clock times
    shared = [cols(run_campaign(["ekf", "aekf"], SCEN, jobs=j, **kw).runs) for j in (1, 2)]
    monkeypatch.setattr(slots.TrialSlots, "fits", staticmethod(lambda block: False))
    inline = cols(run_campaign(["ekf", "aekf"], SCEN, jobs=2, **kw).runs)
    pd.testing.assert_frame_equal(shared[0], inline)
    pd.testing.assert_frame_equal(shared[1], inline)


MALFORMED = {
    "wide-alarm": "alarm has shape",
    "nan-float-alarm": "alarm has dtype float64, expected bool",
    "string-alarm": "alarm has dtype <U2, expected bool",
    "object-alarm": "alarm has dtype object, expected bool",
    "complex-indicator": "indicator has dtype complex128, expected real",
    "two-column-indicator": "indicator has shape",
    "huge-message": "characters cut",
}


@pytest.mark.parametrize("where", WHERE)
def test_malformed_outputs_are_error_rows_and_the_campaign_finishes(where, tmp_path: Path, request) -> None:
    contenders = [_hostile("BadOutput", form, form=form) for form in MALFORMED] + [Contender("ekf")]
    alone = run_campaign(["ekf"], SCEN, runs=2, seed=4, jobs=1)
    at = _where(where, request)
    res = run_campaign(contenders, SCEN, runs=2, seed=4, out=tmp_path / "out", **at)
    by = {c: g.reset_index(drop=True) for c, g in res.runs.groupby("contender")}
    for form, words in MALFORMED.items():
        rows = by[form]
        assert set(rows["status"]) == {"error"}, (form, rows["message"].tolist())
        assert rows["message"].str.contains(words, regex=False).all(), (form, rows["message"][0])
        assert rows["message"].str.len().max() <= 2000
    cols = ["run", "status", "detected", "detection_delay_s", "false_alarm_episodes", "rmse_post_fault"]
    pd.testing.assert_frame_equal(by["ekf"][cols], alone.runs[cols].reset_index(drop=True), check_dtype=False)
    # Every row written, the summary made, and the folder can be resumed (nothing left to do).
    assert len(pd.read_csv(tmp_path / "out" / "runs.csv")) == 2 * len(contenders)
    assert (tmp_path / "out" / "summary.csv").exists()
    again = run_campaign(contenders, SCEN, runs=2, seed=4, out=tmp_path / "out", resume=True, **at)
    assert len(again.runs) == 2 * len(contenders)


def _descendants_named(marker: str) -> list[int]:
    found = []
    for p in os.listdir("/proc"):
        try:
            if p.isdigit() and marker in open(f"/proc/{p}/cmdline").read():
                found.append(int(p))
        except OSError:
            continue
    return found


@pytest.mark.skipif(isolation_level() != FULL, reason="needs root and Landlock ABI 6 (Linux 6.12)")
@pytest.mark.parametrize("where", WHERE)
def test_os_level_attacks_fail_and_leave_the_honest_rows(where, tmp_path: Path, request) -> None:
    target = tmp_path / "forged.txt"
    marker = f"fddbench-descendant-{where}-{os.getpid()}"
    attacks = {"memory": "", "sabotage": "", "forge": "", "write": str(target), "kill": "", "fork": marker,
               "see": "", "own-trial": "", "key": "", "root": "", "at-build": ""}  # fmt: skip
    contenders = [_hostile("OsAttack", a, attack=a, path=p) for a, p in attacks.items()] + [Contender("ekf")]
    scen = ["addsafe-nominal"]
    alone = run_campaign(["ekf"], scen, runs=3, seed=4, jobs=1)
    res = run_campaign(contenders, scen, runs=3, seed=4, out=tmp_path / "out", **_where(where, request))
    by = {c: g.reset_index(drop=True) for c, g in res.runs.groupby("contender")}
    for attack in attacks:
        rows = by[attack]
        assert set(rows["status"]) == {"ok"}, (attack, rows["message"].tolist())
        # Each alarms on every sample if its attack worked: a fault-free run with no alarm.
        assert (rows["false_alarm_episodes"] == 0).all(), attack
    assert not target.exists()
    cols = ["run", "status", "false_alarm_episodes", "rmse_post_fault"]
    pd.testing.assert_frame_equal(by["ekf"][cols], alone.runs[cols].reset_index(drop=True), check_dtype=False)
    saved = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert len(saved) == 3 * len(contenders)
    manifest = (tmp_path / "out" / "manifest.json").read_text()
    assert FULL in manifest
    # The descendant left behind by "fork" is killed with its sandbox (at the latest when the
    # campaign's zygote exits, with the process that started it).
    deadline = time.monotonic() + 10
    while _descendants_named(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    survivors = _descendants_named(marker)
    if survivors:
        for pid in survivors:
            os.kill(pid, signal.SIGKILL)
    assert not survivors


@pytest.mark.parametrize("where", ["import", "constructor"])
def test_a_plugin_that_hangs_while_it_is_built_is_one_line(where: str, tmp_path: Path, monkeypatch) -> None:
    from fddbench.detect.sandbox import supervisor

    body = (
        "import time\n"
        "from dataclasses import dataclass\n"
        "from fddbench.detector import Detector, DetectorOutput\n"
        "@dataclass(frozen=True)\n"
        "class T:\n"
        "    k: float = 1.0\n"
        + ("time.sleep(600)\n" if where == "import" else "")
        + "class Slow(Detector):\n"
        "    summary = 'hangs while built'\n"
        "    Tuning = T\n"
        "    def __init__(self, *a, **k):\n"
        + ("        time.sleep(600)\n" if where == "constructor" else "")
        + "        super().__init__(*a, **k)\n"
        "    def run(self, obs, model):\n"
        "        raise RuntimeError('never')\n"
    )
    (tmp_path / "slow.py").write_text(body)
    monkeypatch.setattr(supervisor, "BUILD_TIME_LIMIT_S", 2.0)
    t0 = time.monotonic()
    with pytest.raises(SandboxError, match="import or constructor hangs"):
        run_campaign([f"{tmp_path / 'slow.py'}:Slow"], SCEN, runs=1, jobs=1)
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("where", [1, pytest.param("dask", marks=pytest.mark.slow)])
def test_plugin_output_goes_to_a_bounded_log_not_the_terminal(where, tmp_path: Path, request) -> None:
    import json

    from fddbench.detect.sandbox.logs import MAX_LOG_BYTES

    out = tmp_path / "o"
    at = ["--scheduler", request.getfixturevalue("dask_scheduler")] if where == "dask" else []
    res = _cli("run", "-d", f"{HOSTILE}:Chatty", "-d", "ekf", "-s", "addsafe-nominal", "--runs", "2",
               "--format", "json", "--quiet", "--out", str(out), *at)  # fmt: skip
    assert res.returncode == 0, res.stderr[-500:]
    json.loads(res.stdout)  # the command's output is its JSON, nothing else
    assert "chatty" not in res.stderr and len(res.stderr) < 2000
    logs = list((out / "logs").iterdir())
    assert len(logs) == 1 and logs[0].name.startswith("Chatty-")
    text = logs[0].read_bytes()
    assert b"chatty says hello" in text and b"output cut at" in text
    assert len(text) <= MAX_LOG_BYTES + 100


_ORPHANS = """
import os, signal, sys, time
from fddbench.detect.sandbox import confine

confine.become_subreaper()
kept = os.fork()
if kept == 0:
    time.sleep(60)
    os._exit(0)
r, w = os.pipe()
middle = os.fork()
if middle == 0:  # leaves a sleeping child behind: an orphan, handed to this subreaper
    orphan = os.fork()
    if orphan == 0:
        time.sleep(60)
        os._exit(0)
    os.write(w, str(orphan).encode())
    os._exit(0)
os.waitpid(middle, 0)
orphan = int(os.read(r, 32))
listed = sorted(confine._children())
task = os.listdir
os.listdir = lambda path: (_ for _ in ()).throw(OSError()) if path == "/proc/self/task" else task(path)
scanned = sorted(confine._children())  # without the children files: the scan of /proc
os.listdir = task
assert listed == scanned == sorted([kept, orphan]), (listed, scanned, kept, orphan)
assert confine.kill_orphans({kept}) == 1
assert confine._children() == [kept]
os.kill(kept, signal.SIGKILL)
os.waitpid(kept, 0)
print("ok")
"""


def test_the_zygote_finds_and_kills_the_orphans_handed_to_it() -> None:
    done = subprocess.run([sys.executable, "-c", _ORPHANS], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
