"""The detector sandbox: every detector runs in a process of its own that never holds the truth.

The process that simulates a trial (the *supervisor*) never imports or runs plugin code. Each
contender gets a long-lived child process, forked from a clean fork server (so its memory and
call stack hold no ``Trial``, truth, sampled parameter or seed), which

- builds the detector from its reference, tuning and overrides, and reports its parameters and
  code identity (or the one-line error of a bad reference, tuning or constructor);
- receives, per run, its own copy of the ``Observations`` and the ``NominalModel`` (a detector
  that changes them in place gets an error row), and sends back the output's arrays as raw
  bytes described by a JSON header (no pickle: the supervisor never unpickles anything a
  plugin produced).

The supervisor enforces the time limit by killing the child, never by a signal into compiled
code. A child that dies (segfault, ``os._exit``, the OOM killer) is that run's ``crashed`` row;
the next run starts a new child. ``SystemExit`` and ``KeyboardInterrupt`` from a plugin are
that run's ``error`` row. Children exit when their supervisor dies.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import json
import math
import os
import pickle
import signal
import struct
import sys
import threading
import time
import typing
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..detector import DetectorOutput, NominalModel, Observations, output_problem
from ..errors import InputError
from . import slots as shared_slots
from .channel import Channel

#: How often a child checks that its supervisor is alive [s].
WATCHDOG_PERIOD_S = 0.5
#: Largest message a child may send (a 20 s run at 100 Hz is ~1 MB of outputs).
MAX_MESSAGE_BYTES = 1 << 30
#: Send buffer asked for a sandbox's socket [bytes] (the system caps it: ``net.core.wmem_max``).
QUEUE_BUFFER_BYTES = 4 << 20
_PRELOAD = ["numpy", "fddbench.detector", "fddbench.detect.registry"]
#: Whether trials' arrays go to the children through shared memory when the system allows
#: (:mod:`fddbench.detect.slots`); else through the socket, inline.
SHARED_TRIALS = shared_slots.AVAILABLE


@dataclass(frozen=True)
class DetectorRef:
    """What a sandbox builds: a detector id or file reference, a tuning and ``key=value`` overrides."""

    detector: str
    tuning: str | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    source: str = "--set"  # where the overrides came from, for error messages


@dataclass(frozen=True)
class Outcome:
    """Result of one sandboxed run: ``status`` is ``ok``, ``error``, ``timeout`` or ``crashed``."""

    status: str
    output: DetectorOutput | None
    message: str
    seconds: float
    #: CPU time of the child process during ``run`` [s] (NaN when the child did not report it).
    cpu_seconds: float = float("nan")
    #: CPU time of the child process since its previous output [s]: ``run`` and the sandbox's
    #: own work around it (receiving, reading, checking, packing), for the campaign benchmark.
    child_cpu_seconds: float = float("nan")


class SandboxError(InputError):
    """The detector cannot be built (bad reference, tuning, key, or its constructor raised)."""


# ---------------------------------------------------------------------------------------------
# The child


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
    would still answer. ``parent``: the pid expected as parent (default: the current one), so
    that a parent that exited before this call is seen too.
    """
    expected = os.getppid() if parent is None else parent
    _start_watchdog(lambda: os.getppid() != expected, cleanup)


def watch_peer(fd: int) -> None:
    """Exit this process soon after the other end of socket ``fd`` is closed (its supervisor exited)."""
    import select

    poller = select.poll()
    poller.register(fd, select.POLLRDHUP | select.POLLHUP)
    _start_watchdog(lambda: any(ev & (select.POLLRDHUP | select.POLLHUP) for _, ev in poller.poll(0)))


def _code_identity(obj: Any) -> dict[str, str]:
    """Hash of the module file that defines the detector class, and its distribution version."""
    cls = type(obj)
    out = {"class": f"{cls.__module__}:{cls.__qualname__}"}
    try:
        path = inspect.getsourcefile(cls)
        if path:
            with open(path, "rb") as fh:
                out["sha256"] = hashlib.sha256(fh.read()).hexdigest()
    except (OSError, TypeError):
        out["sha256"] = "unknown"
    try:
        found = _distribution_of(cls.__module__.split(".")[0])
        if found:
            out["distribution"] = found
    except Exception:  # metadata is informative only
        pass
    return out


