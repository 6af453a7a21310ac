"""The ground-station microservices as QGroundControl and MAVSDK use them, over real UDP
to a bridge process: QGroundControl's connection sequence (HEARTBEAT, AUTOPILOT_VERSION by
REQUEST_MESSAGE and by the older command, PROTOCOL_VERSION, the parameters, the mission of
every type, HOME_POSITION, SET_MESSAGE_INTERVAL, TIMESYNC, PING, COMMAND_INT), each request
answered with its message or ACK; integer parameters in PX4's bytewise encoding;
PARAM_ERROR for a name the bridge lacks; arming and modes answered truthfully; targets
checked. The bridge waits for its controller meanwhile (no flight): it answers all the same.
"""

import struct

import pytest
from mavlink_helpers import GroundStation, Processes
from pymavlink.dialects.v20 import common as mavlink2

WAIT_S = 20.0  # generous: other test processes share the two cores
ACCEPTED, DENIED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED


@pytest.fixture
def link(tmp_path):
    procs = Processes(tmp_path, {"mode": "lockstep", "duration_s": 5.0}, None,
                      peer_timeout_s=120.0)
    gs = GroundStation(procs.gcs_target, procs.gcs_port)
    gs.send(gs.ep.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                       0, 0, 0))
    try:
        yield gs
    finally:
        gs.ep.close()
        procs.close()


def command_long(gs, cmd, *params, target=(1, 1)):
    p = (list(params) + [0.0] * 7)[:7]
    gs.send(gs.ep.mav.command_long_encode(*target, cmd, 0, *p))


def ack_of(gs, cmd):
    return gs.wait_for("COMMAND_ACK", WAIT_S, lambda m: m.command == cmd).result


def collect(gs, kind, pred, n):
    """Messages `kind` that match `pred`, once `n` arrived (several share a datagram)."""
    for _ in range(round(WAIT_S / 0.1)):
        got = [m for _, m in gs.seen.get(kind, []) if pred(m)]
        if len(got) >= n:
            return got
        gs.pump(0.1)
    raise AssertionError(f"{len(got)} of {n} {kind} within {WAIT_S} s")


def int32(pv) -> int:
    """An INT32 PARAM_VALUE's value, decoded from the float's bytes as PX4 encodes it."""
    return struct.unpack("<i", struct.pack("<f", pv.param_value))[0]


