"""The telemetry the bridge streams to ground stations, as PX4 streams it: each message
encoded from the vehicle's state, at a period in simulation time that a ground station
may change (MAV_CMD_SET_MESSAGE_INTERVAL) or ask one of (MAV_CMD_REQUEST_MESSAGE), and
the messages sent only when asked (AUTOPILOT_VERSION, PROTOCOL_VERSION,
FLIGHT_INFORMATION).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl.state import plant_state_from_values
from sitl.status import centidegrees, gps_raw_int, heartbeat

GCS_PERIODS_S = {  # ground-station message periods by default, in simulation time
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 0.02, "ATTITUDE_QUATERNION": 0.02,
    "LOCAL_POSITION_NED": 1 / 30,
    "GLOBAL_POSITION_INT": 0.1, "ACTUATOR_OUTPUT_STATUS": 0.1, "GPS_RAW_INT": 0.1,
    "EXTENDED_SYS_STATE": 1.0, "HOME_POSITION": 2.0,
}
#: MAVLink message id -> name, of what a ground station may ask for
MESSAGE_IDS = {getattr(mavlink2, f"MAVLINK_MSG_ID_{k}"): k for k in GCS_PERIODS_S} | {
    mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION",
    300: "PROTOCOL_VERSION",
    mavlink2.MAVLINK_MSG_ID_FLIGHT_INFORMATION: "FLIGHT_INFORMATION",
}
#: what AUTOPILOT_VERSION says the bridge speaks (PX4 says the same of these)
CAPABILITIES = (mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
#: SYS_STATUS sensors: gyro, accelerometer, magnetometer, barometer and GPS (simulated for
#: PX4's sensor messages), the AHRS and the pre-arm check, present, enabled and healthy;
#: the control loops and motor outputs enabled while armed, the motors healthy while no
#: fault is active on them
SENSORS = (mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
           | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink2.MAV_SYS_STATUS_SENSOR_GPS | mavlink2.MAV_SYS_STATUS_AHRS
           | mavlink2.MAV_SYS_STATUS_PREARM_CHECK)
CONTROLS = (mavlink2.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mavlink2.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mavlink2.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
MOTORS = mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
ON_GROUND_GAP_M = 0.02  # feet at most this far above the terrain (or pressed in): landed


def _software_version() -> int:
    """fosmc-link's version as AUTOPILOT_VERSION carries one: major, minor, patch, type."""
    try:
        parts = [int(p) for p in version("fosmc-link").split(".")[:3] if p.isdigit()]
    except PackageNotFoundError:
        parts = []
    major, minor, patch = (parts + [0, 0, 0])[:3]
    return (major << 24) | (minor << 16) | (patch << 8) | mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL


class ProtocolVersion(mavlink2.MAVLink_message):
    """PROTOCOL_VERSION (300), which pymavlink's dialects lack: MAVLink 2 (version 200,
    versions 100 to 200), no spec or library hashes."""

    id = 300
    msgname = "PROTOCOL_VERSION"
    crc_extra = 217  # of its fields (uint16 version, min_version, max_version, 2 x uint8[8])

    def __init__(self) -> None:
        super().__init__(self.id, self.msgname)
        self._fieldnames = ["version", "min_version", "max_version", "spec_version_hash",
                            "library_version_hash"]
        self.version, self.min_version, self.max_version = 200, 100, 200

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = (self.version.to_bytes(2, "little") + self.min_version.to_bytes(2, "little")
                   + self.max_version.to_bytes(2, "little") + bytes(16))
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