@functools.lru_cache(maxsize=64)
def _distribution_of(top: str) -> str | None:
    """``"name version"`` of the installed distribution that provides top-level module ``top``.

    First the distribution named like the module, when its ``top_level.txt`` lists it (~2 ms);
    otherwise ``packages_distributions()``, which reads every installed distribution's metadata
    (~150 ms, and it ran in every sandbox child's start: four per campaign at ``--jobs 2``).
    Cached, and warmed in the zygote for the built-ins, so that children inherit the answer.
    """
    from importlib.metadata import PackageNotFoundError, distribution, packages_distributions, version

    try:
        dist = distribution(top)
        if top in (dist.read_text("top_level.txt") or "").split():
            return f"{dist.metadata['Name']} {dist.version}"
    except PackageNotFoundError:
        pass
    dists = packages_distributions().get(top, [])
    return f"{dists[0]} {version(dists[0])}" if dists else None


_DTYPES = {"bool": np.dtype(np.bool_), "float64": np.dtype(np.float64)}
_DTYPE_NAMES = {dt: name for name, dt in _DTYPES.items()}
_LENGTH = struct.Struct("<I")


def _pack(header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> list[Any]:
    """A JSON header (array names, dtypes, shapes) and the raw array bytes, length-prefixed:
    the message's parts, sent as one (:meth:`Channel.send` gathers them, no join).

    Only ``bool`` and ``float64`` arrays travel, so the supervisor parses a reply with
    ``json`` and ``numpy.frombuffer``: no pickle, nothing a plugin could make it execute.
    """
    # float64 arrays first and the header padded to 8 bytes: in the receiver's buffer the float
    # arrays are aligned, as the compiled scorer takes them (else it would copy them).
    items = sorted((arrays or {}).items(), key=lambda kv: kv[1].dtype.kind != "f")
    data = [np.ascontiguousarray(v) for _, v in items]
    layout = [[k, _DTYPE_NAMES[d.dtype], list(v.shape)] for (k, v), d in zip(items, data, strict=True)]
    body = {**header, "_arrays": layout}
    try:  # json's shared encoder: without arguments, json.dumps builds no encoder per call
        head = json.dumps(body).encode()
    except TypeError:  # a value JSON has no type for (a plugin's fault_class, ...): as text
        head = json.dumps(body, default=str).encode()
    head += b" " * (-(4 + len(head)) % 8)
    return [_LENGTH.pack(len(head)), head, *data]


def _unpack(data: bytes | bytearray) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    (n,) = _LENGTH.unpack_from(data, 0)
    header = json.loads(data[4 : 4 + n])
    pos, arrays = 4 + n, {}
    for name, dtype, shape in header.pop("_arrays", []):
        dt = _DTYPES[dtype]
        count = math.prod(shape)  # 1 for a scalar's shape []; np.prod costs ~10 us a call
        flat = np.frombuffer(data, dtype=dt, count=count, offset=pos)
        arrays[str(name)] = flat if len(shape) == 1 else flat.reshape(shape)
        pos += count * dt.itemsize
    if pos != len(data):
        raise ValueError("reply length does not match its header")
    return header, arrays


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".replace("\n", " ").strip()


def _output_arrays(out: Any, scoring_only: bool) -> dict[str, np.ndarray]:
    """The output as bool / float64 arrays (the supervisor checks shapes and values)."""
    if not isinstance(out, DetectorOutput):
        raise TypeError(f"run() returned {type(out).__name__}, expected DetectorOutput")
    arrays = {"alarm": np.asarray(out.alarm, dtype=bool), "indicator": np.asarray(out.indicator, dtype=float)}
    names = (
        ("estimate", "variance") if scoring_only else ("estimate", "variance", "states", "state_variances")
    )
    for name in names:
        if getattr(out, name) is not None:
            arrays[name] = np.asarray(getattr(out, name), dtype=float)
    if not scoring_only:
        for k, v in out.traces.items():
            arrays[f"trace.{k}"] = np.asarray(v, dtype=float)
    return arrays


def _digest(obs: Observations, model: NominalModel, block: np.ndarray | None = None) -> list[bytes]:
    """The inputs' bytes, to tell a detector that changed them (a contract violation).

    A copy compared byte for byte: exact, and ~10x cheaper than checksumming them twice. The
    rows of a trial slot's ``block`` are left out: the slot's reference mapping checks them
    (:meth:`fddbench.detect.slots.SlotReader.changed`), without a copy.
    """
    arrays = (*vars(obs).values(), model.gain, model.ch_const)
    if block is None:
        return [a.tobytes() for a in arrays]
    flat = block.base
    return [a.tobytes() for a in arrays if not (isinstance(a, np.ndarray) and a.base is flat)]


def _serve(conn: Any, ref: DetectorRef, slots_fd: int | None = None) -> None:
    """Child main loop: build the detector, then answer requests until told to stop.

    ``slots_fd``: a read-only descriptor of the supervisor's trial slots
    (:mod:`fddbench.detect.slots`), for trials whose arrays come in a slot, not inline.
    """
    watch_peer(conn.fileno())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    from .registry import load_detector_class, make_detector, resolve_tuning

    def build() -> Any:
        return make_detector(ref.detector, ref.tuning, dict(ref.overrides), source=ref.source)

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
            "code": _code_identity(det),
            "id": str(getattr(cls, "id", "")),
            "params_match_tuning": matches,
        }
    except InputError as exc:
        info = {"ok": False, "error": [exc.source, exc.key, exc.problem, exc.allowed]}
    except BaseException as exc:  # constructor or import of a plugin: its own one-line error
        info = {
            "ok": False,
            "error": [ref.detector, "", f"cannot build the detector: {_one_line(exc)}", None],
        }
    reader = None
    if slots_fd is not None and info["ok"]:
        try:
            reader = shared_slots.SlotReader(slots_fd)
        except (OSError, ValueError):  # cannot map it: the supervisor sends every trial inline
            reader = None
        info["slots"] = reader is not None
    conn.send(*_pack(info))
    if not info["ok"]:
        return
    replied = time.process_time()
    while True:
        try:
            request = memoryview(conn.recv(MAX_MESSAGE_BYTES))
        except (EOFError, OSError):
            return
        kind = bytes(request[:1])
        token, changed = None, False
        try:
            if kind in (b"r", b"s", b"R", b"S"):
                if kind in (b"R", b"S"):  # the arrays in a slot of the shared file
                    if reader is None:
                        raise RuntimeError("a trial in shared memory, but no shared file")
                    obs, model, block, token = _read_slot_trial(request, reader)
                else:  # inline: views of this child's own receive buffer
                    obs, model = _read_trial(request)
                    block = None
                before = _digest(obs, model, block)
                c0, t0 = time.process_time(), time.perf_counter()
                out = det.run(obs, model)
                seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
                changed = _digest(obs, model, block) != before
                if token is not None and reader is not None and block is not None:
                    changed = reader.changed(block, token) or changed
                if changed:
                    raise RuntimeError("the detector modified its observations or model in place")
                fault_class = getattr(out, "fault_class", None)
                head = {"status": "ok", "seconds": seconds, "cpu_seconds": cpu, "fault_class": fault_class}
                arrays = _output_arrays(out, kind in (b"s", b"S"))
                now = time.process_time()  # everything but the send: it is counted next time
                head["child_cpu_seconds"], replied = now - replied, now
                reply = _pack(head, arrays)
            elif kind == b"f":  # a fresh instance
                det = build()
                reply = _pack({"status": "ok"})
            elif kind == b"p":  # replace the instance by its pickled copy
                det = pickle.loads(pickle.dumps(det))
                reply = _pack({"status": "ok"})
            else:
                return
        except BaseException as exc:  # SystemExit and KeyboardInterrupt included: the run's error
            reply = _pack({"status": "error", "message": _one_line(exc)})
        if token is not None and reader is not None:
            # Before the reply: once it is read, the supervisor may write this slot again.
            obs = model = block = out = arrays = None  # type: ignore[assignment]
            reader.release(token, changed)
        conn.send(*reply)


