"""A sandbox child's own PID and mount namespaces and its own uid (campaigns run as root).

The zygote forks a *relay* for each child. The relay enters new PID and mount namespaces and
forks the child proper, which is process 1 of its PID namespace: it sees no other process (its
``/proc`` is its namespace's own), and when it ends the kernel kills everything it started.
The relay holds none of the child's descriptors; it waits for the child and exits as it did
(the same code, or the same signal), so the zygote and the supervisor see one process.

In its mount namespace the child then takes a uid and gid of its own (:func:`child_uid`), not
in ``/etc/passwd`` and different for every child: it can read what everyone may read, but not
root's files (the row keys), not another child's memory, descriptors or files, and not its own
trial file through ``/proc/self/fd`` (the file is root's, mode 0600). Directories the new uid
could not enter on the way to the interpreter and its packages (``/root`` when Python lives in
``/root/.pyenv``) are opened in that namespace only: a small tmpfs over the directory, with each
entry of the original bound back at its place, so the entries keep their own modes.

Without root, or where the kernel refuses the namespaces, the child stays in the zygote's
namespaces and keeps the campaign's uid (:mod:`.confine` says which parts hold).
"""

from __future__ import annotations

import ctypes
import os
import signal
import stat
import sys
from functools import cache
from typing import Any

_CLONE_NEWNS, _CLONE_NEWPID = 0x00020000, 0x20000000
_MS_NOSUID, _MS_NODEV, _MS_NOEXEC, _MS_BIND, _MS_REC, _MS_PRIVATE = 2, 4, 8, 4096, 16384, 1 << 18
_PR_SET_PDEATHSIG = 1
#: Children's uids and gids are this plus their pid as the zygote sees it (pid_max <= 2**22).
UID_BASE = 2_100_000_000

#: A closed directory with more entries than this is opened only when it is on the way to the
#: interpreter or a plugin's file (one bind mount per entry, per child).
MAX_ENTRIES_OPENED = 1000

#: Set in a child that runs in namespaces of its own: the pid its relay has outside them.
OUTER_PID: int | None = None


def _libc() -> Any:
    return ctypes.CDLL(None, use_errno=True)


def child_uid(outer_pid: int) -> int:
    """The uid (and gid) of the child whose relay has pid ``outer_pid``."""
    return UID_BASE + outer_pid


