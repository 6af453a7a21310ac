"""protocol.wire against pymavlink: the same bytes out, the same fields in, the same CRC."""

import os
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol import wire
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint

KEY = bytes(range(32))
INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
              "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}


def random_value(rng: random.Random, ctype: str, zero_chance: float):
    if rng.random() < zero_chance:  # zeros at the end exercise MAVLink 2's payload trimming
        return 0.0 if ctype in ("float", "double") else 0
    if ctype == "float":
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0]
    if ctype == "double":
        return rng.uniform(-1e9, 1e9)
    lo, hi = INT_RANGES[ctype]
    return rng.randint(lo, hi)


def random_fields(cls, rng: random.Random, zero_chance: float = 0.3) -> list:
    out = []
    # pymavlink lists array lengths in wire order (ordered_fieldnames), types in declared order
    length = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for name, ctype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = length[name]
        if n:
            out.append([random_value(rng, ctype, zero_chance) for _ in range(n)])
        else:
            out.append(random_value(rng, ctype, zero_chance))
    return out


def wire_flat(cls, fields: list) -> list:
    """Declared-order fields -> pymavlink's wire order (ordered_fieldnames), arrays expanded."""
    by_name = dict(zip(cls.fieldnames, fields, strict=True))
    flat = []
    for name in cls.ordered_fieldnames:
        v = by_name[name]
        flat += v if isinstance(v, list) else [v]
    return flat


def mav(signed: bool, seq: int = 7) -> mavlink2.MAVLink:
    m = mavlink2.MAVLink(None, 1, 191)
    m.seq = seq
    if signed:
        m.signing.secret_key = KEY
        m.signing.link_id = 3
        m.signing.sign_outgoing = True
        m.signing.timestamp = 123_456_789
    return m


def test_crc_is_pymavlinks_x25():
    rng = random.Random(1)
    for n in (0, 1, 2, 9, 33, 64, 255, 280):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert wire.x25_crc(data) == mavlink2.x25crc(data).crc
        assert wire.x25_crc(data, 185) == mavlink2.x25crc(data + bytes((185,))).crc


@pytest.mark.parametrize("signed", [False, True])
@pytest.mark.parametrize("cls", wire.HOT_PATH_TYPES, ids=lambda c: c.msgname)
def test_frames_are_byte_identical_to_pymavlink_and_decode_back(cls, signed):
    rng = random.Random(cls.id)
    ours_mav, ref_mav = mav(signed), mav(signed)
    packer = wire.Packer(ours_mav, cls)
    for trial in range(200):
        fields = random_fields(cls, rng, zero_chance=0.3 if trial % 2 else 1.0)
        ours = packer.frame(*fields)
        ref = cls(*fields).pack(ref_mav)
        ref_mav.seq = (ref_mav.seq + 1) & 0xFF  # pymavlink's MAVLink.send does this
        assert ours == ref, (cls.msgname, fields)
        # pymavlink reads our frame ...
        reader = mav(False)
        if signed:
            reader.signing.secret_key = KEY
        parsed = reader.parse_buffer(ours)
        assert len(parsed) == 1 and parsed[0].get_type() == cls.msgname
        # ... and we read pymavlink's, field by field, as pymavlink does
        light = wire.decode_datagram(ref)
        assert light is not None and len(light) == 1
        msg = light[0]
        assert msg.get_type() == cls.msgname and msg.get_msgbuf() == ref
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
        for name in cls.fieldnames:
            assert getattr(msg, name) == getattr(parsed[0], name), name
    assert ours_mav.seq == ref_mav.seq
    if signed:
        assert ours_mav.signing.timestamp == ref_mav.signing.timestamp


def test_frame_len_is_the_length_of_pymavlinks_frames_of_both_versions():
    from pymavlink.dialects.v10 import common as mavlink1
    rng = random.Random(5)
    v1 = mavlink1.MAVLink(None, 1, 1)
    frames = [mavlink1.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(v1),
              mavlink1.MAVLink_statustext_message(4, b"x" * 50).pack(v1)]
    for signed in (False, True):
        m = mav(signed)
        for cls in wire.HOT_PATH_TYPES:
            frames += [cls(*random_fields(cls, rng, zero_chance)).pack(m)
                       for zero_chance in (0.0, 1.0)]  # whole payloads and trimmed ones
    assert {f[0] for f in frames} == {wire.MAGIC_V1, wire.MAGIC_V2}
    stream = b"".join(frames)
    i = 0
    for f in frames:
        assert wire.frame_len(stream, i) == len(f)
        i += len(f)


def test_trailing_fields_default_to_zero_like_pymavlinks_extensions():
    m1, m2 = mav(False), mav(False)
    ours = wire.Packer(m1, mavlink2.MAVLink_attitude_quaternion_message).frame(
        5, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)
    ref = mavlink2.MAVLink_attitude_quaternion_message(
        5, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3).pack(m2)
    assert ours == ref
    with pytest.raises(ValueError, match="controls needs 16 values"):
        wire.Packer(m1, mavlink2.MAVLink_hil_actuator_controls_message).frame(1, [0.5] * 4, 0, 0)