# ---------------------------------------------------------------------------------------------
# The zygote: a clean interpreter that forks the children


def _warm_builtin_kernels() -> None:
    """Load the built-in filters' compiled kernels once, so every child inherits them.

    Otherwise each new child would spend its first run loading numba's cache (~0.5 s), which
    would count against the time limit. Runs on 50 made-up samples (no simulation, no trial).
    """
    import gc

    try:
        from ..sim.scenario import load_scenario
        from .registry import make_detector

        sc = load_scenario("addsafe-disconnection")
        n, fp = 50, sc.flight
        t = np.arange(n) * sc.sample_period_s
        cmd = 2e-3 * np.sin(2 * np.pi * t)
        obs = Observations(
            t=t,
            x_cmd=cmd,
            u=np.clip(200.0 * cmd, -1, 1),
            y=0.9 * cmd,
            qbar=np.full(n, 0.5 * fp.rho * fp.V**2),
            alpha=np.full(n, fp.alpha),
            p=np.full(n, fp.p),
            V=np.full(n, fp.V),
        )
        model = NominalModel.from_scenario(sc, obs)
        for ref in ("ekf", "aekf"):
            det = make_detector(ref)
            det.run(obs, model)
        _code_identity(det)  # its distribution lookup, cached: the children inherit it
        del obs, model, sc
    except Exception:  # warming is an optimisation; a child loads what it needs anyway
        pass
    gc.collect()


