"""The supervisor's side of the sandbox: one child process per contender, its runs as outcomes.

The process that simulates a trial (the *supervisor*) never imports or runs plugin code. Each
contender gets a long-lived child (:mod:`.child`), forked by the zygote (:mod:`.zygote`). The
supervisor enforces the time limit by killing the child, never by a signal into compiled code.
A child that dies (segfault, ``os._exit``, the OOM killer) is that run's ``crashed`` row; the
next run starts a new child.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...detector import DetectorOutput, NominalModel, Observations
from ...errors import InputError
from ...score.results import Status
from .. import slots as shared_slots
from ..channel import Channel
from ..identity import plugin_file_hash
from ..outputs import divergence, head_of
from . import logs, wire, zygote

#: Send buffer asked for a sandbox's socket [bytes] (the system caps it: ``net.core.wmem_max``).
QUEUE_BUFFER_BYTES = 4 << 20
#: Whether trials' arrays go to the children through shared memory when the system allows
#: (:mod:`fddbench.detect.slots`); else through the socket, inline.
SHARED_TRIALS = shared_slots.AVAILABLE


@dataclass(frozen=True)
class Outcome:
    """Result of one sandboxed run: ``status`` is ``ok``, ``error``, ``timeout`` or ``crashed``."""

    status: Status
    output: DetectorOutput | None
    message: str
    seconds: float
    #: CPU time of the child process during ``run`` [s] (NaN when the child did not report it).
    cpu_seconds: float = float("nan")
    #: CPU time of the child process since its previous output [s]: ``run`` and the sandbox's
    #: own work around it (receiving, reading, checking, packing), for the campaign benchmark.
    child_cpu_seconds: float = float("nan")
    #: Cost per sample measured in the child: a streaming step's median and 99.9th percentile,
    #: else the run time per sample for both [s].
    step_s: tuple[float, float] = (float("nan"), float("nan"))
    #: The child died or ran past the limit while it held this trial in a batch with others:
    #: which of them caused it is unknown, so the caller runs the trial again alone.
    retry: bool = False


#: Longest a detector's import and construction may take [s] (they run before its first trial,
#: outside the per-run time limit): a plugin that hangs there is one line, not a hang.
BUILD_TIME_LIMIT_S = 120.0


class SandboxError(InputError):
    """The detector cannot be built (bad reference, tuning, key, or its constructor raised)."""


def _past_limit(time_limit_s: float) -> str:
    return f"stopped by the harness: the detector ran past the {time_limit_s:g} s time limit"


def _describe_exit(code: int | None) -> str:
    """How a detector's process ended on its own (the harness had not stopped it)."""
    if code is None:
        return "died (exit status unknown; not stopped by the harness)"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        return f"killed by signal {name} (not sent by the harness)"
    return f"exited with code {code}"


