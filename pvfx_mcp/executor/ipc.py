"""Length-prefixed JSON messages (with optional file descriptors) over a Unix socket.

JSON both ways: the parent never unpickles anything a worker sends.
"""

from __future__ import annotations

import json
import socket
import struct

_HEADER = struct.Struct("!I")
MAX_MESSAGE = 1 << 20
MAX_FDS = 8


class ChannelClosed(Exception):
    pass


def send(sock: socket.socket, msg: dict, fds=()) -> None:
    data = json.dumps(msg, separators=(",", ":")).encode()
    payload = _HEADER.pack(len(data)) + data
    if fds:
        socket.send_fds(sock, [payload[:1]], list(fds))
        sock.sendall(payload[1:])
    else:
        sock.sendall(payload)


def _recv_exact(sock, n: int, fds: list) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        data, got, _flags, _addr = socket.recv_fds(sock, n - len(buf), MAX_FDS)
        if not data:
            for fd in got:
                _close(fd)
            raise ChannelClosed("peer closed the channel")
        fds.extend(got)
        buf += data
    return bytes(buf)


def _close(fd):
    import os

    try:
        os.close(fd)
    except OSError:
        pass


def recv(sock: socket.socket) -> tuple[dict, list]:
    fds: list = []
    (length,) = _HEADER.unpack(_recv_exact(sock, _HEADER.size, fds))
    if length > MAX_MESSAGE:
        raise ChannelClosed("message too large")
    data = _recv_exact(sock, length, fds)
    try:
        msg = json.loads(data)
    except ValueError:
        raise ChannelClosed("malformed message") from None
    if not isinstance(msg, dict):
        raise ChannelClosed("malformed message")
    return msg, fds
