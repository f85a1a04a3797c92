"""Length-prefixed messages between a sandbox and its supervisor, over a unix socket.

The framing is ``multiprocessing.connection.Connection``'s (a 4-byte big-endian length, then
the bytes), without its copies: a message is received straight into one buffer, and sent from
several (the request kind and a trial's payload of ~160 kB are not joined first). Waiting uses
one ``poll`` object per channel instead of a new selector per call.
"""

from __future__ import annotations

import select
import socket
import struct

#: ``poll`` events that end a wait: data, or the peer gone (a read then reports which).
_READY = select.POLLIN | select.POLLHUP | select.POLLERR
_HEADER = struct.Struct("!i")


class Channel:
    """One end of a message stream.

    Parameters
    ----------
    sock : socket.socket or int
        A connected stream socket, or its file descriptor (the channel then owns it).
    """

    def __init__(self, sock: socket.socket | int) -> None:
        self.sock = sock if isinstance(sock, socket.socket) else socket.socket(fileno=sock)
        self._poller = select.poll()
        self._poller.register(self.sock.fileno(), _READY)

    def fileno(self) -> int:
        """The socket's file descriptor."""
        return self.sock.fileno()

    def send(self, *parts: bytes) -> None:
        """Send the concatenation of ``parts`` as one message, in one gathered write.

        Raises
        ------
        OSError
            When the peer is gone.
        """
        views = [memoryview(p).cast("B") for p in parts]
        size = sum(v.nbytes for v in views)
        if size > 0x7FFFFFFF:
            raise ValueError(f"message of {size} bytes is too long")
        pending = [memoryview(_HEADER.pack(size)), *views]
        while pending:
            sent = self.sock.sendmsg(pending)
            # A blocking unix socket sends everything but for a signal: then go on from there.
            while pending and sent >= pending[0].nbytes:
                sent -= pending.pop(0).nbytes
            if pending and sent:
                pending[0] = pending[0][sent:]

    def poll(self, timeout: float) -> bool:
        """Whether a message (or the end of the stream) can be read within ``timeout`` seconds."""
        return bool(self._poller.poll(max(0, int(timeout * 1000))))

    def recv(self, max_bytes: int) -> bytearray:
        """The next message.

        Raises
        ------
        EOFError
            When the peer closed the stream.
        OSError
            When the length announced is negative or over ``max_bytes``.
        """
        (size,) = _HEADER.unpack(self._exact(4))
        if size < 0 or size > max_bytes:
            raise OSError(f"bad message length {size}")
        return self._exact(size)

    def _exact(self, n: int) -> bytearray:
        buf = bytearray(n)
        view = memoryview(buf)
        got = 0
        while got < n:
            k = self.sock.recv_into(view[got:], n - got)
            if k == 0:
                raise EOFError
            got += k
        return buf

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