def zygote_main(path: str, parent: int | None = None) -> None:
    """Serve fork requests on the unix socket ``path`` until the process that started it exits.

    Every supervisor process connects once. ``s`` + a pickled ``DetectorRef`` with one file
    descriptor (the child's end of its pipe) forks a child and answers its pid;
    ``w<pid>`` (``w!<pid>``: waiting for it) answers its exit code, ``null`` while it runs. This
    process imports numpy and the plugin API only, so what a child inherits holds no trial.
    """
    import selectors
    import socket

    def remove_socket() -> None:
        for f in (lambda: os.unlink(path), lambda: os.rmdir(os.path.dirname(path))):
            try:
                f()
            except OSError:
                pass

    # First, before the ~1 s of imports: a parent that exits meanwhile (a command refused at
    # once after starting the sandbox early) must not leave this process, and its pipes, behind.
    watch_parent(remove_socket, parent)
    for name in _PRELOAD:
        __import__(name)
    _warm_builtin_kernels()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ)
    running: set[int] = set()
    codes: dict[int, int] = {}

    def reap(pid: int, block: bool) -> None:
        try:
            done, status = os.waitpid(pid, 0 if block else os.WNOHANG)
        except ChildProcessError:
            done, status = pid, 0
        if done:
            running.discard(pid)
            codes[pid] = os.waitstatus_to_exitcode(status)

    while True:
        for key, _ in sel.select():
            sock = typing.cast(socket.socket, key.fileobj)
            if sock is listener:
                client, _ = listener.accept()
                sel.register(client, selectors.EVENT_READ)
                continue
            try:
                msg, fds, _, _ = socket.recv_fds(sock, 1 << 16, 2)
            except OSError:
                msg, fds = b"", []
            if not msg:
                sel.unregister(sock)
                sock.close()
                continue
            if msg[:1] == b"w":
                block = msg[1:2] == b"!"
                pid = int(msg[2:] if block else msg[1:])
                if pid in running:
                    reap(pid, block)
                sock.sendall(json.dumps(codes.get(pid)).encode())
                continue
            for pid in list(running):
                reap(pid, False)
            ref = pickle.loads(msg[1:])
            pid = os.fork()
            if pid == 0:  # the child: drop every socket of the zygote
                for k in list(sel.get_map().values()):
                    typing.cast(socket.socket, k.fileobj).close()
                code = 0
                try:
                    _serve(Channel(fds[0]), ref, fds[1] if len(fds) > 1 else None)
                except BaseException:
                    code = 1
                os._exit(code)
            for fd in fds:
                os.close(fd)
            running.add(pid)
            sock.sendall(str(pid).encode())


class _Zygote:
    """A supervisor's connection to the zygote (one zygote per campaign's main process)."""

    _server: tuple[str, Any, int] | None = None  # (socket path, process, pid of its starter)

    def __init__(self) -> None:
        import socket

        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.sock.connect(self._ensure_server())
        except OSError:  # the zygote of a parent process is gone: start one of our own
            self.sock.close()
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.sock.connect(self._ensure_server(fresh=True))
        self.owner = os.getpid()
        self.lock = threading.Lock()

    @classmethod
    def spawn(cls) -> None:
        """Start the zygote's interpreter without waiting for it (it takes ~1 s to import and
        load the kernels: :func:`prestart_sandbox` overlaps that with the caller's own work)."""
        import subprocess
        import tempfile

        path = os.path.join(tempfile.mkdtemp(prefix="fddbench-sandbox-"), "zygote")
        code = f"from fddbench.detect.sandbox import zygote_main; zygote_main({path!r}, {os.getpid()})"
        proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL)
        cls._server = (path, proc, os.getpid())

    @classmethod
    def _ensure_server(cls, fresh: bool = False) -> str:
        server = cls._server
        alive = server is not None and (server[2] != os.getpid() or server[1].poll() is None)
        if fresh or server is None or not alive:
            cls.spawn()
        path, proc, _ = cls._server  # type: ignore[misc]
        deadline = time.monotonic() + 60
        while not os.path.exists(path):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the detector sandbox did not start (exit code {proc.poll()})")
            time.sleep(0.005)
        return path

    def fork(self, ref: DetectorRef, fds: list[int]) -> int:
        """Fork a child for ``ref``; ``fds``: its end of the socket, then its trial slots' file."""
        import socket

        with self.lock:
            socket.send_fds(self.sock, [b"s" + pickle.dumps(ref)], fds)
            return int(self.sock.recv(64))

    def exit_code(self, pid: int, wait: bool = False) -> int | None:
        with self.lock:
            self.sock.sendall(b"w" + (b"!" if wait else b"") + str(pid).encode())
            return json.loads(self.sock.recv(64))