class Sandbox:
    """A detector in a child process; :meth:`run` sends it one trial's observations.

    Parameters
    ----------
    ref : DetectorRef
        What to build in the child.
    """

    def __init__(self, ref: wire.DetectorRef) -> None:
        self.ref = ref
        self.info: dict[str, Any] | None = None
        self._pid: int | None = None
        self._zygote: zygote.Zygote | None = None
        self._conn: Any = None
        self._source: str | None = None
        # Send times of the trials the child has not answered yet (oldest first): several may be
        # queued, so that it goes from one to the next without waiting for its supervisor. With
        # each, the size of its batch (1: sent alone) and whether it is the batch's first, whose
        # reply comes when all its trials are done.
        self._pending: deque[tuple[float, int, bool]] = deque()
        #: The replies of a batch's later trials, which came in one message with its first's.
        self._replies: deque[tuple[dict[str, Any], dict[str, np.ndarray]]] = deque()
        self._last_reply = 0.0
        self._sndbuf = 0
        #: The shared file whose slots carry the trials' arrays (None: every trial inline), and
        #: whether the running child maps it.
        self._slots: shared_slots.TrialSlots | None = None
        self._use_slots = False

    def can_queue(self, payload: wire.TrialPayload | int) -> bool:
        """Whether a trial (its payload, or an inline payload of that many bytes) can be sent now
        without the send ever waiting on the child's current run.

        A child with nothing pending reads at once: anything goes. A trial in a slot needs a
        free slot (fewer than :data:`~fddbench.detect.slots.SLOTS` pending). An inline trial
        must fit whole in the socket's buffer, as the child reads a trial only after answering
        the one before (the kernel takes a message of up to half of ``SO_SNDBUF`` at once).
        """
        if not self._pending:
            return True
        if isinstance(payload, wire.TrialPayload):
            if self._slotted(payload):
                return len(self._pending) < shared_slots.SLOTS
            payload = payload.nbytes
        return payload + 4096 <= self._sndbuf // 2

    def _slotted(self, payload: wire.TrialPayload) -> bool:
        """Whether ``payload``'s arrays go through a slot (the running child maps the shared
        file, and they fit one), not inline through the socket."""
        return self._use_slots and shared_slots.TrialSlots.fits(payload.block)

    @property
    def pending(self) -> int:
        """Trials sent to the running child and not collected yet (0 once it was stopped: a
        trial sent to a child that died or was killed has to be sent again)."""
        return len(self._pending)

    def start(self) -> dict[str, Any]:
        """Start the child (unless it runs) and return what it reported about the detector.

        Raises
        ------
        SandboxError
            When the detector cannot be built; the message names the plugin.
        """
        source = plugin_file_hash(self.ref.detector)
        if self._pid is not None and self.info is not None and (source == self._source or self._pending):
            return self.info  # an edited plugin file gets a new child, once this one's queue is empty
        self._stop()
        self._source = source
        import socket

        mine, theirs = socket.socketpair()
        # Room for a queued trial (see can_queue): as much as the system allows, up to 4 MB.
        try:
            mine.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, QUEUE_BUFFER_BYTES)
        except OSError:
            pass
        self._sndbuf = mine.getsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF)
        if self._slots is None and SHARED_TRIALS:
            try:  # kept for the sandbox's life: a restarted child maps the same file
                self._slots = shared_slots.TrialSlots()
            except OSError:  # no memory files here: every trial goes inline
                self._slots = None
        out_r, out_w = os.pipe()
        fds = [theirs.fileno(), out_w] + ([self._slots.child_fd] if self._slots is not None else [])
        try:
            self._zygote = zygote.connection()
            self._pid = self._zygote.fork(self.ref, fds)
        except (OSError, ValueError):  # the zygote died: start a new one, once
            zygote.forget_zygote()
            self._zygote = zygote.connection()
            self._pid = self._zygote.fork(self.ref, fds)
        theirs.close()
        os.close(out_w)
        logs.collect_output(out_r, self.ref)
        self._conn = Channel(mine)
        try:
            got = self._receive(BUILD_TIME_LIMIT_S)
        except TimeoutError:
            self._stop()
            raise SandboxError(
                self.ref.detector, "", f"building the detector took longer than {BUILD_TIME_LIMIT_S:g} s "
                "(its import or constructor hangs)",
            ) from None  # fmt: skip
        if got is None:
            code = self._stop(grace_s=1.0)
            raise SandboxError(
                self.ref.detector, "", f"detector process {_describe_exit(code)} while starting"
            )
        info = got[0]
        if not info.get("ok"):
            self._stop()
            source, key, problem, allowed = (None if v is None else str(v) for v in info["error"])
            raise SandboxError(source or self.ref.detector, key or "", problem or "error", allowed)
        self.info = info
        self._use_slots = self._slots is not None and bool(info.get("slots"))
        return info

    def close(self) -> None:
        """Stop the child and free its trial slots."""
        self._stop()
        if self._slots is not None:
            self._slots.close()
            self._slots = None

    def _alive(self) -> bool:
        return (
            self._pid is not None and self._zygote is not None and self._zygote.exit_code(self._pid) is None
        )

    def _stop(self, grace_s: float = 0.0) -> int | None:
        """Kill the child if it still runs; return its exit code (negative: the signal).

        ``grace_s``: how long a child whose socket closed may take to end on its own before it
        is killed (its relay, :mod:`.namespaces`, exits just after it), so that its own exit
        code or signal is the one reported."""
        pid, self._pid, self.info = self._pid, None, None
        self._pending.clear()
        self._replies.clear()
        self._use_slots = False
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if pid is None or self._zygote is None:
            return None
        try:
            deadline = time.monotonic() + grace_s
            while grace_s > 0 and self._zygote.exit_code(pid) is None and time.monotonic() < deadline:
                time.sleep(0.002)
            if self._zygote.exit_code(pid) is None:
                os.kill(pid, signal.SIGKILL)
            return self._zygote.exit_code(pid, wait=True)
        except ProcessLookupError:
            return self._zygote.exit_code(pid, wait=True)
        except (OSError, ValueError):  # the zygote is gone: kill the orphan directly
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
            zygote.forget_zygote()
            return None

    def _receive(self, timeout: float | None) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
        """Next message; None when the child died or sent garbage; TimeoutError past ``timeout``."""
        got = self._receive_replies(timeout, 1)
        return None if got is None else got[0]

    def _receive_replies(
        self, timeout: float | None, count: int
    ) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]] | None:
        """The next message, holding ``count`` replies (a batch's, :func:`wire.pack_replies`;
        one: any other); None when the child died or sent garbage (another count of replies
        included); TimeoutError past ``timeout``."""
        conn = self._conn
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = 0.5 if deadline is None else max(0.0, min(0.5, deadline - time.monotonic()))
            try:
                if conn.poll(wait):
                    replies = wire.unpack_replies(conn.recv(wire.MAX_MESSAGE_BYTES))
                    return replies if len(replies) == count else None
            except (EOFError, OSError):
                return None
            except Exception:  # a malformed message: the child is broken
                return None
            if deadline is not None and time.monotonic() >= deadline:
                raise TimeoutError
            if not self._alive():
                return None

    def submit(self, payload: wire.TrialPayload, scoring_only: bool = False) -> Outcome | None:
        """Send one trial (see :func:`trial_payload`) without waiting; an Outcome if that failed.

        ``scoring_only`` asks for what scoring needs (alarm, indicator, estimate, variance),
        not the state estimates and traces that figures use.
        """
        return self.submit_batch([payload], scoring_only)[0]

    def submit_batch(
        self, payloads: list[wire.TrialPayload], scoring_only: bool = False
    ) -> list[Outcome | None]:
        """Send several trials without waiting; for each, an Outcome if its send failed.

        To a detector that batches (its class sets ``batches``) they go as one batch, which its
        child runs with ``run_batch`` (in lockstep, for the built-in filters); to any other one
        by one, queued. Either way :meth:`collect` then gives their outcomes in order.
        """
        try:
            info = self.start()
        except SandboxError as exc:
            return [Outcome("error", None, str(exc), 0.0)] * len(payloads)
        size = len(payloads) if len(payloads) > 1 and info.get("batches") else 1
        # The time limit counts from the send at the earliest: a child's start-up (fork, the
        # detector's construction, its code identity) is not its run, and took over 1 s on a
        # loaded machine.
        sent = time.perf_counter()
        try:
            if size > 1:
                self._conn.send(wire.Kind.BATCH.byte, wire.BATCH_HEAD.pack(size))
            for i, payload in enumerate(payloads):
                free = len(self._pending) < shared_slots.SLOTS
                if self._slots is not None and self._slotted(payload) and free:
                    # The arrays into the next slot, the rest (header, skeleton, slot) through
                    # the socket: the child maps the slot instead of receiving ~160 kB and copying.
                    head, skeleton, pad, block = payload.parts
                    offset = self._slots.put(block)
                    kind = wire.Kind.for_trial(scoring_only, in_slot=True)
                    self._conn.send(kind.byte, head, skeleton, pad, wire.OFFSET.pack(offset))
                else:
                    self._conn.send(wire.Kind.for_trial(scoring_only, in_slot=False).byte, *payload.parts)
                self._pending.append((sent, size, i == 0 or size == 1))
        except (OSError, ValueError):
            code = self._stop(grace_s=1.0)
            crashed = Outcome("crashed", None, f"detector process {_describe_exit(code)}", 0.0)
            return [crashed] * len(payloads)
        return [None] * len(payloads)

    def collect(self, n_samples: int, time_limit_s: float = 0.0) -> Outcome:
        """The outcome of the oldest trial sent by :meth:`submit` and not collected yet.

        The time limit counts from the moment the child could start the trial: its send, or,
        when it was queued behind another, the reply to that one. ``Outcome.seconds`` is the
        time the child spent in the detector's ``run``.
        """
        if not self._pending:  # the caller's mistake, or a child stopped since: never a hang
            return Outcome("crashed", None, "no trial is waiting for this detector's process", 0.0)
        sent, size, first = self._pending.popleft()
        begin = max(sent, self._last_reply)
        batched = size > 1
        remaining = None
        if time_limit_s > 0:
            # A batch's first reply comes when all its trials are done: the batch's limit is
            # theirs together (each trial's own time is checked below).
            budget = time_limit_s * (size if first else 1)
            remaining = max(0.0, budget - (time.perf_counter() - begin))
        got: tuple[dict[str, Any], dict[str, np.ndarray]] | None
        try:
            if self._replies:  # this batch's reply came with its first trial's
                got = self._replies.popleft()
            else:
                replies = self._receive_replies(remaining, size if first else 1)
                got = None if replies is None else replies[0]
                self._replies.extend(replies[1:] if replies else ())
        except TimeoutError:
            self._stop()
            elapsed = time.perf_counter() - begin
            return Outcome("timeout", None, _past_limit(time_limit_s), elapsed, retry=batched)
        self._last_reply = time.perf_counter()
        elapsed = self._last_reply - begin
        if got is None:
            code = self._stop(grace_s=1.0)
            message = f"detector process {_describe_exit(code)}"
            return Outcome("crashed", None, message, elapsed, retry=batched)
        header, arrays = got
        if header.get("status") != "ok":
            return Outcome("error", None, wire.short(str(header.get("message", "unknown error"))), elapsed)
        try:
            out = wire.output_from_arrays(
                arrays, n_samples, header.get("fault_class"), header.get("threshold")
            )
            seconds = float(header.get("seconds", elapsed))
            cpu = float(header.get("cpu_seconds", math.nan))
            child_cpu = float(header.get("child_cpu_seconds", math.nan))
            step_s = (
                float(header.get("step_s_median", math.nan)),
                float(header.get("step_s_p999", math.nan)),
            )
        except (ValueError, TypeError) as exc:
            return Outcome("error", None, wire.short(str(exc)), elapsed)
        if 0 < time_limit_s < seconds:
            # A reply that was already waiting when this process looked, late (a loaded machine
            # or a queued trial): the run itself took too long, whenever its reply was read.
            return Outcome("timeout", None, _past_limit(time_limit_s), seconds)
        diverged = divergence(out, n_samples)
        if diverged is not None:
            k, what = diverged
            message = f"diverged at sample {k}: {what}; scored on the {k} samples before"
            return Outcome("diverged", head_of(out, k), message, seconds, cpu, child_cpu, step_s)
        return Outcome("ok", out, "", seconds, cpu, child_cpu, step_s)

    def run(self, payload: wire.TrialPayload, n_samples: int, time_limit_s: float = 0.0) -> Outcome:
        """Send one trial and wait for its outcome; the plugin's faults are outcomes, not exceptions."""
        return self.submit(payload) or self.collect(n_samples, time_limit_s)

    def request(self, kind: wire.Kind) -> None:
        """Ask the child for :attr:`~.wire.Kind.FRESH` (a fresh instance) or
        :attr:`~.wire.Kind.PICKLED` (the instance replaced by its pickled copy) and wait."""
        if self._pending:
            raise RuntimeError("trials sent to this detector are still waiting to be collected")
        self.start()
        self._conn.send(kind.byte)
        got = self._receive(None)
        if got is None:
            code = self._stop(grace_s=1.0)
            raise RuntimeError(f"detector process {_describe_exit(code)}")
        if got[0].get("status") != "ok":
            raise RuntimeError(got[0].get("message", "unknown error"))


