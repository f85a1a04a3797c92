"""What the operating system adds to the sandbox: each child in a Landlock domain of its own.

A plugin runs in a child process forked from the zygote. Python alone cannot stop code in that
process from doing what its user may do: read another process's memory through ``/proc``,
reopen another process's descriptors, edit ``runs.csv``, signal its siblings or the zygote. So
each child, once its detector is built and before its first trial, restricts itself with
Landlock (Linux 5.13+, unprivileged, inherited by everything it starts, never lifted):

- **no ptrace** of a process outside its domain (Landlock);
- **no writes outside its private temporary directory** (``TMPDIR``, numba's cache): not the
  results folder, not a file of the campaign, not a descriptor reopened for writing by path;
- **no signals and no abstract unix sockets outside the domain** (ABI 6, Linux 6.12): it cannot
  kill the zygote or a sibling;
- **no TCP bind or connect** (ABI 4, Linux 6.7);
- **no capabilities** (a root campaign's child keeps uid 0, so that it reads what root reads, but
  loses ``CAP_SYS_PTRACE`` and the rest): the supervisors and the zygote are non-dumpable
  (:func:`protect_self`), so their memory and descriptors are out of its reach through ``/proc``;
- ``PR_SET_NO_NEW_PRIVS`` and non-dumpable, and it dies with the zygote (``PR_SET_PDEATHSIG``);
  the zygote is a child subreaper, so what a child starts comes back to it when the child ends
  and is killed there (:func:`kill_orphans`).

Where the kernel offers less, the child applies what it offers and :func:`isolation_level`
says which parts hold (``manifest.json`` records it; ``fddbench run`` says so in one line at
start). Code a plugin runs while it is imported and constructed runs before the restriction.
"""

from __future__ import annotations

import ctypes
import os
import signal
import tempfile
from functools import cache
from typing import Any

_PR_SET_PDEATHSIG = 1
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

#: The isolation levels, strongest first.
FULL = "landlock: processes, files, signals, network"
NONE = "none: the kernel has no Landlock"


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("fs", ctypes.c_uint64), ("net", ctypes.c_uint64), ("scoped", ctypes.c_uint64)]


class _PathBeneath(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


def _libc() -> Any:
    return ctypes.CDLL(None, use_errno=True)


@cache
def landlock_abi() -> int:
    """The kernel's Landlock ABI version (0: none, or not Linux)."""
    try:
        flags = ctypes.c_uint32(_CREATE_RULESET_VERSION)
        v = _libc().syscall(_SYS_CREATE_RULESET, None, ctypes.c_size_t(0), flags)
    except (OSError, AttributeError):
        return 0
    return max(0, int(v))


def isolation_level(abi: int | None = None) -> str:
    """What the children's confinement holds on this kernel, in one line (see the module)."""
    abi = landlock_abi() if abi is None else abi
    if abi <= 0:
        return NONE
    if abi >= 6:
        return FULL
    missing = ["signals (Linux 6.12)"] + (["network (Linux 6.7)"] if abi < 4 else [])
    return f"landlock ABI {abi}: processes and files, not " + " or ".join(missing)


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


def confine() -> dict[str, Any]:
    """Confine this process (a sandbox child, detector built, no trial yet); return the level.

    Returns
    -------
    dict
        ``{"level": ..., "landlock_abi": ...}`` as recorded in the campaign's manifest.

    Raises
    ------
    OSError
        When the kernel has Landlock but refuses the restriction: never run a plugin with less
        than this machine can give.
    """
    _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() == 1:  # the zygote died before the line above: do not outlive it
        os._exit(3)
    private = private_dir(os.getpid())
    remove_private_dir(os.getpid())  # a stale one of an earlier child with this pid
    os.mkdir(private, 0o700)
    os.environ["TMPDIR"] = private
    os.environ["NUMBA_CACHE_DIR"] = private  # numba imported later reads it at import
    tempfile.tempdir = private
    import sys

    numba = sys.modules.get("numba")
    if numba is not None:  # a plugin's cache=True kernels: written here, not beside its code
        numba.config.CACHE_DIR = private
    _prctl(_PR_SET_NO_NEW_PRIVS, 1)
    _prctl(_PR_SET_DUMPABLE, 0)
    dropped = drop_capabilities()
    abi = landlock_abi()
    if abi > 0:
        _restrict(abi, private)
    return {"level": isolation_level(abi), "landlock_abi": abi, "capabilities_dropped": dropped}


class _CapHeader(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]


class _CapData(ctypes.Structure):
    _fields_ = [(name, ctypes.c_uint32) for name in ("effective", "permitted", "inheritable")]


def drop_capabilities() -> bool:
    """Give up every capability, for good (a child of a root campaign keeps uid 0, so that it
    can still read what root can, but loses ``CAP_SYS_PTRACE``, ``CAP_DAC_OVERRIDE``, ``CAP_KILL``
    and the rest: the non-dumpable supervisor and zygote are then out of its reach).

    Returns
    -------
    bool
        True when this process now holds no capability.
    """
    libc = _libc()
    try:
        for cap in range(64):  # the bounding set: nothing comes back through an exec either
            if libc.prctl(24, cap, 0, 0, 0) != 0 and ctypes.get_errno() == 22:  # PR_CAPBSET_DROP
                break
        header = _CapHeader(0x20080522, 0)  # _LINUX_CAPABILITY_VERSION_3
        data = (_CapData * 2)()
        if libc.capset(ctypes.byref(header), data) != 0:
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
    me = str(os.getpid())
    killed = 0
    try:
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return 0
    for pid in pids:
        if pid in keep:
            continue
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            if fields[1] != me:  # the parent's pid is the 4th field, 2nd after the name
                continue
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            killed += 1
        except (OSError, ValueError, IndexError, ChildProcessError):
            continue
    return killed
