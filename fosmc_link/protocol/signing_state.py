"""MAVLink 2 signing: the frame check and the replay state it keeps, per key, per process,
on disk.

The rules are the MAVLink 2 signing spec's (mavlink.io, "Message Signing", "Timestamp
handling"): a timestamp counts 10 µs units since 2015-01-01 00:00 UTC; each stream, a
(system, component, link id), must send ever later timestamps; a receiver refuses a
timestamp not later than the newest it accepted from that stream, and a new stream's first
timestamp when it is more than one minute older than the receiver's clock; a system starts
its own timestamp at the later of its clock and the newest it stored, and moves it up to
any later timestamp it accepts.

One `SigningState` serves every endpoint of a process that has the same key (`shared`),
whatever socket a frame comes in on, so a frame taken by one socket is a replay to all.
It is kept in a small JSON file per key (`state_dir()`, the file named by a hash of the key,
never the key), read when the state is made, so a new process never accepts a timestamp
older than the newest one an earlier process with that key accepted from the stream.
The file is written atomically (a temporary file renamed over it, under a lock, merged
with what other processes wrote meanwhile), at most once every `SAVE_EVERY_S` while frames
are accepted (without fsync: a write then costs about 0.5 ms, with it milliseconds more),
and again, with fsync, when an endpoint closes and at exit: a crash loses at most the last
second's newest timestamps, and only frames from that second could be replayed into the
next process.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import logging
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fosmc_link.protocol.wire import (
    CRC_LEN,
    HEADER_LEN,
    IFLAG_SIGNED,
    MAGIC_V2,
    SIGNATURE_LEN,
    frame_len,
)

MAVLINK_EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01 00:00 UTC
TICKS_PER_S = 100_000  # signing timestamps count 10 µs units
FRESH_TICKS = 60 * TICKS_PER_S  # a new stream's first timestamp may lag our clock this much
SAVE_EVERY_S = 1.0  # at most one write of the state file per second while frames come
_monotonic = time.monotonic
STATE_DIR_ENV = "FOSMC_SIGNING_STATE_DIR"
MAX_TIMESTAMP = (1 << 48) - 1

Stream = tuple[int, int, int]  # (system id, component id, link id)


class SigningStateError(RuntimeError):
    """A state file that cannot be read or written; the message names it."""


def signing_ticks(unix_s: float) -> int:
    """A signing timestamp (10 µs units since 2015-01-01 UTC) from seconds since 1970."""
    return int((unix_s - MAVLINK_EPOCH_UNIX_S) * TICKS_PER_S)


def state_dir() -> Path:
    """Where the state files live: $FOSMC_SIGNING_STATE_DIR, else $XDG_STATE_HOME/fosmc-link,
    else ~/.local/state/fosmc-link."""
    explicit = os.environ.get(STATE_DIR_ENV)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "fosmc-link"


def key_tag(key: bytes) -> str:
    """A name for `key` that does not reveal it (the state file's name)."""
    return hashlib.sha256(b"fosmc-link signing state\0" + key).hexdigest()[:24]


@dataclass
class SigningCounts:
    """Frames a signed link refused, by reason (LinkCounters carries them)."""

    bad_signature: int = 0  # all of the four below
    signature_mismatch: int = 0  # signed, but not with this key (another key, or altered)
    signature_replayed: int = 0  # not later than the newest timestamp of its stream
    signature_stale: int = 0  # a new stream's first timestamp, over a minute old
    signature_unsigned: int = 0  # no signature (or not MAVLink 2)


def refuse(counts: SigningCounts, reason: str) -> None:
    """Count a frame signing refused, by its reason; bad_signature is the sum of them."""
    counts.bad_signature += 1
    setattr(counts, reason, getattr(counts, reason) + 1)


def refusal_line(counts: SigningCounts) -> str:
    """One line for a person: how many frames signing refused, and why ("" if none)."""
    if not counts.bad_signature:
        return ""
    reasons = [(counts.signature_mismatch, "bad signature (another key?)"),
               (counts.signature_replayed, "replayed"), (counts.signature_stale, "stale"),
               (counts.signature_unsigned, "unsigned")]
    text = ", ".join(f"{n} {why}" for n, why in reasons if n)
    return f"signing refused {counts.bad_signature} frames: {text}"


def refusal_lines(links: dict[str, SigningCounts]) -> list[str]:
    """`refusal_line` of each named link that refused any frame, the name first."""
    return [f"{name}: {refusal_line(c)}" for name, c in links.items() if c.bad_signature]


class SigningState:
    """The replay state of one key in this process: the newest accepted timestamp per
    stream, the timestamps its endpoints send with, and the file that keeps both."""

    def __init__(self, key: bytes, directory: Path | None, *,
                 clock: Callable[[], float] = time.time) -> None:
        self.key = key
        self.clock = clock
        self.path = None if directory is None else Path(directory) / f"{key_tag(key)}.json"
        self.newest: dict[Stream, int] = {}  # the newest accepted timestamp per stream
        self.sent: dict[Stream, int] = {}  # per own stream: every timestamp sent is below
        self._senders: list[tuple[Stream, Any]] = []  # (stream, a MAVLink object's signing)
        self._next_save = 0.0
        self._changed = False
        self._warned = False
        self._top = 0  # the newest timestamp accepted from any stream
        if self.path is not None:  # read, and written once at once: an error shows now
            stored = self._read()
            self.newest.update(stored["streams"])
            self.sent.update(stored["sent"])
            self._changed = True
            self.save()

    # -- the clock and the senders --------------------------------------------------------
    def now(self) -> int:
        """This receiver's clock: the later of the wall clock, what its endpoints send and
        the newest timestamp it accepted."""
        return max([signing_ticks(self.clock()), self._top,
                    *(s.timestamp for _, s in self._senders)])

    def attach(self, stream: Stream, signing: Any) -> None:
        """Start `signing` (a pymavlink MAVLinkSigning that sends as `stream`) past every
        timestamp this key's processes have seen or sent on that stream."""
        start = max([signing_ticks(self.clock()), self.newest.get(stream, -1) + 1,
                     self.sent.get(stream, 0),
                     *(s.timestamp for own, s in self._senders if own == stream)])
        signing.timestamp = start
        self._senders.append((stream, signing))

    def detach(self, signing: Any) -> None:
        """`signing` sends no more: keep where it got to, and write the file."""
        for own, s in self._senders:
            if s is signing:
                self.sent[own] = max(self.sent.get(own, 0), s.timestamp)
        self._senders = [(own, s) for own, s in self._senders if s is not signing]
        self._changed = True
        self.flush()

    # -- the check ----------------------------------------------------------------------
    def verify(self, data: bytes, counts: SigningCounts) -> tuple[bytes, int]:
        """The frames of `data` that are correctly signed and new, joined (`data` itself when
        that is all of them, the usual case), and the number of frames cut short (bad data).
        Every other frame is counted in `counts` by reason."""
        kept: list[bytes] = []
        kept_len = 0
        i, n = 0, len(data)
        key, newest = self.key, self.newest
        truncated = top = 0
        while i < n:
            if data[i] != MAGIC_V2 or i + HEADER_LEN + CRC_LEN > n:
                refuse(counts, "signature_unsigned")  # not MAVLink 2: nothing here is signed
                break
            total = frame_len(data, i)
            frame = data[i:i + total]  # a copy: for a frame this small, cheaper than a view
            i += total
            if i > n:
                truncated += 1
                break
            if not frame[2] & IFLAG_SIGNED:
                refuse(counts, "signature_unsigned")
                continue
            # the signature: link id (1), timestamp (6), then the hash (6) that ends the frame
            if hashlib.sha256(key + frame[:-6]).digest()[:6] != frame[-6:]:
                refuse(counts, "signature_mismatch")
                continue
            stream = (frame[5], frame[6], frame[-SIGNATURE_LEN])
            ts = int.from_bytes(frame[-12:-6], "little")
            last = newest.get(stream)
            if last is None:
                if ts + FRESH_TICKS < self.now():
                    refuse(counts, "signature_stale")
                    continue
            elif ts <= last:
                refuse(counts, "signature_replayed")
                continue
            newest[stream] = ts
            if ts > top:
                top = ts
            kept.append(frame)
            kept_len += total
        if top:  # the file is written if the last write was a second ago
            self._changed = True
            if top > self._top:
                self._top = top
            if _monotonic() >= self._next_save and self.path is not None:
                self.flush(durable=False)
        return (data if kept_len == n else b"".join(kept)), truncated

    def _catch_up(self) -> None:
        """The senders move up past the newest timestamp accepted (the spec: a system's
        timestamp follows the latest it accepts); done at each write, not per frame."""
        for _, s in self._senders:
            if s.timestamp <= self._top:
                s.timestamp = self._top + 1

    def flush(self, *, durable: bool = True) -> None:
        """`save`, for a flight in progress: a file that cannot be written is said once, on
        stderr (logging), and the state is kept in memory; the flight goes on."""
        try:
            self.save(durable=durable)
        except SigningStateError as exc:
            if not self._warned:
                self._warned = True
                logging.getLogger(__name__).warning("warning: %s", exc)

    # -- the file -----------------------------------------------------------------------
    def save(self, *, durable: bool = True) -> None:
        """Write the state file now (atomically, merged with what is there) if anything
        changed since the last write; `durable`: on the disk before it returns (fsync; a
        flight's writes skip it: a rename is atomic without it, and it costs milliseconds)."""
        if self.path is None or not self._changed:
            self._catch_up()
            return
        self._next_save = _monotonic() + SAVE_EVERY_S
        self._changed = False
        self._catch_up()
        sent = dict(self.sent)
        for own, s in self._senders:
            sent[own] = max(sent.get(own, 0), s.timestamp)
        try:
            self.path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            with _locked(self.path.with_suffix(".lock")):
                stored = self._read()
                _merge(stored["streams"], self.newest)
                _merge(stored["sent"], sent)
                _write_atomic(self.path, {"format": 1, "streams": _encode(stored["streams"]),
                                          "sent": _encode(stored["sent"])}, durable)
        except OSError as exc:
            raise SigningStateError(f"cannot write the signing state file {self.path}: "
                                    f"{exc.strerror}") from None

    def _read(self) -> dict[str, dict[Stream, int]]:
        assert self.path is not None
        try:
            raw = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {"streams": {}, "sent": {}}
        except (OSError, ValueError) as exc:
            raise SigningStateError(f"signing state file {self.path}: cannot read it "
                                    f"({exc}); it guards against replayed frames: remove it "
                                    "only if no old signed frames can reach this link") from None
        if not isinstance(raw, dict) or raw.get("format") != 1:
            raise SigningStateError(f"signing state file {self.path}: expected an object with "
                                    "format 1")
        return {name: _decode(raw.get(name, {}), self.path, name) for name in ("streams", "sent")}


def _merge(into: dict[Stream, int], other: dict[Stream, int]) -> None:
    for stream, ts in other.items():
        if ts > into.get(stream, -1):
            into[stream] = ts


def _encode(streams: dict[Stream, int]) -> dict[str, int]:
    return {"/".join(map(str, s)): ts for s, ts in sorted(streams.items())}


def _decode(table: Any, path: Path, name: str) -> dict[Stream, int]:
    """The streams of the file's `name` table ('system/component/link' -> timestamp)."""
    out: dict[Stream, int] = {}
    if not isinstance(table, dict):
        raise SigningStateError(f"signing state file {path}: '{name}' must be an object")
    for text, ts in table.items():
        parts = str(text).split("/")
        ok = len(parts) == 3 and all(p.isdigit() and int(p) < 256 for p in parts)
        if not ok or isinstance(ts, bool) or not isinstance(ts, int) \
                or not 0 <= ts <= MAX_TIMESTAMP:
            raise SigningStateError(f"signing state file {path}: '{name}.{text}' must be "
                                    "system/component/link -> a 48-bit timestamp")
        sys_id, comp_id, link_id = (int(p) for p in parts)
        out[(sys_id, comp_id, link_id)] = ts
    return out


def _write_atomic(path: Path, content: dict, durable: bool) -> None:
    """Write `content` as JSON to a temporary file beside `path`, then rename it over
    `path`: a reader sees the old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:  # mkstemp's file is the owner's alone (0600)
            json.dump(content, fh, indent=1)
            if durable:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def _locked(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive lock on `lock_path` (two processes with one key write in turn)."""
    try:
        import fcntl
    except ImportError:  # not on every platform: the rename alone is still atomic
        yield
        return
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


_SHARED: dict[tuple[str, Path | None], SigningState] = {}


def shared(key: bytes, directory: Path | None = None) -> SigningState:
    """This process's state for `key` (kept in `directory`, default `state_dir()`): every
    endpoint with that key uses the same one, and it is written at exit."""
    where = state_dir() if directory is None else Path(directory)
    tag = (key_tag(key), where)
    state = _SHARED.get(tag)
    if state is None:
        state = _SHARED[tag] = SigningState(key, where)
        atexit.register(state.flush)
    return state
