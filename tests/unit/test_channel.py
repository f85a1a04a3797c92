"""The sandbox's message channel: framing, large messages, the end of the stream."""

from __future__ import annotations

import socket
import struct
import threading

import numpy as np
import pytest

from fddbench.detect.channel import Channel


def _pair() -> tuple[Channel, Channel]:
    a, b = socket.socketpair()
    return Channel(a), Channel(b.detach())  # a socket object, and a bare descriptor


def test_parts_arrive_as_one_message_in_order() -> None:
    a, b = _pair()
    arr = np.arange(5, dtype=float)
    a.send(b"s", b"", b"payload", arr)
    assert b.poll(1.0)
    assert bytes(b.recv(1 << 20)) == b"spayload" + arr.tobytes()
    a.send()  # an empty message
    assert bytes(b.recv(1 << 20)) == b""
    assert not b.poll(0.0)


def test_a_message_larger_than_the_socket_buffer_arrives_whole() -> None:
    a, b = _pair()
    big = np.random.default_rng(0).bytes(8 << 20)  # several times a unix socket's buffer
    got: list[bytearray] = []
    reader = threading.Thread(target=lambda: got.extend(b.recv(16 << 20) for _ in range(2)))
    reader.start()
    a.send(b"r", big)
    a.send(big[:3])
    reader.join(10)
    assert bytes(got[0]) == b"r" + big and bytes(got[1]) == big[:3]


def test_the_multiprocessing_framing_is_kept() -> None:
    raw, other = socket.socketpair()
    ch = Channel(other)
    ch.send(b"abc")
    assert raw.recv(16) == struct.pack("!i", 3) + b"abc"


def test_a_closed_peer_is_eof_and_a_bad_length_is_an_oserror() -> None:
    raw, other = socket.socketpair()
    ch = Channel(other)
    raw.sendall(struct.pack("!i", 1 << 20))
    with pytest.raises(OSError, match="bad message length"):
        ch.recv(1000)
    raw.sendall(struct.pack("!i", 10) + b"short")
    raw.close()
    assert ch.poll(1.0)  # the end of the stream wakes a waiting reader
    with pytest.raises(EOFError):
        ch.recv(1000)
