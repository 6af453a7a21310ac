"""MAVLink 2 frames of fixed-layout messages at `struct` speed, for the lockstep hot path.

pymavlink builds a message object, a header object and several byte arrays for every
frame it packs or parses: about 9 us to pack and 16 us to parse a HIL message,
most of a lockstep tick's budget. This module does the same work with one precompiled
`struct` per message type, taken from pymavlink's own generated classes (field order,
array lengths, CRC extra), so the wire format is still pymavlink's; tests check every
registered type both ways against pymavlink.

- `Packer`: declared-order fields -> one complete frame (header, payload with MAVLink 2's
  trailing zeros trimmed, CRC, optional signature). It shares the `MAVLink` object's
  sequence number and signing state, so frames packed here and by pymavlink interleave.
  `frame_wire` takes the values already flat in wire order (the hot path; a caller checks
  its assumption once with `require_wire_order`).
- `decode_datagram`: a datagram made only of well-formed, registered frames -> light
  messages with pymavlink's interface (`get_type()`, `get_srcSystem()`, fields by name).
  Anything else (an unknown type, a bad CRC, junk, a truncated frame) returns None, and
  the caller hands the whole datagram to pymavlink's robust parser, which handles and
  counts it exactly as before. Signatures are checked by the caller first
  (`MavlinkEndpoint._verified`).

Types with character arrays are not registered (their strings need pymavlink's handling).
"""

from __future__ import annotations

import binascii
import hashlib
import re
import struct
from collections.abc import Callable, Sequence
from operator import itemgetter
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
HEADER_LEN_V1 = 6  # magic, len, seq, sysid, compid, msgid
CRC_LEN = 2
SIGNATURE_LEN = 13  # link id (1), timestamp (6), signature (6)
IFLAG_SIGNED = 0x01  # in incompat_flags: a signature follows the CRC


def frame_len(data: bytes | bytearray | memoryview, i: int) -> int:
    """The length of the MAVLink frame (1 or 2) that starts at `data[i]`, from its first
    three bytes, which must be there: header, payload, CRC, and a MAVLink 2 signature when
    its incompat flags say so."""
    if data[i] == MAGIC_V2:
        return HEADER_LEN + data[i + 1] + CRC_LEN + \
            (SIGNATURE_LEN if data[i + 2] & IFLAG_SIGNED else 0)
    return HEADER_LEN_V1 + data[i + 1] + CRC_LEN

_REVERSED_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN_HEAD = struct.Struct("<BQ")


def x25_crc(data: bytes, extra: int | None = None) -> int:
    """MAVLink's CRC-16/MCRF4XX of `data` (then the CRC-extra byte), in C.

    MCRF4XX is CCITT's polynomial bit-reflected with init 0xFFFF; binascii.crc_hqx computes
    the unreflected CCITT CRC, so the bytes go in bit-reversed and the result comes out
    bit-reversed (tests compare it with pymavlink's x25crc)."""
    if extra is not None:
        data = data + bytes((extra,))
    c = binascii.crc_hqx(data.translate(_REVERSED_BITS), 0xFFFF)
    return (_REVERSED_BITS[c & 0xFF] << 8) | _REVERSED_BITS[c >> 8]


class LightMessage(tuple):
    """A decoded frame with the part of pymavlink's message interface the project reads.

    A tuple (source system, source component, frame bytes, payload fields in wire order...),
    so each field is read by a C-level itemgetter."""

    __slots__ = ()
    msgname = ""
    id = -1
    _fieldnames: tuple[str, ...] = ()

    def get_type(self) -> str:
        return self.msgname

    def get_msgId(self) -> int:
        return self.id

    def get_srcSystem(self) -> int:
        return self[0]

    def get_srcComponent(self) -> int:
        return self[1]

    def get_msgbuf(self) -> bytes:
        return self[2]

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={getattr(self, n)!r}" for n in self._fieldnames)
        return f"{self.msgname} {{{body}}}"


_HEAD_ITEMS = 3  # system, component, frame: then the payload fields