# One sandbox per detector reference and thread, kept while used: children start once per
# campaign worker, not once per run. The least recently used are stopped beyond the cap, so a
# sweep over many grid points does not keep a process per point.
_SANDBOXES: dict[tuple[wire.DetectorRef, int], Sandbox] = {}
_LOCK = threading.Lock()
MAX_SANDBOXES = 16


def sandbox_for(ref: wire.DetectorRef) -> Sandbox:
    """The calling thread's sandbox for ``ref`` (started on first use)."""
    key = (ref, threading.get_ident())
    evicted = []
    with _LOCK:
        sb = _SANDBOXES.pop(key, None) or Sandbox(ref)
        _SANDBOXES[key] = sb  # most recently used last
        while len(_SANDBOXES) > MAX_SANDBOXES:
            evicted.append(_SANDBOXES.pop(next(iter(_SANDBOXES))))
    for old in evicted:
        old.close()
    return sb


def describe(ref: wire.DetectorRef) -> dict[str, Any]:
    """Parameters, tuning source and code identity of ``ref``, reported by its sandbox.

    Raises
    ------
    SandboxError
        One line naming the plugin when it cannot be built.
    """
    return sandbox_for(ref).start()


def _after_fork_in_child() -> None:
    """A forked process starts with no sandbox of its own.

    Without this a campaign worker would talk to its parent's children over inherited sockets.
    """
    global _LOCK
    for sb in _SANDBOXES.values():
        if sb._conn is not None:
            sb._conn.close()
        if sb._slots is not None:
            sb._slots.close()
    _SANDBOXES.clear()
    _LOCK = threading.Lock()


