"""The sandbox child: builds one detector and runs the trials its supervisor sends.

A child is forked from the zygote (:mod:`.zygote`), so its memory holds no trial, truth or
seed. It receives, per run, its own copy of the ``Observations`` and the ``NominalModel`` (a
detector that changes them in place gets an error row), and answers with the output's arrays
(:func:`.wire.pack`). ``SystemExit`` and ``KeyboardInterrupt`` from a plugin are that run's
``error`` row. A child exits when its supervisor's end of the socket closes.
"""

from __future__ import annotations

import base64
import copy
import dataclasses
import os
import pickle
import signal
import threading
import time
from typing import Any

import numpy as np

from ...errors import InputError
from .. import slots as shared_slots
from ..identity import code_identity
from . import wire
from .confine import confine

#: How often a child checks that its supervisor is alive [s].
WATCHDOG_PERIOD_S = 0.5


def _start_watchdog(gone: Any, cleanup: Any = None) -> None:
    def loop() -> None:
        while not gone():
            time.sleep(WATCHDOG_PERIOD_S)
        if cleanup is not None:
            cleanup()
        os._exit(3)

    threading.Thread(target=loop, name="fddbench-watchdog", daemon=True).start()


def watch_parent(cleanup: Any = None, parent: int | None = None) -> None:
    """Exit this process soon after its parent exits (a daemon thread watches the parent pid).

    Used by campaign workers and the zygote, so that killing the main process (``kill -9`` or
    SIGTERM) leaves no process behind. A dead parent is seen as a change of ``getppid()``
    (re-parenting happens at exit), not by signalling the pid: an exited but unreaped parent
    would still answer.

    Parameters
    ----------
    cleanup : callable, optional
        Called before this process exits.
    parent : int, optional
        The pid expected as parent (default: the current one), so that a parent that exited
        before this call is seen too.
    """
    expected = os.getppid() if parent is None else parent
    _start_watchdog(lambda: os.getppid() != expected, cleanup)


def watch_peer(fd: int) -> None:
    """Exit this process soon after the other end of socket ``fd`` is closed.

    Parameters
    ----------
    fd : int
        A connected socket's descriptor: the child's end of its supervisor's socket.
    """
    import select

    poller = select.poll()
    poller.register(fd, select.POLLRDHUP | select.POLLHUP)
    _start_watchdog(lambda: any(ev & (select.POLLRDHUP | select.POLLHUP) for _, ev in poller.poll(0)))


def step_cost(det: Any, seconds: float, n: int) -> dict[str, float]:
    """The cost per sample, measured here: the median and 99.9th percentile of a streaming
    detector's steps, else ``seconds`` (the run's CPU time: a campaign runs many children on
    few cores, and the wall time would count the others' turns) per sample for both."""
    steps = getattr(det, "step_seconds_", None)
    if isinstance(steps, np.ndarray) and steps.shape == (n,) and n > 0 and np.all(np.isfinite(steps)):
        return {"step_s_median": float(np.median(steps)), "step_s_p999": float(np.quantile(steps, 0.999))}
    per = seconds / n if n else float("nan")
    return {"step_s_median": per, "step_s_p999": per}