_ZYGOTE: _Zygote | None = None
_LOCK = threading.Lock()


def _forget_zygote() -> None:
    global _ZYGOTE
    with _LOCK:
        if _ZYGOTE is not None:
            _ZYGOTE.sock.close()
        _ZYGOTE = None
        _Zygote._server = None


def prestart_sandbox() -> None:
    """Start this process's detector sandbox now, in the background, if none is running.

    Called by the CLI before its heavy imports, so the zygote's start-up (~1 s) runs side by
    side with them instead of before the first run.
    """
    with _LOCK:
        if _ZYGOTE is None and _Zygote._server is None:
            _Zygote.spawn()


def _zygote() -> _Zygote:
    global _ZYGOTE
    with _LOCK:
        if _ZYGOTE is None:
            _ZYGOTE = _Zygote()
        return _ZYGOTE


# ---------------------------------------------------------------------------------------------
# The supervisor's side


def _plugin_file_hash(ref: str) -> str | None:
    """Hash of a file plugin's source (read, not imported), so an edited file gets a new child."""
    path, sep, _ = ref.rpartition(":")
    if not sep or not path.endswith(".py"):
        return None
    try:
        with open(path, "rb") as fh:
            return hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        return None


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "died (exit status unknown)"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


class Sandbox:
    """A detector in a child process; :meth:`run` sends it one trial's observations.

    Parameters
    ----------
    ref : DetectorRef
        What to build in the child.
    """

    def __init__(self, ref: DetectorRef) -> None:
        self.ref = ref
        self.info: dict[str, Any] | None = None
        self._pid: int | None = None
        self._zygote: _Zygote | None = None
        self._conn: Any = None
        self._source: str | None = None
        # Send times of the trials the child has not answered yet (oldest first): several may be
        # queued, so that it goes from one to the next without waiting for its supervisor.
        self._pending: deque[float] = deque()
        self._last_reply = 0.0
        self._sndbuf = 0
        #: The shared file whose slots carry the trials' arrays (None: every trial inline), and
        #: whether the running child maps it.
        self._slots: shared_slots.TrialSlots | None = None
        self._use_slots = False

    def can_queue(self, payload: TrialPayload | int) -> bool:
        """Whether a trial (its payload, or an inline payload of that many bytes) can be sent now
        without the send ever waiting on the child's current run.

        A child with nothing pending reads at once: anything goes. A trial in a slot needs a
        free slot (fewer than :data:`~fddbench.detect.slots.SLOTS` pending). An inline trial
        must fit whole in the socket's buffer, as the child reads a trial only after answering
        the one before (the kernel takes a message of up to half of ``SO_SNDBUF`` at once).
        """
        if not self._pending:
            return True
        if isinstance(payload, TrialPayload):
            if self._slotted(payload):
                return len(self._pending) < shared_slots.SLOTS
            payload = payload.nbytes
        return payload + 4096 <= self._sndbuf // 2

    def _slotted(self, payload: TrialPayload) -> bool:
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
        source = _plugin_file_hash(self.ref.detector)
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
        fds = [theirs.fileno()] + ([self._slots.child_fd] if self._slots is not None else [])
        try:
            self._zygote = _zygote()
            self._pid = self._zygote.fork(self.ref, fds)
        except (OSError, ValueError):  # the zygote died: start a new one, once
            _forget_zygote()
            self._zygote = _zygote()
            self._pid = self._zygote.fork(self.ref, fds)
        theirs.close()
        self._conn = Channel(mine)
        got = self._receive(None)
        if got is None:
            code = self._stop()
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

    def _stop(self) -> int | None:
        """Kill the child if it still runs; return its exit code (negative: the signal)."""
        pid, self._pid, self.info = self._pid, None, None
        self._pending.clear()
        self._use_slots = False
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if pid is None or self._zygote is None:
            return None
        try:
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
            _forget_zygote()
            return None

    def _receive(self, timeout: float | None) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
        """Next message; None when the child died or sent garbage; TimeoutError past ``timeout``."""
        conn = self._conn
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = 0.5 if deadline is None else max(0.0, min(0.5, deadline - time.monotonic()))
            try:
                if conn.poll(wait):
                    return _unpack(conn.recv(MAX_MESSAGE_BYTES))
            except (EOFError, OSError):
                return None
            except Exception:  # a malformed message: the child is broken
                return None
            if deadline is not None and time.monotonic() >= deadline:
                raise TimeoutError
            if not self._alive():
                return None

    def submit(self, payload: TrialPayload, scoring_only: bool = False) -> Outcome | None:
        """Send one trial (see :func:`trial_payload`) without waiting; an Outcome if that failed.

        ``scoring_only`` asks for what scoring needs (alarm, indicator, estimate, variance),
        not the state estimates and traces that figures use.
        """
        try:
            self.start()
        except SandboxError as exc:
            return Outcome("error", None, str(exc), 0.0)
        # The time limit counts from the send at the earliest: a child's start-up (fork, the
        # detector's construction, its code identity) is not its run, and took over 1 s on a
        # loaded machine.
        sent = time.perf_counter()
        try:
            if self._slots is not None and self._slotted(payload) and len(self._pending) < shared_slots.SLOTS:
                # The arrays into the next slot, the rest (header, skeleton, slot) through the
                # socket: the child maps the slot instead of receiving ~160 kB and copying it.
                head, skeleton, pad, block = payload.parts
                offset = self._slots.put(block)
                self._conn.send(b"S" if scoring_only else b"R", head, skeleton, pad, _OFFSET.pack(offset))
            else:
                self._conn.send(b"s" if scoring_only else b"r", *payload.parts)
        except (OSError, ValueError):
            code = self._stop()
            return Outcome("crashed", None, f"detector process {_describe_exit(code)}", 0.0)
        self._pending.append(sent)
        return None

    def collect(self, n_samples: int, time_limit_s: float = 0.0) -> Outcome:
        """The outcome of the oldest trial sent by :meth:`submit` and not collected yet.

        The time limit counts from the moment the child could start the trial: its send, or,
        when it was queued behind another, the reply to that one. ``Outcome.seconds`` is the
        time the child spent in the detector's ``run``.
        """
        if not self._pending:  # the caller's mistake, or a child stopped since: never a hang
            return Outcome("crashed", None, "no trial is waiting for this detector's process", 0.0)
        begin = max(self._pending.popleft(), self._last_reply)
        remaining = None
        if time_limit_s > 0:
            remaining = max(0.0, time_limit_s - (time.perf_counter() - begin))
        try:
            got = self._receive(remaining)
        except TimeoutError:
            self._stop()
            return Outcome("timeout", None, _past_limit(time_limit_s), time.perf_counter() - begin)
        self._last_reply = time.perf_counter()
        elapsed = self._last_reply - begin
        if got is None:
            code = self._stop()
            return Outcome("crashed", None, f"detector process {_describe_exit(code)}", elapsed)
        header, arrays = got
        if header.get("status") != "ok":
            return Outcome("error", None, str(header.get("message", "unknown error")), elapsed)
        try:
            out = _output_from_arrays(arrays, n_samples, header.get("fault_class"))
            seconds = float(header.get("seconds", elapsed))
            cpu = float(header.get("cpu_seconds", math.nan))
            child_cpu = float(header.get("child_cpu_seconds", math.nan))
        except (ValueError, TypeError) as exc:
            return Outcome("error", None, str(exc), elapsed)
        if 0 < time_limit_s < seconds:
            # A reply that was already waiting when this process looked, late (a loaded machine
            # or a queued trial): the run itself took too long, whenever its reply was read.
            return Outcome("timeout", None, _past_limit(time_limit_s), seconds)
        return Outcome("ok", out, "", seconds, cpu, child_cpu)

    def run(self, payload: TrialPayload, n_samples: int, time_limit_s: float = 0.0) -> Outcome:
        """Send one trial and wait for its outcome; the plugin's faults are outcomes, not exceptions."""
        return self.submit(payload) or self.collect(n_samples, time_limit_s)

    def request(self, kind: bytes) -> None:
        """``b"f"``: build a fresh instance in the child; ``b"p"``: replace it by its pickled copy."""
        if self._pending:
            raise RuntimeError("trials sent to this detector are still waiting to be collected")
        self.start()
        self._conn.send(kind)
        got = self._receive(None)
        if got is None:
            code = self._stop()
            raise RuntimeError(f"detector process {_describe_exit(code)}")
        if got[0].get("status") != "ok":
            raise RuntimeError(got[0].get("message", "unknown error"))