class _Layout:
    """Where each declared field of one pymavlink message class sits in its payload."""

    def __init__(self, cls: type) -> None:
        fmt = cls.unpacker.format
        if "s" in fmt or "c" in fmt:
            raise ValueError(f"{cls.msgname} has character fields: not a fixed layout")
        self.cls = cls
        self.msg_id: int = cls.id
        self.crc_extra: int = cls.crc_extra
        self.struct = struct.Struct(fmt)
        self.fieldnames: list[str] = list(cls.fieldnames)
        lengths = list(cls.lengths)  # per wire position
        # declared field i sits at wire position orders[i], at flat offset `tip`
        self.slots: list[tuple[int, int]] = []
        for i in range(len(self.fieldnames)):
            pos = cls.orders[i]
            self.slots.append((sum(lengths[:pos]), lengths[pos]))
        # wire order: for each wire position, which declared field and how long
        by_wire = sorted(range(len(self.fieldnames)), key=lambda i: cls.orders[i])
        self.wire = [(i, self.slots[i][1]) for i in by_wire]
        self.identity = all(i == pos for pos, (i, n) in enumerate(self.wire)) and \
            all(n == 1 for _, n in self.wire)
        ns: dict[str, Any] = {"__slots__": (), "msgname": cls.msgname, "id": cls.id,
                              "_fieldnames": tuple(self.fieldnames)}
        for name, (tip, length) in zip(self.fieldnames, self.slots, strict=True):
            at = _HEAD_ITEMS + tip
            if length == 1:
                ns[name] = property(itemgetter(at))
            else:
                ns[name] = property(lambda self, a=at, b=at + length: list(self[a:b]))
        self.message_type = type(f"Light{cls.__name__}", (LightMessage,), ns)

    def flatten(self, args: Sequence[Any]) -> tuple:
        """Declared-order arguments (arrays as sequences; missing trailing ones zero) ->
        the flat wire-order tuple `struct` packs."""
        if self.identity and len(args) == len(self.wire):
            return tuple(args)
        flat: list[Any] = []
        n_args = len(args)
        for i, length in self.wire:
            if i < n_args:
                v = args[i]
            else:
                v = 0 if length == 1 else [0] * length
            if length == 1:
                flat.append(v)
            else:
                if len(v) != length:
                    raise ValueError(f"{self.cls.msgname}.{self.fieldnames[i]} needs "
                                     f"{length} values, got {len(v)}")
                flat.extend(v)
        return tuple(flat)


_LAYOUTS: dict[int, _Layout] = {}


def layout(cls: type) -> _Layout:
    lay = _LAYOUTS.get(cls.id)
    if lay is None:
        lay = _LAYOUTS[cls.id] = _Layout(cls)
    return lay