@cache
def available() -> bool:
    """Whether this process may give its children namespaces and uids of their own (root,
    and a kernel that allows new PID and mount namespaces): tried in a short-lived fork."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        return False
    try:
        pid = os.fork()
    except OSError:
        return False
    if pid == 0:
        ok = _libc().unshare(_CLONE_NEWPID | _CLONE_NEWNS) == 0
        os._exit(0 if ok else 1)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status) == 0


def enter() -> bool:
    """In a child just forked by the zygote: go on in new PID and mount namespaces.

    Returns only in the child proper (True: it runs in its own namespaces; False: they are not
    available and this process is the child). The relay never returns: it waits for the child
    and exits as it did.
    """
    global OUTER_PID
    libc = _libc()
    outer = os.getpid()
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() == 1:  # the zygote died before the line above
        os._exit(3)
    if os.geteuid() != 0 or libc.unshare(_CLONE_NEWPID | _CLONE_NEWNS) != 0:
        return False
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    pid = os.fork()
    if pid == 0:
        OUTER_PID = outer
        return True
    _relay(pid)
    raise AssertionError("unreachable")  # pragma: no cover


def _relay(pid: int) -> None:
    # Hold nothing of the child's: its supervisor sees the socket close when the child ends.
    os.closerange(0, 1 << 16)
    while True:
        try:
            _, status = os.waitpid(pid, 0)
            break
        except InterruptedError:  # pragma: no cover
            continue
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            import resource

            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
            signal.signal(sig, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, [sig])
            os.kill(os.getpid(), sig)
        except (OSError, ValueError):
            pass
        os._exit(128 + sig)
    os._exit(os.waitstatus_to_exitcode(status))


def _mount(source: str | None, target: str, fstype: str | None, flags: int, data: str | None = None) -> None:
    def enc(text: str | None) -> bytes | None:
        return None if text is None else text.encode()

    if _libc().mount(enc(source), enc(target), enc(fstype), ctypes.c_ulong(flags), enc(data)) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"mount {target}: {os.strerror(err)}")


def _closed_dirs(paths: list[str]) -> list[str]:
    """Directories on the way to ``paths`` that others cannot enter, outermost first."""
    closed: list[str] = []
    for path in paths:
        parts = os.path.abspath(path).split(os.sep)[1:]
        for i in range(1, len(parts) + 1):  # the path itself too, when it is a directory
            d = os.sep + os.sep.join(parts[:i])
            try:
                st = os.stat(d)
            except OSError:
                break
            if stat.S_ISDIR(st.st_mode) and not st.st_mode & stat.S_IXOTH and d not in closed:
                closed.append(d)
    return sorted(closed, key=lambda d: d.count(os.sep))


def _open_up(directory: str) -> None:
    """Replace ``directory`` in this mount namespace by a 0755 tmpfs holding its entries."""
    names = os.listdir(directory)
    fd = os.open(directory, os.O_PATH | os.O_DIRECTORY)
    try:
        _mount("tmpfs", directory, "tmpfs", _MS_NOSUID | _MS_NODEV, "mode=0755,size=64k")
        for name in names:
            source, target = f"/proc/self/fd/{fd}/{name}", os.path.join(directory, name)
            st = os.lstat(source)
            if stat.S_ISLNK(st.st_mode):
                os.symlink(os.readlink(source), target)
                continue
            if stat.S_ISDIR(st.st_mode):
                os.mkdir(target)
            else:
                os.close(os.open(target, os.O_CREAT | os.O_WRONLY, 0o600))
            _mount(source, target, None, _MS_BIND | _MS_REC)
    finally:
        os.close(fd)


def needed_paths(extra: list[str]) -> tuple[list[str], list[str]]:
    """What a child must still read once it has its own uid (the interpreter and ``extra``: a
    plugin's file, a tuning file), and what it should (the import path, the working directory).
    """
    must = [sys.prefix, sys.exec_prefix, sys.base_prefix, *extra]
    may = [os.getcwd(), *[p for p in sys.path if p]]

    def existing(paths: list[str]) -> list[str]:
        return [p for p in dict.fromkeys(paths) if os.path.exists(p)]

    return existing(must), existing(may)


def _readable_by_others(path: str) -> bool:
    parts = os.path.abspath(path).split(os.sep)[1:]
    for i in range(1, len(parts) + 1):
        try:
            st = os.stat(os.sep + os.sep.join(parts[:i]))
        except OSError:
            return False
        if stat.S_ISDIR(st.st_mode) and not st.st_mode & stat.S_IXOTH:
            return False
        if i == len(parts) and not st.st_mode & stat.S_IROTH:
            return False
    return True


def prepare(private: str, extra: list[str]) -> int:
    """In the child proper (own namespaces, still root): mount its ``/proc``, open the closed
    directories it needs, give ``private`` to its uid; return that uid.

    Raises
    ------
    OSError
        Naming a file the uid could not read (its own mode keeps others out).
    """
    assert OUTER_PID is not None
    _mount(None, "/", None, _MS_REC | _MS_PRIVATE)  # nothing below reaches the host's mounts
    _mount("proc", "/proc", "proc", _MS_NOSUID | _MS_NODEV | _MS_NOEXEC)
    must, may = needed_paths(extra)
    for d in _closed_dirs(must + may):
        if d in must or len(os.listdir(d)) <= MAX_ENTRIES_OPENED:
            _open_up(d)
    closed = [p for p in must if not _readable_by_others(p)]
    if closed:
        raise OSError(f"{closed[0]} is not readable by other users, so not by the detector's own uid")
    uid = child_uid(OUTER_PID)
    for name in [".", *os.listdir(private)]:  # what confine() put there (matplotlib's font cache)
        os.chown(os.path.join(private, name), uid, uid)
    return uid


def become(uid: int) -> None:
    """Take ``uid`` and gid ``uid``, no supplementary groups (every capability is lost)."""
    os.setgroups([])
    os.setresgid(uid, uid, uid)
    os.setresuid(uid, uid, uid)