def _past_limit(time_limit_s: float) -> str:
    return f"detector ran past the {time_limit_s:g} s time limit"


def _output_from_arrays(arrays: dict[str, np.ndarray], n: int, fault_class: Any = None) -> DetectorOutput:
    if "alarm" not in arrays or "indicator" not in arrays:
        raise ValueError("output lacks alarm or indicator")
    traces = {k[len("trace.") :]: v for k, v in arrays.items() if k.startswith("trace.")}
    out = DetectorOutput(
        alarm=arrays["alarm"].astype(bool),
        indicator=arrays["indicator"],
        estimate=arrays.get("estimate"),
        variance=arrays.get("variance"),
        states=arrays.get("states"),
        state_variances=arrays.get("state_variances"),
        traces=traces,
        fault_class=fault_class,
    )
    problem = output_problem(out, n)
    if problem:
        raise ValueError(problem)
    return out


@dataclass(frozen=True)
class TrialPayload:
    """A trial as its sandboxes receive it (:func:`trial_payload`): the message's parts, sent in
    one gathered write, and its size."""

    parts: tuple[Any, ...]
    nbytes: int

    @property
    def block(self) -> np.ndarray | None:
        """The ``(k, n)`` block of the per-sample arrays (the last part), for a trial slot."""
        return self.parts[-1] if self.parts else None


