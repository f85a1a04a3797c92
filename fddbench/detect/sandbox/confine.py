"""What the operating system adds to the sandbox: each child confined before its plugin loads.

A plugin runs in a child process forked from the zygote. Python alone cannot stop code in that
process from doing what its user may do: read another process's memory through ``/proc``,
reopen another process's descriptors, edit ``runs.csv``, signal its siblings or the zygote. So
each child, before it imports and builds its detector:

- runs in **PID and mount namespaces and with a uid of its own** when the campaign runs as root
  (:mod:`.namespaces`): it sees no other process, and root's files are not its own;
- has **no capabilities**, ``PR_SET_NO_NEW_PRIVS``, is non-dumpable, and dies with its parent
  (``PR_SET_PDEATHSIG``); the supervisors and the zygote are non-dumpable too
  (:func:`protect_self`), so their memory and descriptors are out of its reach through ``/proc``;
- restricts itself with **Landlock** (Linux 5.13+, inherited by everything it starts, never
  lifted): no ptrace outside its domain; no writes outside its private temporary directory
  (``TMPDIR``, numba's cache); no signals and no abstract unix sockets outside the domain
  (ABI 6, Linux 6.12); no TCP bind or connect (ABI 4, Linux 6.7).

The zygote is a child subreaper, so what a child starts outside a PID namespace comes back to
it when the child ends and is killed there (:func:`kill_orphans`). Where the machine offers
less, the child applies what it offers and :func:`isolation_level` says which parts hold
(``manifest.json`` records it; ``fddbench run`` says so in one line at start).
"""

from __future__ import annotations

import ctypes
import os
import signal
import tempfile
from functools import cache
from typing import Any

from . import namespaces
from .namespaces import _PR_SET_PDEATHSIG, _libc

_PR_SET_DUMPABLE = 4
_PR_SET_CHILD_SUBREAPER = 36
_PR_SET_NO_NEW_PRIVS = 38
_SYS_CREATE_RULESET, _SYS_ADD_RULE, _SYS_RESTRICT_SELF = 444, 445, 446  # the same on every arch
_RULE_PATH_BENEATH = 1
_CREATE_RULESET_VERSION = 1

# Filesystem accesses Landlock handles: the writing kind (reads stay unrestricted).
_WRITE_FILE, _REMOVE_DIR, _REMOVE_FILE = 1 << 1, 1 << 4, 1 << 5
_MAKE = sum(1 << b for b in range(6, 13))  # char, dir, reg, sock, fifo, block, sym
_REFER, _TRUNCATE = 1 << 13, 1 << 14  # ABI 2, ABI 3
_NET_BIND_TCP, _NET_CONNECT_TCP = 1, 2  # ABI 4
_SCOPE_ABSTRACT_UNIX_SOCKET, _SCOPE_SIGNAL = 1, 2  # ABI 6

#: The isolation level where every part holds (Linux 6.12+, campaign run as root).
FULL = "full: Landlock (processes, files, signals, network), own PID and mount namespaces, own uid"


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("fs", ctypes.c_uint64), ("net", ctypes.c_uint64), ("scoped", ctypes.c_uint64)]


