"""Shared-memory slots that carry a trial's arrays from a supervisor to its sandbox child.

A trial's per-sample arrays (~160 kB for 20 s at 100 Hz) used to travel through the sandbox's
socket: copied into the kernel by the supervisor, out of it by the child, then copied once more
by the child to tell whether the detector changed them. Here the supervisor writes them into a
slot of a memory file (``memfd``) of its own, and the socket carries only the slot's place.

The child receives a read-only descriptor of that file and maps it twice:

- *privately* (copy-on-write) for its detector: a detector that writes into its inputs changes
  its own pages only, never the supervisor's file or a later trial;
- *shared and read-only* as the reference: after ``run``, the detector's view is compared with
  it bit for bit (a detector that changed its inputs is an error, as before).

A read-only descriptor cannot be mapped writable and shared, so a child cannot write into the
file. Slots are reused round robin; a supervisor queues at most :data:`SLOTS` trials in a child,
and the child is done with a slot when it replies. A detector may keep references to its inputs
past ``run`` (a list of past observations): the child then makes the slot's pages its own
(copy-on-write, by writing them) before it replies, and maps the file anew for the next trials,
so the kept arrays never change under it.
"""

from __future__ import annotations

import mmap
import os
import weakref
from typing import Any

import numpy as np

#: Trials queued at once in one child: slots per sandbox (a work unit's lockstep batch,
#: :data:`fddbench.defaults.LOCKSTEP_LANES`; the file's pages are touched only when used).
SLOTS = 8
#: Largest block of a trial's arrays in a slot [bytes] (50 000 samples of 10 arrays); a larger
#: trial goes through the socket as before. Only the pages written take memory.
SLOT_BYTES = 4 << 20
#: Whether this system has memory files (Linux): else every trial goes through the socket.
AVAILABLE = hasattr(os, "memfd_create") and hasattr(mmap, "MAP_PRIVATE")


class TrialSlots:
    """The supervisor's side: a memory file of :data:`SLOTS` slots, written here.

    ``child_fd`` is a read-only descriptor of the file, for the child (passed at its fork).
    """

    def __init__(self) -> None:
        self.fd = os.memfd_create("fddbench-trials", os.MFD_CLOEXEC)
        try:
            # Owner-only: a child with another uid cannot reopen its read-only descriptor for
            # writing through /proc/self/fd (memory files are created 0777).
            os.fchmod(self.fd, 0o600)
            os.ftruncate(self.fd, SLOTS * SLOT_BYTES)
            self.map = mmap.mmap(self.fd, SLOTS * SLOT_BYTES)
            # Reopened read-only: the child's descriptor cannot map the file writable and shared.
            self.child_fd = os.open(f"/proc/self/fd/{self.fd}", os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            os.close(self.fd)
            raise
        self._next = 0

    @staticmethod
    def fits(block: np.ndarray | None) -> bool:
        """Whether ``block`` goes in a slot (else it goes inline, through the socket)."""
        return block is not None and 0 < block.nbytes <= SLOT_BYTES

    def put(self, block: np.ndarray) -> int:
        """Copy ``block`` into the next slot and return its offset in the file.

        The caller guarantees that the child has answered the trial that used this slot last
        (fewer than :data:`SLOTS` trials pending).
        """
        offset = self._next * SLOT_BYTES
        self._next = (self._next + 1) % SLOTS
        dst = np.frombuffer(self.map, np.float64, block.size, offset)
        dst[:] = block.reshape(-1)
        return offset

    def close(self) -> None:
        """Unmap and close the file (a child that still maps it keeps its pages)."""
        try:
            self.map.close()
        except BufferError:  # an array of ours still views it: the process exit unmaps it
            pass
        for fd in (self.fd, self.child_fd):
            try:
                os.close(fd)
            except OSError:
                pass


class SlotReader:
    """The child's side: the file mapped privately (the detector's views) and shared read-only
    (the reference that tells whether the detector changed its inputs).

    Parameters
    ----------
    fd : int
        The read-only descriptor the supervisor passed.
    """

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.reference = mmap.mmap(fd, 0, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ)
        self.size = len(self.reference)
        self._map_private()

    def _map_private(self) -> None:
        # A new mapping: the pages of the old one that were written (by a detector, or to keep
        # a retained trial) stay with it and with whatever still refers to them.
        self.private = memoryview(
            mmap.mmap(self.fd, 0, flags=mmap.MAP_PRIVATE, prot=mmap.PROT_READ | mmap.PROT_WRITE)
        )

    def block(self, offset: int, rows: int, n: int) -> tuple[np.ndarray, Any]:
        """The ``(rows, n)`` float64 block at ``offset``, in the detector's private mapping, and a
        token for :meth:`changed` and :meth:`release`.

        Raises
        ------
        ValueError
            When the block does not lie inside the file.
        """
        nbytes = 8 * rows * n
        if offset < 0 or offset % 8 or offset + nbytes > self.size:
            raise ValueError("trial slot outside the shared file")
        flat = np.frombuffer(self.private, np.float64, rows * n, offset)
        # Every view of the block (rows, slices, np.asarray) refers to ``flat``: while one lives,
        # so does ``flat``. The weak reference tells, after run, whether the detector kept one.
        return flat.reshape(rows, n), (weakref.ref(flat), offset, nbytes)

    def changed(self, block: np.ndarray, token: Any) -> bool:
        """Whether ``block`` differs from what the supervisor wrote, bit for bit (NaNs too)."""
        _, offset, nbytes = token
        theirs = np.frombuffer(self.reference, np.uint64, nbytes // 8, offset)
        return not np.array_equal(block.reshape(-1).view(np.uint64), theirs)

    def release(self, token: Any, dirty: bool) -> None:
        """Done with a slot, once every array of the trial this process holds is dropped.

        ``dirty``: the detector wrote into it. A slot still referred to (the detector kept its
        inputs, or its output views them) is made this mapping's own, so that what refers to
        it never changes; after either, the next trials get a fresh private mapping.
        """
        alive, offset, nbytes = token
        if alive() is not None:
            segment = self.private[offset : offset + nbytes]
            segment[:] = bytes(segment)  # copy-on-write of every page: frozen as they are now
            del segment
            dirty = True
        if dirty:
            self._map_private()