_TRIAL_HEAD = struct.Struct("<III")
#: A trial slot's offset in the shared file, after the skeleton of a ``R`` / ``S`` request.
_OFFSET = struct.Struct("<Q")


def _split(obj: Any, n: int) -> tuple[dict[str, Any], list[str], list[np.ndarray]]:
    """A dataclass's fields: the rest, and the names and values of its float64 arrays of ``n``."""
    rest, names, arrays = {}, [], []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (n,):
            names.append(f.name)
            arrays.append(v)
        else:
            rest[f.name] = v
    return rest, names, arrays


#: The last trial skeleton pickled here: (its key, its parts, kept alive so that the ids in
#: the key are not reused, its bytes), replaced whole.
_LAST_PICKLED: list[Any] = [None]
_PLAIN = (float, int, bool, str, type(None))


def _skeleton_key(parts: tuple[Any, ...]) -> tuple[Any, ...]:
    """What a skeleton's pickle depends on: the classes and field names, each plain value by
    type and value, any other value (the frozen nominal parameters) by identity."""
    obs_cls, obs_rest, obs_names, model_cls, model_rest, model_names = parts
    values = tuple(
        (k, type(v), v) if type(v) in _PLAIN else (k, id(v))
        for rest in (obs_rest, model_rest)
        for k, v in rest.items()
    )
    return (obs_cls, tuple(obs_names), model_cls, tuple(model_names), values)


def trial_payload(observations: Observations, model: NominalModel) -> TrialPayload:
    """What a detector receives, serialised once per trial for every sandbox that runs it.

    The per-sample float64 arrays of both (the signals, the load terms) travel as the rows of
    one raw ``(k, n)`` block and everything else as a small pickle: a child rebuilds them with
    one ``frombuffer`` into its own receive buffer, instead of unpickling ten arrays (that took
    ~0.2 ms a trial in a child whose caches its detector's run had just evicted).
    """
    n = observations.n_samples
    obs_rest, obs_names, obs_arrays = _split(observations, n)
    model_rest, model_names, model_arrays = _split(model, n)
    fields = (type(observations), obs_rest, obs_names, type(model), model_rest, model_names)
    key = _skeleton_key(fields)
    last = _LAST_PICKLED[0]  # one read: another thread (a Dask worker's) may replace it
    if last is None or last[0] != key:  # the trials of one scenario share it: pickled once
        last = (key, fields, pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL))
        _LAST_PICKLED[0] = last
    skeleton = last[2]
    arrays = obs_arrays + model_arrays
    block = np.array(arrays) if arrays else np.zeros((0, n))  # np.stack, without its checks
    # The block starts 8-byte aligned in the child's buffer, which also holds the request's
    # kind byte in front: the arrays it makes are aligned, as the compiled kernels take them.
    pad = b"\0" * (-(1 + _TRIAL_HEAD.size + len(skeleton)) % 8)
    head = _TRIAL_HEAD.pack(len(skeleton) + len(pad), block.shape[0], n)
    parts = (head, skeleton, pad, block)
    return TrialPayload(parts, _TRIAL_HEAD.size + len(skeleton) + len(pad) + block.nbytes)


#: The last trial skeleton a child unpickled: (its bytes, its objects), replaced whole.
_LAST_SKELETON: list[Any] = [None]


