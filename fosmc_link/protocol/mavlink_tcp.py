"""MAVLink 2 over TCP, the server side: what PX4's simulator_mavlink connects to.

PX4 SITL's simulator module is a TCP *client* to port 4560 (4560 + instance) by default
(`simulator_mavlink start -c 4560`); the simulator listens. `TcpServerEndpoint` is a
`MavlinkEndpoint` (same packers, counters, signing, tlog) that listens on its bind
address, takes one client at a time, and cuts the byte stream into whole MAVLink frames:
a read may end inside a frame, whose rest comes with the next read. Bytes that are not
the start of a frame are skipped and counted (`bad_data`, once per run of junk). A client
that closes or resets the connection frees the place for the next one (PX4 restarted);
`connections` counts the clients taken.
"""

from __future__ import annotations

import errno
import socket

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.mavlink_udp import (
    MAX_DATAGRAM,
    Address,
    LinkError,
    MavlinkEndpoint,
)
from fosmc_link.protocol.wire import MAGIC_V1, MAGIC_V2, frame_len

_MAGICS = (MAGIC_V2, MAGIC_V1)


def open_tcp_listener(bind: Address) -> socket.socket:
    """A listening TCP socket on `bind` (non-blocking accept); LinkError names a port in use."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a restart within TIME_WAIT
    try:
        sock.bind(bind)
        sock.listen(1)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"TCP port {bind[1]} on {bind[0]} is already in use") from None
        raise LinkError(f"cannot listen on TCP {bind[0]}:{bind[1]}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock


def split_frames(stream: bytearray) -> tuple[bytes, int]:
    """Take the whole MAVLink frames off the front of `stream` (in place): their bytes, and
    how many runs of junk were skipped. An incomplete frame stays in `stream`."""
    out = bytearray()
    junk = 0
    i, n = 0, len(stream)
    while i < n:
        if stream[i] not in _MAGICS:
            j = i + 1
            while j < n and stream[j] not in _MAGICS:
                j += 1
            junk += 1
            i = j
            continue
        if n - i < 3:  # frame_len reads the first three bytes
            break
        size = frame_len(stream, i)
        if n - i < size:
            break
        out += stream[i:i + size]
        i += size
    del stream[:i]
    return bytes(out), junk


class TcpServerEndpoint(MavlinkEndpoint):
    """A MAVLink endpoint that listens on TCP `bind` and speaks to one client at a time.

    `sock` is the listening socket until a client connects, then the connection (so a
    `select` on `sock` wakes for either); `remote` is the client's address while it is
    connected, and sending without a client sends nothing."""

    def _open(self, bind: Address) -> socket.socket:
        self.listener = open_tcp_listener(bind)
        self._conn: socket.socket | None = None
        self._stream = bytearray()
        self.connections = 0
        return self.listener

    @property
    def connected(self) -> bool:
        return self._conn is not None

    def _accept(self) -> Address | None:
        try:
            conn, addr = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return None
        conn.setblocking(True)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # as PX4 sets on its side
        self._conn, self.sock, self.remote = conn, conn, (addr[0], addr[1])
        self._stream.clear()
        self.connections += 1
        return self.remote

    def _drop(self) -> None:
        """The client is gone: listen for the next."""
        if self._conn is not None:
            self._conn.close()
        self._conn, self.sock, self.remote = None, self.listener, None
        self._stream.clear()

    def _receive_now(self) -> tuple[list[mavlink2.MAVLink_message], Address] | None:
        if self._conn is None:
            addr = self._accept()
            return None if addr is None else ([], addr)
        try:
            data = self._conn.recv(MAX_DATAGRAM, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # reset by the peer
            self._drop()
            return None
        if not data:  # the client closed the connection
            self._drop()
            return None
        peer = self.remote
        assert peer is not None
        self._stream += data
        frames, junk = split_frames(self._stream)
        self.counters.bad_data += junk
        return (self.parse(frames) if frames else []), peer

    def _transmit(self, data: bytes, target: Address) -> bool:
        if self._conn is None:
            return False
        try:
            self._conn.sendall(data)
        except OSError:
            self._drop()
            return False
        return True

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
        super().close()  # closes `sock`: the listener once the client is closed
        self.listener.close()