os.register_at_fork(after_in_child=_after_fork_in_child)


class SandboxedDetector:
    """A detector-like handle on a sandbox, for the contract checks (``check-detector``).

    ``run`` sends the trial to the child and returns its output (a failed run raises
    ``RuntimeError`` naming the status); ``params`` is what the child reported. Handles made by
    one :class:`SandboxedFactory` share one child; each new handle rebuilds the detector there.
    """

    def __init__(self, box: Sandbox, time_limit_s: float) -> None:
        self.box, self.time_limit_s = box, time_limit_s

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Run in the child; raise when the run did not succeed."""
        outcome = self.box.run(
            wire.trial_payload(observations, model), observations.n_samples, self.time_limit_s
        )
        if outcome.output is None:
            raise RuntimeError(f"{outcome.status}: {outcome.message}")
        return outcome.output

    def params(self) -> dict[str, Any]:
        """The parameters the child reported."""
        return dict(self.box.start()["params"])

    def pickled(self) -> SandboxedDetector:
        """This detector replaced, in its child, by a pickled and unpickled copy of itself."""
        self.box.request(wire.Kind.PICKLED)
        return self


class SandboxedFactory:
    """``factory()`` gives a fresh detector built in one shared child (see :class:`SandboxedDetector`)."""

    def __init__(self, ref: wire.DetectorRef, time_limit_s: float = 60.0) -> None:
        self.box = Sandbox(ref)
        self.time_limit_s = time_limit_s
        self._made = 0

    def __call__(self) -> SandboxedDetector:
        if self._made:
            self.box.request(wire.Kind.FRESH)
        self._made += 1
        return SandboxedDetector(self.box, self.time_limit_s)

    def close(self) -> None:
        """Stop the child."""
        self.box.close()