class Telemetry:
    """What the bridge streams, when each is due, and each message from a state `v`
    (JsbsimQuad.state_values' floats) with the motors after faults and whether they run."""

    def __init__(self, mav: Any, vehicle: Any) -> None:
        self.mav = mav
        self.vehicle = vehicle
        #: message -> its period in simulation time, None while stopped
        self.periods_s: dict[str, float | None] = dict(GCS_PERIODS_S)
        self._next = dict.fromkeys(GCS_PERIODS_S, 0.0)
        self._values: tuple[float, ...] | None = None  # the state values last built ...
        self._state: Any = None  # ... into this PlantState: once per tick, for every message

    def state(self, v: tuple[float, ...]) -> Any:
        """The PlantState of the state values `v`, built once for all of a tick's messages."""
        if v is not self._values:
            self._values, self._state = v, plant_state_from_values(v)
        return self._state

    def due(self, t: float) -> list[str]:
        """The messages due at `t`, each then scheduled a period on."""
        due = []
        for k, nxt in self._next.items():
            period = self.periods_s[k]
            if period is not None and t + 1e-9 >= nxt:
                self._next[k] = nxt + period
                due.append(k)
        return due

    def send_now(self, k: str) -> None:
        """Send `k` with the next telemetry, whatever its period says."""
        self._next[k] = 0.0

    def set_interval(self, k: str, interval_us: float, t: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL of streamed message `k`: every `interval_us` of
        simulation time from the next telemetry on, stopped for a negative interval (-1),
        back to the default for 0."""
        if interval_us < 0:
            self.periods_s[k] = None
            return
        self.periods_s[k] = GCS_PERIODS_S[k] if interval_us == 0 else interval_us * 1e-6
        self._next[k] = t

    def interval_us(self, k: str) -> int:
        """MESSAGE_INTERVAL's interval of streamed message `k`: -1 while stopped."""
        period = self.periods_s[k]
        return -1 if period is None else round(period * 1e6)

    def encode(self, k: str, v: tuple[float, ...], motors_out: Sequence[float],
               armed: bool) -> Any:
        """Message `k` of the state `v`."""
        mav, t = self.mav, v[0]
        if k == "GPS_RAW_INT":
            return gps_raw_int(mav, v)
        if k == "SYS_STATUS":
            return self.sys_status(t, armed)
        if k == "EXTENDED_SYS_STATE":
            return mav.extended_sys_state_encode(mavlink2.MAV_VTOL_STATE_UNDEFINED,
                                                 self.landed_state(v))
        if k == "HOME_POSITION":
            home = self.vehicle.plant.home
            return mav.home_position_encode(
                round(home.latitude_deg * 1e7), round(home.longitude_deg * 1e7),
                round(home.altitude_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                0.0, 0.0, 0.0, round(t * 1e6))
        if k == "AUTOPILOT_VERSION":
            sw = _software_version()
            return mav.autopilot_version_encode(CAPABILITIES, sw, sw, 0, 0, [0] * 8, [0] * 8,
                                                [0] * 8, 0, 0, 0)
        if k == "PROTOCOL_VERSION":
            return ProtocolVersion()
        if k == "FLIGHT_INFORMATION":
            return mav.flight_information_encode(round(t * 1000), 0, 0, 0)
        return encode(mav, k, t, self.state(v), motors_out, armed)

    def sys_status(self, t: float, armed: bool) -> Any:
        """SYS_STATUS: the sensors healthy, the controls enabled while armed, the motors
        unhealthy while a fault is active on one."""
        faults = self.vehicle.faults.faults
        motor_fault = any(f.target.startswith("motor") and f.active(t) for f in faults)
        present = SENSORS | CONTROLS | MOTORS
        enabled = SENSORS | ((CONTROLS | MOTORS) if armed else 0)
        health = present & ~(MOTORS if motor_fault else 0)
        return self.mav.sys_status_encode(present, enabled, health, 0, 12000, -1, -1,
                                          0, 0, 0, 0, 0, 0)

    def landed_state(self, v: tuple[float, ...]) -> int:
        """MAV_LANDED_STATE: on the ground while the feet touch the terrain, else in air."""
        plant = self.vehicle.plant
        s = self.state(v)
        gap_m = plant.terrain_below_home_m - s.position_ned_m[2] - plant.params.contact_below_cg_m
        return mavlink2.MAV_LANDED_STATE_ON_GROUND if gap_m <= ON_GROUND_GAP_M \
            else mavlink2.MAV_LANDED_STATE_IN_AIR


def encode(mav: Any, k: str, t: float, s: Any, motors_out: Sequence[float],
           armed: bool) -> Any:
    """Telemetry message `k` at `t` (s) of the PlantState `s`, with the motors after faults
    and whether they run."""
    t_ms = round(t * 1000)
    if k == "HEARTBEAT":
        return heartbeat(mav, armed)
    if k == "ATTITUDE":
        return mav.attitude_encode(t_ms, *s.euler_frd_rad, *s.body_rate_frd_rad_s)
    if k == "ATTITUDE_QUATERNION":
        return mav.attitude_quaternion_encode(t_ms, *s.quaternion_wxyz, *s.body_rate_frd_rad_s)
    if k == "LOCAL_POSITION_NED":
        return mav.local_position_ned_encode(t_ms, *s.position_ned_m, *s.velocity_ned_m_s)
    if k == "GLOBAL_POSITION_INT":
        hdg = centidegrees(math.degrees(s.euler_frd_rad[2]))  # 0..35999
        return mav.global_position_int_encode(
            t_ms, round(s.latitude_deg * 1e7), round(s.longitude_deg * 1e7),
            round(s.altitude_m * 1000), round(-s.position_ned_m[2] * 1000),
            *(max(-32767, min(32767, round(c * 100))) for c in s.velocity_ned_m_s), hdg)
    # ACTUATOR_OUTPUT_STATUS
    out = [float(x) for x in motors_out] + [0.0] * 28
    return mav.actuator_output_status_encode(round(t * 1e6), 0b1111, out)