def serve(conn: Any, ref: wire.DetectorRef, slots_fd: int | None = None) -> None:
    """The child's main loop: build the detector, then answer requests until told to stop.

    Parameters
    ----------
    conn : Channel
        The child's end of its socket to the supervisor.
    ref : DetectorRef
        What to build.
    slots_fd : int, optional
        A read-only descriptor of the supervisor's trial slots (:mod:`fddbench.detect.slots`),
        for trials whose arrays come in a slot, not inline.
    """
    watch_peer(conn.fileno())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    from ...detector import runs_batches
    from ..registry import load_detector_class, make_detector, resolve_tuning

    def build() -> Any:
        det = make_detector(ref.detector, ref.tuning, dict(ref.overrides), source=ref.source)
        if ref.fitted is None:
            return det
        # The fitted state this detector's own sandbox pickled: unpickled only here, confined.
        fitted = pickle.loads(ref.fitted)
        if type(fitted) is not type(det) or fitted.params() != det.params():
            raise TypeError("the fitted state is not an instance of this detector with this tuning")
        return fitted

    # Confined before the plugin is imported: its import and constructor run restricted too.
    extra = [ref.detector.rsplit(":", 1)[0], ref.tuning or ""]
    try:
        isolation = confine([p for p in extra if p and os.path.exists(p)])
    except OSError as exc:
        problem = f"cannot confine the detector's sandbox: {wire.one_line(exc)}"
        conn.send(*wire.pack({"ok": False, "error": [ref.detector, "", problem, None]}))
        return
    try:
        det = build()
        cls = load_detector_class(ref.detector)
        _, values, source = resolve_tuning(cls, ref.tuning)
        if not hasattr(det, "run") or not callable(det.run):
            raise TypeError(f"{type(det).__name__} has no run(observations, model) method")
        params = det.params()
        if not isinstance(params, dict):
            raise TypeError(f"params() returned {type(params).__name__}, expected dict")
        tuning = getattr(det, "tuning", None)
        is_instance = dataclasses.is_dataclass(tuning) and not isinstance(tuning, type)
        matches = not is_instance or params == dataclasses.asdict(tuning)  # type: ignore[arg-type]
        info = {
            "ok": True,
            "params": params,
            "tuning_source": source,
            "tuning_file_values": values,
            "code": code_identity(det),
            "id": str(getattr(cls, "id", "")),
            "params_match_tuning": matches,
            "isolation": isolation,
            "learns": bool(getattr(cls, "learns", False)),
            "batches": runs_batches(type(det)),
        }
    except InputError as exc:
        info = {"ok": False, "error": [exc.source, exc.key, exc.problem, exc.allowed]}
    except BaseException as exc:  # constructor or import of a plugin: its own one-line error
        info = {
            "ok": False,
            "error": [ref.detector, "", f"cannot build the detector: {wire.one_line(exc)}", None],
        }
    reader = None
    if slots_fd is not None and info["ok"]:
        try:
            reader = shared_slots.SlotReader(slots_fd)
        except (OSError, ValueError):  # cannot map it: the supervisor sends every trial inline
            reader = None
        info["slots"] = reader is not None
    conn.send(*wire.pack(info))
    if not info["ok"]:
        return
    replied = time.process_time()
    training: list[tuple[Any, Any]] = []
    while True:
        try:
            request = memoryview(conn.recv(wire.MAX_MESSAGE_BYTES))
        except (EOFError, OSError):
            return
        try:
            kind = wire.Kind(request[0]) if len(request) else None
        except ValueError:
            kind = None
        replies: list[Any] = []
        held: list[_Held | BaseException] = []
        expected = 1  # replies the supervisor waits for
        try:
            if kind in wire.TRIAL_KINDS:
                held.append(_read(kind, request, reader))
            elif kind is wire.Kind.BATCH:
                (expected,) = wire.BATCH_HEAD.unpack_from(request, 1)
                for _ in range(expected):  # the batch's trials follow, one request each
                    sub = memoryview(conn.recv(wire.MAX_MESSAGE_BYTES))
                    held.append(_read(wire.Kind(sub[0]) if len(sub) else None, sub, reader))
            elif kind is wire.Kind.FRESH:
                det = build()
                replies.append(wire.pack({"status": "ok"}))
            elif kind is wire.Kind.PICKLED:
                det = pickle.loads(pickle.dumps(det))
                replies.append(wire.pack({"status": "ok"}))
            elif kind is wire.Kind.TRAIN:  # copies: the views die with this receive buffer
                obs, model = copy.deepcopy(wire.read_trial(request))
                training.append((obs, model))
                obs = model = None  # type: ignore[assignment]
                replies.append(wire.pack({"status": "ok"}))
            elif kind is wire.Kind.FIT:
                c0, t0 = time.process_time(), time.perf_counter()
                det.fit([o for o, _ in training], [m for _, m in training])
                state = pickle.dumps(det, protocol=pickle.HIGHEST_PROTOCOL)
                training.clear()
                replies.append(wire.pack({"status": "ok", "state": base64.b64encode(state).decode("ascii"),
                                          "seconds": time.perf_counter() - t0,
                                          "cpu_seconds": time.process_time() - c0}))  # fmt: skip
            else:
                return
            if held:
                replies, replied = _run_trials(det, held, replied, reader)
        except BaseException as exc:  # SystemExit and KeyboardInterrupt included: the run's error
            replies = [wire.pack({"status": "error", "message": wire.one_line(exc)})] * expected
        if reader is not None:  # before the replies: once one is read, its slot may be written again
            _release(held, reader)
        held.clear()
        if kind is wire.Kind.BATCH:  # one message: one send here, one receive there
            conn.send(*wire.pack_replies(replies))
        else:
            for reply in replies:
                conn.send(*reply)


@dataclasses.dataclass
class _Held:
    """A trial read from a request, until its reply is sent."""

    kind: wire.Kind
    obs: Any
    model: Any
    block: Any
    token: Any
    before: Any
    changed: bool = False