def test_qgroundcontrols_connection_sequence_is_answered(link):
    gs = link
    hb = gs.wait_for("HEARTBEAT", WAIT_S, lambda m: m.get_srcComponent() == 1)
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4 and hb.type == mavlink2.MAV_TYPE_QUADROTOR
    assert hb.custom_mode >> 16 == 6  # PX4's OFFBOARD main mode

    command_long(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = gs.wait_for("AUTOPILOT_VERSION", WAIT_S)
    assert ack_of(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE) == ACCEPTED
    for cap in ("MAVLINK2", "PARAM_FLOAT", "COMMAND_INT", "MISSION_INT", "PARAM_ENCODE_BYTEWISE"):
        assert av.capabilities & getattr(mavlink2, f"MAV_PROTOCOL_CAPABILITY_{cap}"), cap
    command_long(gs, mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, target=(1, 0))
    gs.wait_for("AUTOPILOT_VERSION", WAIT_S)
    assert ack_of(gs, mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) == ACCEPTED

    # PROTOCOL_VERSION (300) is not in pymavlink's dialects: it arrives as an unknown message
    command_long(gs, mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)
    pv = gs.wait_for("UNKNOWN_300", WAIT_S)
    frame = bytes(pv.get_msgbuf())
    assert frame[7:10] == bytes([44, 1, 0])  # message id 300
    payload = frame[10:10 + frame[1]].ljust(22, b"\0")  # MAVLink 2 drops trailing zeros
    assert struct.unpack_from("<3H", payload) == (200, 100, 200)
    assert ack_of(gs, mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION) == ACCEPTED

    gs.send(gs.ep.mav.param_request_list_encode(1, 0))
    first = collect(gs, "PARAM_VALUE", lambda m: True, 1)[0]
    values = collect(gs, "PARAM_VALUE", lambda m: True, first.param_count)
    assert {v.param_index for v in values} == set(range(first.param_count))
    by_name = {v.param_id: v for v in values}
    assert by_name["SYS_FAILURE_EN"].param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert int32(by_name["SYS_FAILURE_EN"]) == 0
    assert by_name["FLT_INJ_RHO"].param_type == mavlink2.MAV_PARAM_TYPE_REAL32
    assert by_name["FLT_INJ_RHO"].param_value == pytest.approx(0.5)
    for name in ("CAL_ACC0_ID", "CAL_GYRO0_ID", "CAL_MAG0_ID"):  # read by MAVSDK of any PX4
        assert by_name[name].param_type == mavlink2.MAV_PARAM_TYPE_INT32
        assert int32(by_name[name]) != 0, name  # calibrated
    assert int32(by_name["SYS_HITL"]) == 0

    for mission_type in (mavlink2.MAV_MISSION_TYPE_MISSION, mavlink2.MAV_MISSION_TYPE_FENCE,
                         mavlink2.MAV_MISSION_TYPE_RALLY):
        gs.send(gs.ep.mav.mission_request_list_encode(1, 1, mission_type))
        mc = gs.wait_for("MISSION_COUNT", WAIT_S, lambda m, t=mission_type: m.mission_type == t)
        assert mc.count == 0 and (mc.target_system, mc.target_component) == (255, 190)

    command_long(gs, mavlink2.MAV_CMD_GET_HOME_POSITION)
    home = gs.wait_for("HOME_POSITION", WAIT_S)
    assert (home.latitude, home.longitude) == (473977420, 85455940)
    assert ack_of(gs, mavlink2.MAV_CMD_GET_HOME_POSITION) == ACCEPTED

    command_long(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_ATTITUDE, 1e5)
    assert ack_of(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL) == ACCEPTED
    command_long(gs, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_ATTITUDE)
    assert gs.wait_for("MESSAGE_INTERVAL", WAIT_S).interval_us == 100000
    assert ack_of(gs, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL) == ACCEPTED
    command_long(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_HEARTBEAT, 1e5)
    assert ack_of(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL) == DENIED
    command_long(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_VFR_HUD, 1e5)
    assert ack_of(gs, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL) == mavlink2.MAV_RESULT_UNSUPPORTED

    gs.send(gs.ep.mav.timesync_encode(0, 123456789))
    ts = gs.wait_for("TIMESYNC", WAIT_S, lambda m: m.ts1 == 123456789)
    assert ts.tc1 >= 0
    gs.send(gs.ep.mav.ping_encode(42, 7, 0, 0))
    ping = gs.wait_for("PING", WAIT_S, lambda m: m.seq == 7)
    assert (ping.time_usec, ping.target_system, ping.target_component) == (42, 255, 190)

    gs.send(gs.ep.mav.command_int_encode(1, 1, 0, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 0,
                                         mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                         0, 0, 0, 0, 0, 0))
    ess = gs.wait_for("EXTENDED_SYS_STATE", WAIT_S)
    assert ess.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND  # resting at home
    assert ack_of(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE) == ACCEPTED
    gs.send(gs.ep.mav.command_int_encode(1, 1, 0, 22, 0, 0, 0, 0, 0, 0, 0, 0, 10))
    assert ack_of(gs, 22) == mavlink2.MAV_RESULT_UNSUPPORTED  # NAV_TAKEOFF: not ours

    command_long(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_SYS_STATUS)
    status = gs.wait_for("SYS_STATUS", WAIT_S)
    sensors = (mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink2.MAV_SYS_STATUS_SENSOR_GPS)
    for field in ("present", "enabled", "health"):
        assert getattr(status, f"onboard_control_sensors_{field}") & sensors == sensors, field


def test_integer_parameters_unknown_names_and_targets(link):
    gs = link
    gs.wait_for("HEARTBEAT", WAIT_S)
    one = struct.unpack("<f", struct.pack("<i", 1))[0]  # 1, bytewise, as MAVSDK sends it
    gs.send(gs.ep.mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", one,
                                       mavlink2.MAV_PARAM_TYPE_INT32))
    pv = gs.wait_for("PARAM_VALUE", WAIT_S, lambda m: m.param_id == "SYS_FAILURE_EN")
    assert pv.param_type == mavlink2.MAV_PARAM_TYPE_INT32 and int32(pv) == 1
    command_long(gs, 420, 101, 5, 1)  # SLOW on motor 1: the gate is open
    assert ack_of(gs, 420) == ACCEPTED

    gs.send(gs.ep.mav.param_request_read_encode(1, 1, b"CAL_GYRO1_ID", -1))
    err = gs.wait_for("PARAM_ERROR", WAIT_S)
    assert err.param_id == "CAL_GYRO1_ID" and err.error == mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    gs.send(gs.ep.mav.param_set_encode(1, 1, b"SYS_HITL", one, mavlink2.MAV_PARAM_TYPE_INT32))
    pv = gs.wait_for("PARAM_VALUE", WAIT_S, lambda m: m.param_id == "SYS_HITL")
    assert int32(pv) == 0  # read-only: the value held
    gs.send(gs.ep.mav.param_request_read_encode(1, 1, b"", 9999))
    err = gs.wait_for("PARAM_ERROR", WAIT_S)
    assert err.param_index == 9999 and err.error == mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    gs.send(gs.ep.mav.param_request_read_encode(1, 1, b"", 0))  # by index
    assert gs.wait_for("PARAM_VALUE", WAIT_S).param_id == "SYS_FAILURE_EN"  # index 0

    command_long(gs, 420, 101, 0, 1, target=(1, 100))  # for a camera of this system
    assert ack_of(gs, 420) == mavlink2.MAV_RESULT_FAILED  # as PX4 answers it
    command_long(gs, 420, 101, 0, 1, target=(2, 1))  # another system: not answered
    gs.send(gs.ep.mav.param_request_read_encode(1, 100, b"SYS_FAILURE_EN", -1))  # nor this
    command_long(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE, 9999)  # no such message
    assert ack_of(gs, mavlink2.MAV_CMD_REQUEST_MESSAGE) == DENIED  # the two before: handled
    assert len([m for _, m in gs.seen["COMMAND_ACK"] if m.command == 420]) == 2
    assert len([m for _, m in gs.seen["PARAM_VALUE"] if m.param_id == "SYS_FAILURE_EN"]) == 2