class _PathBeneath(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


@cache
def landlock_abi() -> int:
    """The kernel's Landlock ABI version (0: none, or not Linux)."""
    try:
        flags = ctypes.c_uint32(_CREATE_RULESET_VERSION)
        v = _libc().syscall(_SYS_CREATE_RULESET, None, ctypes.c_size_t(0), flags)
    except (OSError, AttributeError):
        return 0
    return max(0, int(v))


def isolation_level(abi: int | None = None, own: bool | None = None) -> str:
    """What the children's confinement holds on this machine, in one line (see the module).

    Parameters
    ----------
    abi : int, optional
        The Landlock ABI (default: this kernel's).
    own : bool, optional
        Whether children get PID and mount namespaces and a uid of their own (default: whether
        this process can give them, :func:`.namespaces.available`).
    """
    abi = landlock_abi() if abi is None else abi
    own = namespaces.available() if own is None else own
    if abi >= 6 and own:
        return FULL
    if abi <= 0:
        parts = ["no Landlock"]
    elif abi >= 6:
        parts = ["Landlock (processes, files, signals, network)"]
    else:
        missing = ["signals (Linux 6.12)"] + (["network (Linux 6.7)"] if abi < 4 else [])
        parts = [f"Landlock ABI {abi} (processes and files, not " + " or ".join(missing) + ")"]
    own_text = "the campaign's uid and namespaces (not root)"
    parts.append("own PID and mount namespaces, own uid" if own else own_text)
    return "partial: " + "; ".join(parts)


def _prctl(option: int, value: int) -> None:
    try:
        _libc().prctl(option, value, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: nothing to set
        pass


def private_dir(pid: int) -> str:
    """The private temporary directory of the child with process id ``pid``."""
    return os.path.join(tempfile.gettempdir(), f"fddbench-child-{pid}")


def remove_private_dir(pid: int) -> None:
    """Remove a child's private directory and what it wrote there."""
    import shutil

    shutil.rmtree(private_dir(pid), ignore_errors=True)


def confine(extra: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """Confine this process (a sandbox child, before it imports or builds its detector).

    Parameters
    ----------
    extra : list of str
        Files the child must still read with its own uid (a plugin's file, a tuning file).

    Returns
    -------
    dict
        ``{"level": ..., "landlock_abi": ..., "uid": ..., "capabilities_dropped": ...}``.

    Raises
    ------
    OSError
        When the machine offers a restriction but refuses it to this child: never run a plugin
        with less than this machine can give.
    """
    outer = namespaces.OUTER_PID
    own = outer is not None
    if outer is None:
        outer = os.getpid()
    if not own:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() == 1:  # the zygote died before the line above: do not outlive it
            os._exit(3)
    if not own and namespaces.available():
        raise OSError("the kernel refused this child its own PID and mount namespaces")
    private = private_dir(outer)
    remove_private_dir(outer)  # a stale one of an earlier child with this pid
    os.mkdir(private, 0o700)
    os.environ["TMPDIR"] = private
    os.environ["NUMBA_CACHE_DIR"] = private  # numba imported later reads it at import
    _matplotlib_config(private)
    tempfile.tempdir = private
    import sys

    numba = sys.modules.get("numba")
    if numba is not None:  # a plugin's cache=True kernels: written here, not beside its code
        numba.config.CACHE_DIR = private
    uid = None
    if own:
        uid = namespaces.prepare(private, list(extra))
        os.chdir(os.getcwd())  # through the opened directories, as the new uid sees them
    _prctl(_PR_SET_NO_NEW_PRIVS, 1)
    _drop_bounding_set()
    if uid is not None:
        namespaces.become(uid)
        _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)  # a change of uid clears it
    _prctl(_PR_SET_DUMPABLE, 0)  # and sets this again from the system's default
    dropped = drop_capabilities()
    abi = landlock_abi()
    if abi > 0:
        _restrict(abi, private)
    return {"level": isolation_level(abi, uid is not None), "landlock_abi": abi, "uid": os.getuid(),
            "capabilities_dropped": dropped}  # fmt: skip


def _matplotlib_config(private: str) -> None:
    """Give matplotlib (python-control imports it) a writable config folder holding the
    campaign user's font cache: without one it warns and rebuilds the cache in every child."""
    import glob
    import shutil

    home = os.path.expanduser("~")
    cache = os.environ.get("MPLCONFIGDIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache"), "matplotlib"
    )
    for path in glob.glob(os.path.join(cache, "fontlist-*.json")):
        try:
            shutil.copy(path, private)
        except OSError:
            pass
    os.environ["MPLCONFIGDIR"] = private


class _CapHeader(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]


class _CapData(ctypes.Structure):
    _fields_ = [(name, ctypes.c_uint32) for name in ("effective", "permitted", "inheritable")]


def _drop_bounding_set() -> None:
    libc = _libc()
    try:
        for cap in range(64):  # nothing comes back through an exec either
            if libc.prctl(24, cap, 0, 0, 0) != 0 and ctypes.get_errno() == 22:  # PR_CAPBSET_DROP
                break
    except (OSError, AttributeError):
        pass


def drop_capabilities() -> bool:
    """Give up every capability, for good (a child that keeps uid 0, where it cannot have a uid
    of its own, loses ``CAP_SYS_PTRACE``, ``CAP_DAC_OVERRIDE``, ``CAP_KILL`` and the rest: the
    non-dumpable supervisor and zygote are then out of its reach).

    Returns
    -------
    bool
        True when this process now holds no capability.
    """
    _drop_bounding_set()
    try:
        header = _CapHeader(0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3
        data = (_CapData * 2)()
        if _libc().capset(ctypes.byref(header), data) != 0:
            return False
    except (OSError, AttributeError):
        return False
    try:
        with open("/proc/self/status") as fh:
            eff = next(ln for ln in fh if ln.startswith("CapEff:")).split()[1]
        return int(eff, 16) == 0
    except (OSError, StopIteration, ValueError):
        return False


def protect_self() -> None:
    """Make this process (a supervisor or the zygote) non-dumpable: a process without
    ``CAP_SYS_PTRACE``, whatever its uid, can then neither read its memory nor open its
    descriptors through ``/proc``."""
    _prctl(_PR_SET_DUMPABLE, 0)


def _restrict(abi: int, private: str) -> None:
    libc = _libc()
    fs = _WRITE_FILE | _REMOVE_DIR | _REMOVE_FILE | _MAKE
    fs |= _REFER if abi >= 2 else 0
    fs |= _TRUNCATE if abi >= 3 else 0
    net = (_NET_BIND_TCP | _NET_CONNECT_TCP) if abi >= 4 else 0
    scoped = (_SCOPE_ABSTRACT_UNIX_SOCKET | _SCOPE_SIGNAL) if abi >= 6 else 0
    attr = _RulesetAttr(fs, net, scoped)
    # Older ABIs know only the first field(s) of the struct: pass the size they expect.
    size = ctypes.sizeof(attr) if abi >= 6 else (16 if abi >= 4 else 8)
    ruleset = libc.syscall(_SYS_CREATE_RULESET, ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
    if ruleset < 0:
        raise OSError(ctypes.get_errno(), "landlock_create_ruleset failed")
    try:
        fd = os.open(private, os.O_PATH | os.O_DIRECTORY | os.O_CLOEXEC)
        try:
            rule = _PathBeneath(fs, fd)
            no_flags = ctypes.c_uint32(0)
            if libc.syscall(_SYS_ADD_RULE, ruleset, _RULE_PATH_BENEATH, ctypes.byref(rule), no_flags):
                raise OSError(ctypes.get_errno(), "landlock_add_rule failed")
        finally:
            os.close(fd)
        if libc.syscall(_SYS_RESTRICT_SELF, ruleset, ctypes.c_uint32(0)):
            raise OSError(ctypes.get_errno(), "landlock_restrict_self failed")
    finally:
        os.close(ruleset)


def become_subreaper() -> None:
    """Make this process (the zygote) the parent of every orphan below it."""
    _prctl(_PR_SET_CHILD_SUBREAPER, 1)


def kill_orphans(keep: set[int]) -> int:
    """SIGKILL every child process of this one not in ``keep`` (a finished child's descendants,
    handed to this subreaper when their parent died); reap them; return how many."""
    killed = 0
    for pid in _children():
        if pid in keep:
            continue
        try:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            killed += 1
        except (OSError, ChildProcessError):
            continue
    return killed


def _children() -> list[int]:
    """This process's children: what its threads' ``children`` files list (Linux 3.5+), else
    every process whose parent it is, from ``/proc/<pid>/stat``.

    The ``children`` files hold the answer in one read per thread; the scan reads every
    process's ``stat`` (~2.8 ms with 70 processes on the machine, and a child's end asks).
    """
    try:
        pids: list[int] = []
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/children") as fh:
                pids.extend(int(p) for p in fh.read().split())
        return pids
    except (OSError, ValueError):
        pass
    me = str(os.getpid())
    try:
        listed = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return []
    pids = []
    for pid in listed:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 1 and fields[1] == me:  # the parent's pid, 2nd after the name
            pids.append(pid)
    return pids