def _read(kind: wire.Kind | None, request: memoryview, reader: Any) -> _Held | BaseException:
    """The trial of one request (its arrays inline or in a slot), or why it cannot be read."""
    try:
        if kind not in wire.TRIAL_KINDS:
            raise RuntimeError("a batch holds a request that is not a trial")
        if kind in wire.SLOT_KINDS:  # the arrays in a slot of the shared file
            if reader is None:
                raise RuntimeError("a trial in shared memory, but no shared file")
            obs, model, block, token = wire.read_slot_trial(request, reader)
        else:  # inline: views of this child's own receive buffer
            obs, model = wire.read_trial(request)
            block, token = None, None
        return _Held(kind, obs, model, block, token, wire.digest(obs, model, block))
    except Exception as exc:
        return exc


def _release(held: list[_Held | BaseException], reader: Any) -> None:
    """Give the trials' slots back to the supervisor.

    The held trials' own views of their slots are dropped first, so that a slot is made this
    child's (a copy of its pages, and a new mapping for the next trials) only when the
    detector kept a reference to its inputs.
    """
    for h in held:
        if isinstance(h, _Held):
            h.obs = h.model = h.block = None
    for h in held:
        if isinstance(h, _Held) and h.token is not None:
            reader.release(h.token, h.changed)


def _run_trials(
    det: Any, held: list[_Held | BaseException], replied: float, reader: Any
) -> tuple[list[Any], float]:
    """Run the trials read (one, or a batch through ``run_batch``) and pack each one's reply.

    A batch whose ``run_batch`` raises or returns something else than one output per trial is
    run again one trial at a time, so that a failing trial's error is its own row. The batch's
    time is shared among its trials in proportion to their samples. Returns the replies and
    the CPU clock at the last one (for ``child_cpu_seconds``).
    """
    good = [h for h in held if isinstance(h, _Held)]
    results: list[tuple[Any, float, float] | BaseException] = []
    outs = None
    if len(good) > 1:
        c0, t0 = time.process_time(), time.perf_counter()
        try:
            outs = list(det.run_batch([h.obs for h in good], [h.model for h in good]))
            if len(outs) != len(good):
                raise TypeError(f"run_batch returned {len(outs)} outputs for {len(good)} trials")
        except BaseException:  # each trial alone: the failing one's error is its own
            outs = None
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        if outs is not None:
            total = sum(len(h.obs.t) for h in good) or 1
            shares = [len(h.obs.t) / total for h in good]
            results = [(o, seconds * w, cpu * w) for o, w in zip(outs, shares, strict=True)]
    if outs is None:
        for h in good:
            c0, t0 = time.process_time(), time.perf_counter()
            try:
                results.append((det.run(h.obs, h.model), time.perf_counter() - t0, time.process_time() - c0))
            except BaseException as exc:  # SystemExit and KeyboardInterrupt included: the run's error
                results.append(exc)
    replies: list[Any] = []
    done = iter(results)
    packed: list[tuple[dict[str, Any], Any] | BaseException] = []
    for item in held:
        if not isinstance(item, _Held):
            packed.append(item)
            continue
        h, result = item, next(done)
        try:
            h.changed = wire.digest(h.obs, h.model, h.block) != h.before
            if h.token is not None and h.block is not None:
                h.changed = reader.changed(h.block, h.token) or h.changed
            if h.changed:
                raise RuntimeError("the detector modified its observations or model in place")
            if isinstance(result, BaseException):
                raise result
            out, seconds, cpu = result
            packed.append(_reply_parts(det, h, out, seconds, cpu))
        except BaseException as exc:
            packed.append(exc)
    now = time.process_time()  # everything but the sends: they are counted next time
    spent, ok = now - replied, [p for p in packed if not isinstance(p, BaseException)]
    for p in packed:
        if isinstance(p, BaseException):
            replies.append(wire.pack({"status": "error", "message": wire.one_line(p)}))
            continue
        head, arrays = p
        head["child_cpu_seconds"] = spent / len(ok)
        replies.append(wire.pack(head, arrays))
    return replies, now


def _reply_parts(det: Any, h: _Held, out: Any, seconds: float, cpu: float) -> tuple[dict[str, Any], Any]:
    """One trial's reply header and output arrays."""
    fault_class = getattr(out, "fault_class", None)
    threshold = getattr(out, "threshold", None)
    if isinstance(threshold, np.floating | np.integer):  # JSON has no numpy types
        threshold = float(threshold)
    n = len(h.obs.t)
    head = {"status": "ok", "seconds": seconds, "cpu_seconds": cpu, "fault_class": fault_class,
            "threshold": threshold, **step_cost(det, cpu, n)}  # fmt: skip
    return head, wire.output_arrays(out, h.kind in wire.SCORING_KINDS, n)