def test_arming_and_modes_are_the_controllers(link):
    gs = link
    gs.wait_for("HEARTBEAT", WAIT_S)
    command_long(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack_of(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM) == DENIED
    (text,) = [m.text for m in collect(gs, "STATUSTEXT", lambda m: True, 1)]
    assert "controller" in text, text
    command_long(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # disarmed already
    assert ack_of(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM) == ACCEPTED
    custom = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    command_long(gs, mavlink2.MAV_CMD_DO_SET_MODE, custom, 6)  # OFFBOARD
    assert ack_of(gs, mavlink2.MAV_CMD_DO_SET_MODE) == ACCEPTED
    gs.send(gs.ep.mav.set_mode_encode(1, custom, 4 << 16))  # AUTO: not this vehicle's
    assert ack_of(gs, mavlink2.MAV_CMD_DO_SET_MODE) == DENIED
    command_long(gs, mavlink2.MAV_CMD_DO_SET_MODE, custom, 4)  # the command says it the same
    assert ack_of(gs, mavlink2.MAV_CMD_DO_SET_MODE) == DENIED
    gs.send(gs.ep.mav.set_mode_encode(2, custom, 4 << 16))  # another system's: not answered
    command_long(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack_of(gs, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM) == ACCEPTED  # the one before: out
    texts = [m.text for m in collect(gs, "STATUSTEXT", lambda m: "OFFBOARD" in m.text, 2)]
    assert texts == ["mode: only OFFBOARD: the controller flies",
                     "cmd 176: only OFFBOARD: the controller flies"]
    assert [m.result for _, m in gs.seen["COMMAND_ACK"]
            if m.command == mavlink2.MAV_CMD_DO_SET_MODE] == [ACCEPTED, DENIED, DENIED]
