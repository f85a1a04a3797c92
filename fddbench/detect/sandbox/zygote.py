"""The zygote: a clean interpreter that forks the sandbox children.

Children are forked from here rather than from a campaign worker, so that what they inherit is
numpy, the plugin API and the built-in kernels already loaded, and never a trial, the truth,
a sampled parameter or a seed.
"""

from __future__ import annotations

import json
import os
import pickle
import sys
import threading
import time
import typing
from enum import IntEnum
from typing import Any

import numpy as np

from ...detector import NominalModel, Observations
from ..channel import Channel
from ..identity import code_identity
from . import confine, namespaces, wire
from .child import serve, watch_parent

_PRELOAD = ["numpy", "fddbench.detector", "fddbench.detect.registry"]


class ZygoteKind(IntEnum):
    """What a request to the zygote asks for: its first byte."""

    #: Fork a child for a pickled ``DetectorRef`` (descriptors: its socket, its slots' file).
    FORK = ord("s")
    #: The exit code of child ``<pid>`` (``!<pid>``: wait for it), ``null`` while it runs.
    STATUS = ord("w")

    @property
    def byte(self) -> bytes:
        """The request's first byte."""
        return bytes((self.value,))


def _warm_builtin_kernels() -> None:
    """Load the built-in filters' compiled kernels and the detector registry once, so every
    child inherits them.

    Otherwise each new child would spend its first run loading numba's cache (~0.5 s), which
    would count against the time limit, and its start reading every installed distribution's
    entry points. Runs on 50 made-up samples (no simulation, no trial).
    """
    import gc

    try:
        from ...sim.scenario import load_scenario
        from ..registry import keep_registered, make_detector

        keep_registered()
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
        for ref in ("ekf", "aekf", "ukf"):
            det = make_detector(ref)
            det.run(obs, model)
        # glr-bank's, only run after an alarm: its compiled copy (numba only without a build)
        from ...estimation.signatures import predict_rod

        predict_rod(0.0, 0.0, 0.0, obs.u, model.gain, model.ch_const, model.vector, 421.0, 1.0, 1.0, 1.0, 4,
                    sc.sample_period_s / 4)  # fmt: skip
        code_identity(det)  # its distribution lookup, cached: the children inherit it
        del obs, model, sc
    except Exception:  # warming is an optimisation; a child loads what it needs anyway
        pass
    gc.collect()


def zygote_main(path: str, parent: int | None = None) -> None:
    """Serve fork requests on the unix socket ``path`` until the process that started it exits.

    Every supervisor process connects once. A :attr:`ZygoteKind.FORK` request (a pickled
    ``DetectorRef``, with the child's end of its socket and its trial slots' file as descriptors)
    forks a child and answers its pid; :attr:`ZygoteKind.STATUS` ``<pid>`` (with ``!``: waiting
    for it) answers its exit code, ``null`` while it runs. This process imports numpy and the
    plugin API only, so what a child inherits holds no trial.

    Parameters
    ----------
    path : str
        The unix socket to listen on.
    parent : int, optional
        The pid of the process that started it; this one exits when that one does.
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
    confine.become_subreaper()
    confine.protect_self()
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the campaign's: this ends with it
    children: set[int] = set()

    def at_exit() -> None:
        # The campaign is gone: so are its detectors and everything they started.
        if children:
            for pid in children:
                try:
                    os.kill(pid, 9)
                except OSError:
                    pass
            for _ in range(3):
                confine.kill_orphans(set())
            for pid in children:
                confine.remove_private_dir(pid)
        remove_socket()

    watch_parent(at_exit, parent)
    from ...allocator import tune_allocator

    tune_allocator()  # the children forked from here inherit it
    for name in _PRELOAD:
        __import__(name)
    _warm_builtin_kernels()
    namespaces.available()  # probed once here: every child inherits the answer
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        listener.bind(path)
    except OSError:  # the campaign ended (and removed the folder) while this one started
        os._exit(0)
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
            end_child(pid)

    def end_child(pid: int) -> None:
        # What the child started came back to this subreaper when the child died: it ends too.
        confine.kill_orphans(running)
        confine.remove_private_dir(pid)

    while True:
        for key, _ in sel.select():
            sock = typing.cast(socket.socket, key.fileobj)
            if sock is listener:
                client, _ = listener.accept()
                sel.register(client, selectors.EVENT_READ)
                continue
            try:
                msg, fds, _, _ = socket.recv_fds(sock, 1 << 16, 3)
            except OSError:
                msg, fds = b"", []
            if not msg:
                sel.unregister(sock)
                sock.close()
                continue
            if msg[0] == ZygoteKind.STATUS:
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
                    # Descriptors: its socket, where its output goes, then its trial file.
                    os.dup2(fds[1], 1)
                    os.dup2(fds[1], 2)
                    os.close(fds[1])
                    namespaces.enter()  # from here on, the child proper (its relay waits)
                    serve(Channel(fds[0]), ref, fds[2] if len(fds) > 2 else None)
                except BaseException:
                    code = 1
                os._exit(code)
            for fd in fds:
                os.close(fd)
            running.add(pid)
            children.add(pid)
            sock.sendall(str(pid).encode())


class Zygote:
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
        code = f"from fddbench.detect.sandbox.zygote import zygote_main; zygote_main({path!r}, {os.getpid()})"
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

    def fork(self, ref: wire.DetectorRef, fds: list[int]) -> int:
        """Fork a child for ``ref``; ``fds``: its end of the socket, the pipe its stdout and
        stderr go to, then its trial slots' file."""
        import socket

        with self.lock:
            socket.send_fds(self.sock, [ZygoteKind.FORK.byte + pickle.dumps(ref)], fds)
            return int(self.sock.recv(64))

    def exit_code(self, pid: int, wait: bool = False) -> int | None:
        with self.lock:
            self.sock.sendall(ZygoteKind.STATUS.byte + (b"!" if wait else b"") + str(pid).encode())
            return json.loads(self.sock.recv(64))


_ZYGOTE: Zygote | None = None
_LOCK = threading.Lock()


def forget_zygote() -> None:
    """Drop this process's zygote connection (the next request starts a new zygote)."""
    global _ZYGOTE
    with _LOCK:
        if _ZYGOTE is not None:
            _ZYGOTE.sock.close()
        _ZYGOTE = None
        Zygote._server = None


def prestart_sandbox() -> None:
    """Start this process's detector sandbox now, in the background, if none is running.

    Called by the CLI before its heavy imports, so the zygote's start-up (~1 s) runs side by
    side with them instead of before the first run.
    """
    with _LOCK:
        if _ZYGOTE is None and Zygote._server is None:
            Zygote.spawn()


def connection() -> Zygote:
    """This process's connection to its zygote, made on first use (the process supervises
    sandboxes from then on, and holds trials: it is made non-dumpable)."""
    global _ZYGOTE
    with _LOCK:
        if _ZYGOTE is None:
            confine.protect_self()
            _ZYGOTE = Zygote()
        return _ZYGOTE


# ---------------------------------------------------------------------------------------------
# The supervisor's side


def _after_fork_in_child() -> None:
    """A forked process has no zygote connection of its own (it would share its parent's)."""
    global _ZYGOTE, _LOCK
    if _ZYGOTE is not None:
        _ZYGOTE.sock.close()
    _ZYGOTE = None
    _LOCK = threading.Lock()


os.register_at_fork(after_in_child=_after_fork_in_child)
