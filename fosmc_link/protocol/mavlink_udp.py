"""MAVLink 2 over UDP: one socket, one parser, counters and a telemetry log.

Generic plumbing shared by the offboard controller's transport and the SITL
bridge (docs/architecture.md says why this one module is shared). It knows
nothing of control laws or of JSBSim.

- Each UDP datagram is parsed on its own: the parser state is cleared before
  every datagram, so a truncated frame cannot swallow the next good one.
- Several messages sent together go out in one datagram (one system call).
- The lockstep messages are packed and parsed by `fosmc_link.protocol.wire` (struct speed, the
  same bytes as pymavlink); any other datagram goes through pymavlink's parser.
- Everything sent and received can go to a .tlog: per message an 8-byte
  big-endian timestamp in microseconds since 1970, then the raw frame (mavutil reads
  it); `clock_usec` gives the stamps, the caller's wall-clock start plus its sim time.
  Two endpoints of one (system, component), such as the bridge's two sockets, share one
  sequence counter and one log order (`share_with`), as pymavlink's tools expect.
- Signing: with a 32-byte key, outgoing frames are signed, and every incoming
  frame is checked before pymavlink sees it (`fosmc_link.protocol.signing_state`: the
  replay state every endpoint of the process with that key shares, kept on disk):
  unsigned, wrongly signed, replayed and stale frames are dropped and counted by reason.
  pymavlink records a stream's timestamp before it checks the signature, so a forged
  frame with a later timestamp would lock the real sender out (docs/mavlink.md);
  checking first prevents it.
"""

from __future__ import annotations

import dataclasses
import errno
import logging
import os
import select
import socket
import stat
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol import signing_state
from fosmc_link.protocol.signing_state import SigningCounts, SigningState
from fosmc_link.protocol.wire import Packer, decode_datagram

Address = tuple[str, int]
MAX_DATAGRAM = 65535
RECEIVE_BUFFER_BYTES = 1 << 22


class LinkError(RuntimeError):
    """A socket that cannot be opened or used; the message names the address."""


@dataclass
class LinkCounters(SigningCounts):
    """A socket's traffic; on a signed link also the frames refused, by reason
    (SigningCounts: bad_signature is their sum)."""

    datagrams_received: int = 0
    datagrams_sent: int = 0
    messages_received: int = 0
    messages_sent: int = 0
    bad_data: int = 0  # frames that failed the CRC, length or framing checks

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


#: how long MavlinkEndpoint.receive polls before it starts yielding the CPU between polls.
#: Measured on the project machine (BENCHMARKS.md): with one CPU-bound process beside a
#: lockstep flight, polling without yielding flew Example 2 at 1.3x real time, yielding
#: after 100 us at 5-6x and from the first poll at 7-8x; alone, yielding from the first
#: poll cost about 5 % and after 100 us about 1 %, within this machine's noise.
SPIN_PATIENCE_S = 100e-6
_sched_yield = getattr(os, "sched_yield", lambda: None)  # not on every platform