def _read_trial(request: memoryview) -> tuple[Observations, NominalModel]:
    """The child's side of :func:`trial_payload`: ``request`` is the whole message (its kind byte
    first); the arrays are rows of one block in this child's own buffer."""
    skeleton_bytes, rows, n = _TRIAL_HEAD.unpack_from(request, 1)
    at = 1 + _TRIAL_HEAD.size
    if at + skeleton_bytes + 8 * rows * n != len(request):
        raise ValueError("trial message length does not match its header")
    block = np.frombuffer(request, np.float64, rows * n, at + skeleton_bytes).reshape(rows, n)
    return _build_trial(_skeleton(request[at : at + skeleton_bytes]), block)


def _read_slot_trial(
    request: memoryview, reader: shared_slots.SlotReader
) -> tuple[Observations, NominalModel, np.ndarray, Any]:
    """The child's side of a trial whose arrays are in a slot (see :meth:`Sandbox.submit`): the
    message holds the header, the skeleton and the slot's offset. Returns the trial, its block
    (in the detector's private mapping) and the slot's token for ``reader``."""
    skeleton_bytes, rows, n = _TRIAL_HEAD.unpack_from(request, 1)
    at = 1 + _TRIAL_HEAD.size
    if at + skeleton_bytes + _OFFSET.size != len(request):
        raise ValueError("trial message length does not match its header")
    (offset,) = _OFFSET.unpack_from(request, at + skeleton_bytes)
    objects = _skeleton(request[at : at + skeleton_bytes])
    block, token = reader.block(offset, rows, n)
    obs, model = _build_trial(objects, block)
    return obs, model, block, token


def _skeleton(data: memoryview) -> tuple[Any, ...]:
    """A trial's skeleton: unpickled once per scenario (its trials share it), then cached."""
    skeleton = bytes(data)  # bytes compare with memcmp
    last = _LAST_SKELETON[0]
    if last is None or last[0] != skeleton:
        # The trials of one scenario share their skeleton (the classes, the nominal parameters,
        # frozen dataclasses and floats): it is unpickled once, not once a trial.
        last = (skeleton, pickle.loads(skeleton))
        _LAST_SKELETON[0] = last
    return last[1]


def _build_trial(objects: tuple[Any, ...], block: np.ndarray) -> tuple[Observations, NominalModel]:
    obs_cls, obs_rest, obs_names, model_cls, model_rest, model_names = objects
    k = len(obs_names)
    obs = obs_cls(**obs_rest, **dict(zip(obs_names, block[:k], strict=True)))
    model = model_cls(**model_rest, **dict(zip(model_names, block[k:], strict=True)))
    return obs, model


# One sandbox per detector reference and thread, kept while used: children start once per
# campaign worker, not once per run. The least recently used are stopped beyond the cap, so a
# sweep over many grid points does not keep a process per point.
_SANDBOXES: dict[tuple[DetectorRef, int], Sandbox] = {}
MAX_SANDBOXES = 16


def sandbox_for(ref: DetectorRef) -> Sandbox:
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


def describe(ref: DetectorRef) -> dict[str, Any]:
    """Parameters, tuning source and code identity of ``ref``, reported by its sandbox.

    Raises
    ------
    SandboxError
        One line naming the plugin when it cannot be built.
    """
    return sandbox_for(ref).start()


def _after_fork_in_child() -> None:
    """A forked process starts with no sandbox and no zygote connection of its own.

    Without this a campaign worker would talk to its parent's children over inherited sockets.
    """
    global _ZYGOTE, _LOCK
    for sb in _SANDBOXES.values():
        if sb._conn is not None:
            sb._conn.close()
        if sb._slots is not None:
            sb._slots.close()
    _SANDBOXES.clear()
    if _ZYGOTE is not None:
        _ZYGOTE.sock.close()
    _ZYGOTE = None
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
        outcome = self.box.run(trial_payload(observations, model), observations.n_samples, self.time_limit_s)
        if outcome.output is None:
            raise RuntimeError(f"{outcome.status}: {outcome.message}")
        return outcome.output

    def params(self) -> dict[str, Any]:
        """The parameters the child reported."""
        return dict(self.box.start()["params"])

    def pickled(self) -> SandboxedDetector:
        """This detector replaced, in its child, by a pickled and unpickled copy of itself."""
        self.box.request(b"p")
        return self


class SandboxedFactory:
    """``factory()`` gives a fresh detector built in one shared child (see :class:`SandboxedDetector`)."""

    def __init__(self, ref: DetectorRef, time_limit_s: float = 60.0) -> None:
        self.box = Sandbox(ref)
        self.time_limit_s = time_limit_s
        self._made = 0

    def __call__(self) -> SandboxedDetector:
        if self._made:
            self.box.request(b"f")
        self._made += 1
        return SandboxedDetector(self.box, self.time_limit_s)

    def close(self) -> None:
        """Stop the child."""
        self.box.close()