def test_several_frames_in_one_datagram():
    m = mav(False)
    pos = wire.Packer(m, mavlink2.MAVLink_local_position_ned_message)
    att = wire.Packer(m, mavlink2.MAVLink_attitude_quaternion_message)
    data = pos.frame(10, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0) + att.frame(10, 1.0, 0.0, 0.0, 0.0,
                                                                   0.0, 0.0, 0.25)
    msgs = wire.decode_datagram(data)
    assert [x.get_type() for x in msgs] == ["LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"]
    assert (msgs[0].x, msgs[0].y, msgs[0].z) == (1.0, 2.0, -3.0)
    assert msgs[1].yawspeed == 0.25 and msgs[1].repr_offset_q == [0.0] * 4


def test_anything_unusual_is_left_to_pymavlink():
    m = mav(False)
    good = wire.Packer(m, mavlink2.MAVLink_local_position_ned_message).frame(
        10, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    heartbeat = m.heartbeat_encode(18, 8, 0, 0, 4).pack(m)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    odd_flags = bytearray(good)
    odd_flags[2] = 0x02
    for data in (b"", good[:-1], bytes(bad_crc), bytes(odd_flags), heartbeat, good + heartbeat,
                 b"\x00" + good, os.urandom(40), good + good[:5]):
        assert wire.decode_datagram(data) is None
    assert len(wire.decode_datagram(good + good)) == 2


def test_endpoint_falls_back_to_pymavlink_and_counts_as_before():
    ep = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    try:
        good = ep.packer(mavlink2.MAVLink_local_position_ned_message).frame(
            10, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
        heartbeat = ep.pack(ep.mav.heartbeat_encode(18, 8, 0, 0, 4))
        fast = ep.parse(good)
        assert isinstance(fast[0], wire.LightMessage)
        slow = ep.parse(good + heartbeat)  # a type outside the hot path: pymavlink parses all
        assert [x.get_type() for x in slow] == ["LOCAL_POSITION_NED", "HEARTBEAT"]
        assert not isinstance(slow[0], wire.LightMessage) and slow[0].x == fast[0].x
        bad = bytearray(good)
        bad[12] ^= 0x01
        assert ep.parse(bytes(bad)) == []
        assert ep.counters.bad_data == 1 and ep.counters.messages_received == 3
        assert ep.mav.seq == 2  # every frame the endpoint packs takes a sequence number
    finally:
        ep.close()


def test_character_fields_are_refused():
    with pytest.raises(ValueError, match="character fields"):
        wire.layout(mavlink2.MAVLink_statustext_message)


@pytest.mark.parametrize("cls", wire.HOT_PATH_TYPES, ids=lambda c: c.msgname)
def test_frame_wire_takes_pymavlinks_wire_order_flat(cls):
    rng = random.Random(cls.id + 1)
    ours_mav, ref_mav = mav(False), mav(False)
    packer = wire.Packer(ours_mav, cls)
    for _ in range(50):
        fields = random_fields(cls, rng)
        flat = wire_flat(cls, fields)
        ref = cls(*fields).pack(ref_mav)
        ref_mav.seq = (ref_mav.seq + 1) & 0xFF
        assert packer.frame_wire(*flat) == ref


def test_wire_order_assumptions_are_checked():
    packer = wire.Packer(mav(False), mavlink2.MAVLink_hil_actuator_controls_message)
    assert packer.require_wire_order(("time_usec", "flags", "controls[0]")) is packer
    with pytest.raises(ValueError, match="wire order is"):
        packer.require_wire_order(("time_usec", "controls[0]"))
    # omitted trailing values are zeros, as pymavlink's extension defaults
    att = wire.Packer(mav(False), mavlink2.MAVLink_attitude_quaternion_message)
    ref = mavlink2.MAVLink_attitude_quaternion_message(7, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2,
                                                       0.3).pack(mav(False))
    assert att.frame_wire(7, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3) == ref


@pytest.mark.parametrize("cls", wire.HOT_PATH_TYPES, ids=lambda c: c.msgname)
def test_a_fixed_tail_packs_the_same_frames(cls):
    rng = random.Random(cls.id + 2)
    full, short = wire.Packer(mav(False), cls), wire.Packer(mav(False), cls)
    n_values = len(full.wire_names)
    for n_tail in (0, 1, n_values // 2, n_values):
        flat = wire_flat(cls, random_fields(cls, rng))
        tail = flat[n_values - n_tail:]
        frame = short.with_fixed_tail(tail)
        assert frame(*flat[:n_values - n_tail]) == full.frame_wire(*flat)
    with pytest.raises(ValueError, match="values"):
        full.with_fixed_tail([0] * (n_values + 1))