def open_udp(bind: Address) -> socket.socket:
    """A UDP socket bound to `bind`; a port in use raises LinkError naming it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # a large receive buffer rides out bursts (and floods) without dropping real traffic
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    try:
        sock.bind(bind)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"UDP port {bind[1]} on {bind[0]} is already in use") from None
        raise LinkError(f"cannot bind UDP {bind[0]}:{bind[1]}: {exc.strerror}") from None
    return sock


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A port the OS says is free now (another process may still take it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class MavlinkEndpoint:
    """A bound UDP socket speaking MAVLink 2 as (system_id, component_id)."""

    def __init__(
        self,
        bind: Address,
        *,
        system_id: int,
        component_id: int,
        remote: Address | None = None,
        tlog: BinaryIO | None = None,
        clock_usec: Callable[[], int] | None = None,
        signing_key: bytes | None = None,
        link_id: int = 0,
        share_with: MavlinkEndpoint | None = None,
        signing: SigningState | None = None,
    ) -> None:
        self.sock = self._open(bind)
        self.address: Address = self.sock.getsockname()
        self.remote = remote
        if share_with is not None and (share_with.mav.srcSystem, share_with.mav.srcComponent) \
                != (system_id, component_id):
            raise LinkError("an endpoint shares its sequence only with the same system and "
                            "component")
        #: share_with's: one sequence counter for the (system, component) on both sockets
        self.mav = share_with.mav if share_with is not None else \
            mavlink2.MAVLink(None, system_id, component_id)
        self.mav.robust_parsing = True
        self.counters = LinkCounters()
        self.tlog = tlog
        self.clock_usec = clock_usec or (lambda: int(time.time() * 1e6))
        self._ts = struct.Struct(">Q")
        #: hold the tlog records of received frames until this endpoint next sends (written
        #: then, after the sendto): the bridge answers a lockstep reply before logging it
        self.defer_received_log = False
        #: share_with's too: whichever endpoint writes next writes them first (stamp order)
        self._held_log: list[bytes] = [] if share_with is None else share_with._held_log
        #: False: the tlog leaves out what is sent and received meanwhile (a flight's thinned
        #: logs keep some ticks' traffic only; experiment/spec_log.py)
        self.log_traffic = True
        if signing_key is not None:
            if len(signing_key) != 32:
                raise LinkError("a MAVLink 2 signing key must be 32 bytes")
            self.mav.signing.secret_key = signing_key
            self.mav.signing.link_id = link_id
            self.mav.signing.sign_outgoing = True
            self.mav.signing.allow_unsigned_callback = None
        #: the replay state (None: unsigned); by default the one of this process and key
        try:
            self.signing = None if signing_key is None else \
                signing or signing_state.shared(signing_key)
        except signing_state.SigningStateError as exc:
            self.sock.close()
            raise LinkError(str(exc)) from None
        if self.signing is not None:  # the timestamp starts past all this key has seen
            self.signing.attach((system_id, component_id, link_id), self.mav.signing)
        self.signed = signing_key is not None
        self.spin_s = 0.0  # poll this long before blocking in receive (see receive)
        self._polling_pays = True  # the last wait was shorter than spin_s (see receive)
        self._packers: dict[type, Packer] = {}
        self._buffer = bytearray(MAX_DATAGRAM)
        self._view = memoryview(self._buffer)

    def _open(self, bind: Address) -> socket.socket:
        """The socket (a subclass opens another kind: `mavlink_tcp.TcpServerEndpoint`)."""
        return open_udp(bind)

    # -- sending ------------------------------------------------------------------
    def packer(self, cls: type) -> Packer:
        """A struct-speed packer of `cls` frames from this endpoint (fosmc_link.protocol.wire)."""
        pk = self._packers.get(cls)
        if pk is None:
            pk = self._packers[cls] = Packer(self.mav, cls)
        return pk

    def pack(self, msg: mavlink2.MAVLink_message) -> bytes:
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF  # as MAVLink.send does
        return frame

    def send(self, msgs: Iterable[mavlink2.MAVLink_message], addr: Address | None = None) -> int:
        """Pack `msgs` into one datagram and send it; returns the bytes sent (0: no peer)."""
        return self.send_frames([self.pack(m) for m in msgs], addr)

    def send_frames(self, frames: list[bytes], addr: Address | None = None) -> int:
        """Send packed frames in one datagram; returns the bytes sent (0: no peer)."""
        target = addr or self.remote
        if target is None or not frames:
            return 0
        data = b"".join(frames)
        if not self._transmit(data, target):
            return 0
        self.counters.datagrams_sent += 1
        self.counters.messages_sent += len(frames)
        if self.tlog is not None:
            if self._held_log:
                self.flush_log()
            if self.log_traffic:
                ts = self._ts.pack(self.clock_usec())
                self.tlog.write(b"".join(ts + f for f in frames))
        return len(data)

    def _transmit(self, data: bytes, target: Address) -> bool:
        """Put `data` on the wire to `target`; False when there was no one to send to."""
        try:
            self.sock.sendto(data, target)
        except OSError as exc:
            raise LinkError(f"send to {target[0]}:{target[1]} failed: {exc.strerror}") from None
        return True

    def flush_log(self) -> None:
        """Write the held tlog records of received frames (see defer_received_log)."""
        if self._held_log and self.tlog is not None:
            self.tlog.write(b"".join(self._held_log))
        self._held_log.clear()

    def _log_received(self, record: bytes) -> None:
        if self.defer_received_log:
            self._held_log.append(record)
        else:
            if self._held_log:
                self.flush_log()
            self.tlog.write(record)  # type: ignore[union-attr]

    # -- receiving ----------------------------------------------------------------
    def receive(
        self, timeout_s: float | None
    ) -> tuple[list[mavlink2.MAVLink_message], Address | None]:
        """One datagram's messages (or [] on timeout). Bad frames are counted, never returned.

        With `spin_s` > 0 it first polls without blocking for that long: in a lockstep
        ping-pong on a small machine, waking a blocked process costs more than the
        message itself. After SPIN_PATIENCE_S of polling it yields the CPU between polls
        (sched_yield: at once back when nothing else wants the CPU), so a poller never
        holds a core that its peer, or any other process, is waiting for. It polls only
        while polling pays: after a wait longer than `spin_s` (a peer on the wall clock,
        such as a real-time bridge or an autopilot, whose messages come every few ms) the
        next waits block at once, until one shorter than `spin_s` turns polling on again.
        A datagram that was already waiting says nothing of the peer's pace, and changes
        neither. The socket stays in blocking mode: polls pass MSG_DONTWAIT, waits go
        through select, so no call switches the socket's mode, and datagrams land in one
        preallocated buffer."""
        if self.spin_s <= 0.0 or timeout_s == 0.0:
            return self._wait(timeout_s)
        got = self._receive_now()
        if got is not None:
            return got
        start = time.perf_counter()
        if self._polling_pays:
            end = start + min(self.spin_s, timeout_s or self.spin_s)
            patient = start + SPIN_PATIENCE_S
            while True:  # its first poll is the one above
                now = time.perf_counter()
                if now >= end:
                    break
                if now >= patient:
                    _sched_yield()
                got = self._receive_now()
                if got is not None:
                    return got
            if timeout_s is not None:
                timeout_s = max(0.0, timeout_s - self.spin_s)
        got = self._wait(timeout_s)
        waited = time.perf_counter() - start
        if got[1] is not None or waited >= self.spin_s:  # a timeout says only "at least"
            self._polling_pays = waited < self.spin_s
        return got

    def _wait(self, timeout_s: float | None) -> tuple[list[mavlink2.MAVLink_message],
                                                      Address | None]:
        """The next datagram's messages, blocking in select up to `timeout_s` (None: no
        limit, 0: only what is waiting); ([], None) if none came."""
        if timeout_s is None or timeout_s > 0.0:
            try:
                ready, _, _ = select.select([self.sock], [], [], timeout_s)
            except InterruptedError:
                ready = []
            if not ready:
                return [], None
        return self._receive_now() or ([], None)

    def _receive_now(self) -> tuple[list[mavlink2.MAVLink_message], Address] | None:
        """The next datagram's messages if one is waiting, else None (never blocks)."""
        try:
            n, addr = self.sock.recvfrom_into(self._buffer, MAX_DATAGRAM, socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN):
                return None
            raise LinkError(f"receive on {self.address[0]}:{self.address[1]} failed: "
                            f"{exc.strerror}") from None
        return self.parse(self._view[:n].tobytes()), addr

    def parse(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        self.counters.datagrams_received += 1
        if self.signing is not None:
            data, truncated = self.signing.verify(data, self.counters)
            self.counters.bad_data += truncated
            if not data:
                return []
        fast = decode_datagram(data)
        if fast is not None:  # the common case: only well-formed hot-path frames
            self.counters.messages_received += len(fast)
            if self.tlog is not None and self.log_traffic:
                ts = self._ts.pack(self.clock_usec())
                self._log_received(b"".join(ts + m.get_msgbuf() for m in fast))
            return fast  # type: ignore[return-value]
        mav = self.mav
        # a datagram stands alone: forget whatever a previous one left half-parsed
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        good: list[mavlink2.MAVLink_message] = []
        try:
            msgs = mav.parse_buffer(data) or []
        except (mavlink2.MAVError, struct.error, ValueError, IndexError, TypeError):
            self.counters.bad_data += 1
            return good
        for m in msgs:
            if isinstance(m, mavlink2.MAVLink_bad_data):
                if "signature" in str(getattr(m, "reason", "")).lower():
                    signing_state.refuse(self.counters, "signature_mismatch")
                else:
                    self.counters.bad_data += 1
                continue
            good.append(m)
        self.counters.messages_received += len(good)
        if self.tlog is not None and good and self.log_traffic:
            ts = self._ts.pack(self.clock_usec())
            self._log_received(b"".join(ts + bytes(m.get_msgbuf()) for m in good))
        return good

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.flush_log()
        self.sock.close()
        if self.signing is not None:  # keeps its timestamps on disk
            self.signing.detach(self.mav.signing)


def peak_rss_mib() -> float | None:
    """This process's peak resident memory (VmHWM, Linux), MiB; None where unknown. Not
    ru_maxrss: after a vfork and exec that reports the parent's peak."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def read_signing_key(path: str | None, env: str = "FOSMC_MAVLINK_KEY") -> bytes | None:
    """A 32-byte key from the file `path` (hex or raw), else from `$env`, never the command
    line; None when neither is given. LinkError for a variable that is set but empty (not a
    way to fly unsigned) and for a key that is not 32 bytes or 64 hex digits; a key file
    that others may read or write gets a warning (logging, on stderr), as ssh gives."""
    if path:
        where = f"signing key file {path}"
        _warn_if_open(Path(path))
        raw = Path(path).read_bytes()
        text = raw.strip() if len(raw.strip()) == 64 else raw
    else:
        value = os.environ.get(env)
        if value is None:
            return None
        where = f"${env}"
        if not value.strip():
            raise LinkError(f"${env} is set but empty: unset it to fly unsigned, or set it "
                            "to the key's 64 hex digits")
        text = value.strip().encode()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode())
        except ValueError:
            pass
    if len(text) != 32:
        raise LinkError(f"{where}: a MAVLink signing key must be 32 bytes or 64 hex digits")
    return bytes(text)


def _warn_if_open(path: Path) -> None:
    """Warn when others than the owner may read or write the key file `path`."""
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        return  # reading it says why
    if mode & 0o066:
        logging.getLogger(__name__).warning(
            "warning: signing key file %s can be read or written by others (mode %04o): "
            "whoever reads it can sign frames; chmod 600 %s", path, mode, path)