class Packer:
    """Frames of one message type from one `MAVLink` object's identity (system, component,
    sequence, signing)."""

    def __init__(self, mav: mavlink2.MAVLink, cls: type) -> None:
        self.mav = mav
        self.layout = layout(cls)
        self._pack = self.layout.struct.pack
        self._id_low = cls.id & 0xFFFF
        self._id_high = cls.id >> 16
        self._extra = bytes((self.layout.crc_extra,))
        lay = self.layout
        names: list[str] = []
        for i, length in lay.wire:
            name = lay.fieldnames[i]
            names += [name] if length == 1 else [f"{name}[{k}]" for k in range(length)]
        self._wire_names = tuple(names)
        self._pad = (0,) * len(names)  # the zeros that fill omitted trailing values

    def frame(self, *args: Any) -> bytes:
        """One frame of the message with these declared-order field values."""
        lay = self.layout
        payload = self._pack(*(args if lay.identity and len(args) == len(lay.wire)
                               else lay.flatten(args)))
        return self.frame_from_payload(payload)

    def frame_wire(self, *flat: Any) -> bytes:
        """`frame` for values already flat and in wire order (pymavlink's
        `ordered_fieldnames`, arrays expanded, trailing extensions optional): the hot path's
        packing without the reordering. `wire_names` lists that order."""
        return self.frame_from_payload(self._pack(*flat, *self._pad[len(flat):]))

    def with_fixed_tail(self, tail: Sequence[Any]) -> Callable[..., bytes]:
        """`frame_wire` for a message whose last values in wire order never change (ODOMETRY's
        covariances and frame ids): the tail is packed once here, and the function returned
        packs only the leading values (a third of the packing cost for ODOMETRY)."""
        codes = _value_codes(self.layout.struct.format)
        n_lead = len(codes) - len(tail)
        if n_lead < 0:
            raise ValueError(f"{self.layout.cls.msgname} has {len(codes)} values, "
                             f"not {len(tail)}")
        head = struct.Struct("<" + "".join(codes[:n_lead]))
        tail_bytes = self._pack(*(0,) * n_lead, *tail)[head.size:]
        pack, finish = head.pack, self.frame_from_payload

        def frame(*lead: Any) -> bytes:
            return finish(pack(*lead) + tail_bytes)
        return frame

    @property
    def wire_names(self) -> tuple[str, ...]:
        """The wire order of the flat values `frame_wire` takes (arrays as name[i])."""
        return self._wire_names

    def require_wire_order(self, names: tuple[str, ...]) -> Packer:
        """Check that `frame_wire`'s first values are `names` (a caller's assumption about
        the layout, checked once at start-up); returns self. ValueError otherwise."""
        if self._wire_names[:len(names)] != tuple(names):
            raise ValueError(f"{self.layout.cls.msgname}: wire order is {self._wire_names}, "
                             f"not {tuple(names)}")
        return self

    def frame_from_payload(self, payload: bytes) -> bytes:
        mav = self.mav
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 trims trailing zeros
        signing = mav.signing
        signed = signing.sign_outgoing
        head = _HEADER.pack(MAGIC_V2, len(payload), IFLAG_SIGNED if signed else 0, 0, mav.seq,
                            mav.srcSystem, mav.srcComponent, self._id_low, self._id_high)
        mav.seq = (mav.seq + 1) & 0xFF
        body = head + payload
        frame = body + _CRC.pack(x25_crc(body[1:] + self._extra))
        if signed:
            frame += _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
            frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
            signing.timestamp += 1
        return frame


def _value_codes(fmt: str) -> list[str]:
    """One struct code per value of a little-endian, character-free format ('<B4f' ->
    ['B', 'f', 'f', 'f', 'f'])."""
    if not fmt.startswith("<"):
        raise ValueError(f"expected a little-endian format, got {fmt!r}")
    return [code for count, code in re.findall(r"(\d*)([a-zA-Z?])", fmt[1:])
            for _ in range(int(count or 1))]


def decode_datagram(data: bytes) -> list[LightMessage] | None:
    """The messages of a datagram made only of well-formed frames of registered types, or
    None (the caller then uses pymavlink's parser for the whole datagram)."""
    out: list[LightMessage] = []
    i, n = 0, len(data)
    if not n:
        return None
    layouts = _LAYOUTS
    while i < n:
        if n - i < HEADER_LEN + CRC_LEN or data[i] != MAGIC_V2:
            return None
        plen = data[i + 1]
        if data[i + 2] & ~IFLAG_SIGNED:
            return None
        end_crc = i + HEADER_LEN + plen
        total = frame_len(data, i)
        if i + total > n:
            return None
        lay = layouts.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
        if lay is None:
            return None
        if x25_crc(data[i + 1:end_crc], lay.crc_extra) != \
                (data[end_crc] | (data[end_crc + 1] << 8)):
            return None
        payload = data[i + HEADER_LEN:end_crc]
        size = lay.struct.size
        if plen < size:
            payload += bytes(size - plen)
        elif plen > size:
            payload = payload[:size]
        out.append(tuple.__new__(lay.message_type, (data[i + 5], data[i + 6], data[i:i + total],
                                                    *lay.struct.unpack(payload))))
        i += total
    return out


#: the lockstep hot path: the bridge's state datagram and the controller's answer
HOT_PATH_TYPES = (
    mavlink2.MAVLink_hil_actuator_controls_message,
    mavlink2.MAVLink_odometry_message,
    mavlink2.MAVLink_hil_state_quaternion_message,
    mavlink2.MAVLink_hil_sensor_message,
    mavlink2.MAVLink_hil_gps_message,
)
for _cls in HOT_PATH_TYPES:
    layout(_cls)
