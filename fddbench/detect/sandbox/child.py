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
        token, changed = None, False
        try:
            if kind in wire.TRIAL_KINDS:
                if kind in wire.SLOT_KINDS:  # the arrays in a slot of the shared file
                    if reader is None:
                        raise RuntimeError("a trial in shared memory, but no shared file")
                    obs, model, block, token = wire.read_slot_trial(request, reader)
                else:  # inline: views of this child's own receive buffer
                    obs, model = wire.read_trial(request)
                    block = None
                before = wire.digest(obs, model, block)
                c0, t0 = time.process_time(), time.perf_counter()
                out = det.run(obs, model)
                seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
                changed = wire.digest(obs, model, block) != before
                if token is not None and reader is not None and block is not None:
                    changed = reader.changed(block, token) or changed
                if changed:
                    raise RuntimeError("the detector modified its observations or model in place")
                fault_class = getattr(out, "fault_class", None)
                threshold = getattr(out, "threshold", None)
                if isinstance(threshold, np.floating | np.integer):  # JSON has no numpy types
                    threshold = float(threshold)
                head = {"status": "ok", "seconds": seconds, "cpu_seconds": cpu, "fault_class": fault_class,
                        "threshold": threshold, **step_cost(det, cpu, len(obs.t))}  # fmt: skip
                arrays = wire.output_arrays(out, kind in wire.SCORING_KINDS, len(obs.t))
                now = time.process_time()  # everything but the send: it is counted next time
                head["child_cpu_seconds"], replied = now - replied, now
                reply = wire.pack(head, arrays)
            elif kind is wire.Kind.FRESH:
                det = build()
                reply = wire.pack({"status": "ok"})
            elif kind is wire.Kind.PICKLED:
                det = pickle.loads(pickle.dumps(det))
                reply = wire.pack({"status": "ok"})
            elif kind is wire.Kind.TRAIN:  # copies: the views die with this receive buffer
                obs, model = copy.deepcopy(wire.read_trial(request))
                training.append((obs, model))
                obs = model = None  # type: ignore[assignment]
                reply = wire.pack({"status": "ok"})
            elif kind is wire.Kind.FIT:
                c0, t0 = time.process_time(), time.perf_counter()
                det.fit([o for o, _ in training], [m for _, m in training])
                state = pickle.dumps(det, protocol=pickle.HIGHEST_PROTOCOL)
                training.clear()
                reply = wire.pack({"status": "ok", "state": base64.b64encode(state).decode("ascii"),
                                   "seconds": time.perf_counter() - t0,
                                   "cpu_seconds": time.process_time() - c0})  # fmt: skip
            else:
                return
        except BaseException as exc:  # SystemExit and KeyboardInterrupt included: the run's error
            reply = wire.pack({"status": "error", "message": wire.one_line(exc)})
        if token is not None and reader is not None:
            # Before the reply: once it is read, the supervisor may write this slot again.
            obs = model = block = out = arrays = None  # type: ignore[assignment]
            reader.release(token, changed)
        conn.send(*reply)
