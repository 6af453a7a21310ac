"""PX4's simulator protocol, the bridge's side: the frames it sends the controller.

Every control tick the controller gets two datagrams (docs/mavlink.md):

- first ODOMETRY: the ground truth in float32 (position and velocity NED in m and m/s,
  the FRD -> NED quaternion w-x-y-z, body rates FRD in rad/s), which the controller uses;
- then HIL_STATE_QUATERNION (the same truth as PX4's simulator protocol rounds it), and
  with PX4's sensors on HIL_SENSOR every tick and HIL_GPS at 10 Hz (their field, GPS time
  and noise: sitl/sensors.py).

With PX4 itself in the controller's place (`send_odometry` false) there is no ODOMETRY:
PX4's simulator module would take it as a vision estimate.

From the controller comes HIL_ACTUATOR_CONTROLS: motors in controls[0..3] in [0, 1],
mode bit 128 = armed (`ControlSample`, `control_sample`).

The frames are packed flat in wire order (fosmc_link.protocol.wire), from the floats of
`JsbsimQuad.truth` (13) and `JsbsimQuad.state_values` (30), never from records.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from sitl.sensors import SensorModel
from sitl.state import STATE_VALUES
from sitl.status import ground_track

ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED  # 128
# where the fields the bridge reads sit in JsbsimQuad.state_values' floats
_POSITION, _VELOCITY = STATE_VALUES["position_ned_m"], STATE_VALUES["velocity_ned_m_s"]
_QUATERNION, _ALTITUDE = STATE_VALUES["quaternion_wxyz"], STATE_VALUES["altitude_m"]
_RATES, _FORCE = STATE_VALUES["body_rate_frd_rad_s"], STATE_VALUES["specific_force_frd_m_s2"]
GPS_PERIOD_S = 0.1  # HIL_GPS period, in simulation time
#: HIL_SENSOR.fields_updated: what the frame holds, as PX4's SensorSource reads the bits:
#: accel 0-2, gyro 3-5, mag 6-8, baro 9 (abs_pressure), 11 (pressure_alt), 12 (temperature);
#: never bit 10 (diff_pressure): there is no airspeed sensor
HIL_SENSOR_FIELDS = 0b1_1011_1111_1111
HIL_STATE_QUATERNION_ID = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION  # 115
#: ODOMETRY after its 13 values: covariances unknown (NaN first), pose and velocity both
#: in MAV_FRAME_LOCAL_NED, reset counter 0, estimator unknown, quality 100 (ground truth)
ODOMETRY_TAIL = ((math.nan, *(0.0,) * 20) * 2
                 + (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, 0,
                    mavlink2.MAV_ESTIMATOR_TYPE_UNKNOWN, 100))


def _int16(x: float) -> int:
    i = round(x)  # conditionals: a quarter of max(min()) in CPython
    return -32767 if i < -32767 else 32767 if i > 32767 else i


def truth_of(v: tuple[float, ...]) -> tuple[float, ...]:
    """`JsbsimQuad.truth`'s 13 floats (ODOMETRY's order: position, quaternion, velocity,
    body rates) out of `JsbsimQuad.state_values`' 30."""
    return (*v[_POSITION], *v[_QUATERNION], *v[_VELOCITY], *v[_RATES])


class ControlSample(NamedTuple):
    """The controller's last accepted command (a NamedTuple: immutable, cheap to build)."""

    time_usec: int
    motor_cmd: tuple[float, float, float, float]  # checked: finite, in [0, 1]
    armed: bool


def streams_hil_state(m: Any) -> bool:
    """A COMMAND_LONG asking for HIL_STATE_QUATERNION at some interval (PX4's simulator
    module asks for it at start): the bridge sends it every tick anyway."""
    return m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL \
        and round(m.param1) == HIL_STATE_QUATERNION_ID


def control_sample(m: Any) -> ControlSample | None:
    """The command of a HIL_ACTUATOR_CONTROLS `m`, or None when a motor value is NaN, inf
    or outside [0, 1] (the bridge counts it as rejected)."""
    c0, c1, c2, c3 = values = tuple(map(float, m.controls[:4]))
    # NaN fails both comparisons, so it is rejected with everything out of [0, 1]
    if not (0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and 0.0 <= c2 <= 1.0 and 0.0 <= c3 <= 1.0):
        return None
    return ControlSample(int(m.time_usec), values, bool(m.mode & ARMED))


class HilFrames:
    """Packs the bridge's frames to the controller; it keeps the HIL_GPS schedule."""

    def __init__(self, packer: Any, px4_sensors: bool, sensors: SensorModel,
                 odometry: bool = True) -> None:
        """`packer` is `MavlinkEndpoint.packer` of the controller's socket; `px4_sensors`
        adds HIL_SENSOR and HIL_GPS to the second datagram, with the field, GPS clock and
        noise of `sensors`; `odometry` False sends no state datagram (PX4 would take
        ODOMETRY from its simulator as a vision estimate)."""
        self.px4_sensors = px4_sensors
        self.sensors = sensors
        self.odometry = odometry
        self._next_gps = 0.0
        # the state frames are packed flat in wire order (Packer.frame_wire), checked here
        self._packers = {
            "odometry": packer(mavlink2.MAVLink_odometry_message).require_wire_order(
                ("time_usec", "x", "y", "z", *(f"q[{i}]" for i in range(4)), "vx", "vy", "vz",
                 "rollspeed", "pitchspeed", "yawspeed",
                 *(f"pose_covariance[{i}]" for i in range(21)),
                 *(f"velocity_covariance[{i}]" for i in range(21)),
                 "frame_id", "child_frame_id", "reset_counter", "estimator_type", "quality")),
            "hil_state": packer(mavlink2.MAVLink_hil_state_quaternion_message).require_wire_order(
                ("time_usec", *(f"attitude_quaternion[{i}]" for i in range(4)), "rollspeed",
                 "pitchspeed", "yawspeed", "lat", "lon", "alt", "vx", "vy", "vz",
                 "ind_airspeed", "true_airspeed", "xacc", "yacc", "zacc")),
            "sensor": packer(mavlink2.MAVLink_hil_sensor_message).require_wire_order(
                ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag",
                 "zmag", "abs_pressure", "diff_pressure", "pressure_alt", "temperature",
                 "fields_updated")),
            "gps": packer(mavlink2.MAVLink_hil_gps_message),
        }
        self._odometry = self._packers["odometry"].with_fixed_tail(ODOMETRY_TAIL)

    def state_frame(self, time_usec: int, truth: tuple[float, ...]) -> bytes:
        """The state datagram: one ODOMETRY carrying `truth` (`JsbsimQuad.truth`'s 13 floats,
        which are ODOMETRY's wire order) in float32, packed by fosmc_link.protocol.wire."""
        return self._odometry(time_usec, *truth)

    def ground_truth_frames(self, v: tuple[float, ...]) -> list[bytes]:
        """The second datagram, from `JsbsimQuad.state_values`' 30 floats: HIL_STATE_QUATERNION
        every tick; HIL_SENSOR every tick and HIL_GPS at 10 Hz when PX4's sensors are on
        (`px4_sensors`)."""
        (t_s, _, _, _, vn, ve, vd, _, _, _, q0, q1, q2, q3, p, q, r, f0, f1, f2, _, _, _, _,
         lat_deg, lon_deg, alt, ax, ay, az) = v
        time_usec = round(t_s * 1e6)
        vel_cm = [_int16(c * 100.0) for c in (vn, ve, vd)]
        acc_mg = [_int16(c / 9.80665 * 1000.0) for c in (f0, f1, f2)]
        air_cm = min(65535, round(math.sqrt(ax * ax + ay * ay + az * az) * 100))
        lat, lon = round(lat_deg * 1e7), round(lon_deg * 1e7)
        alt_mm = round(alt * 1000)
        msgs = [self._packers["hil_state"].frame_wire(time_usec, q0, q1, q2, q3, p, q, r, lat,
                                                      lon, alt_mm, *vel_cm, air_cm, air_cm,
                                                      *acc_mg)]
        if self.px4_sensors:
            msgs.append(self._hil_sensor(v, time_usec))
            if t_s + 1e-9 >= self._next_gps:
                self._next_gps += GPS_PERIOD_S
                msgs.append(self._hil_gps(v, time_usec, lat, lon, alt_mm))
        return msgs

    def _hil_sensor(self, v: tuple[float, ...], time_usec: int) -> bytes:
        w, x, y, z = v[_QUATERNION]
        bn, be, bd = self.sensors.field_ned_gauss
        # the Earth's field rotated from NED into FRD (transpose of body-to-NED)
        mag_x = (1 - 2 * (y * y + z * z)) * bn + 2 * (x * y + w * z) * be + 2 * (x * z - w * y) * bd
        mag_y = 2 * (x * y - w * z) * bn + (1 - 2 * (x * x + z * z)) * be + 2 * (y * z + w * x) * bd
        mag_z = 2 * (x * z + w * y) * bn + 2 * (y * z - w * x) * be + (1 - 2 * (x * x + y * y)) * bd
        alt = v[_ALTITUDE]
        temp_k = 288.15 - 0.0065 * alt
        pressure_hpa = 1013.25 * (temp_k / 288.15) ** 5.2558
        g0, g1, g2 = v[_RATES]
        f0, f1, f2 = v[_FORCE]
        if self.sensors.rng is not None:
            n = self.sensors.imu_noise()
            f0, f1, f2, g0, g1, g2 = f0 + n[0], f1 + n[1], f2 + n[2], g0 + n[3], g1 + n[4], \
                g2 + n[5]
            mag_x, mag_y, mag_z = mag_x + n[6], mag_y + n[7], mag_z + n[8]
            pressure_hpa += n[9]  # and the altitude it reads, by the same ISA
            alt = 288.15 / 0.0065 * (1 - (pressure_hpa / 1013.25) ** (1 / 5.2558))
        return self._packers["sensor"].frame_wire(
            time_usec, f0, f1, f2, g0, g1, g2, mag_x, mag_y, mag_z,
            pressure_hpa, 0.0, alt, temp_k - 273.15, HIL_SENSOR_FIELDS)

    def _hil_gps(self, v: tuple[float, ...], time_usec: int, lat: int, lon: int,
                 alt_mm: int) -> bytes:
        vel = v[_VELOCITY]
        if self.sensors.rng is not None:
            n = self.sensors.gps_noise()
            lat += round(n[0] * 1e7)
            lon += round(n[1] * 1e7)
            alt_mm += round(n[2] * 1000)
            vel = (vel[0] + n[3], vel[1] + n[4], vel[2] + n[5])
        ground_cm_s, cog = ground_track(vel[0], vel[1])
        vn, ve, vd = (max(-32767, min(32767, round(c * 100))) for c in vel)
        return self._packers["gps"].frame(self.sensors.gps_time_usec(time_usec), 3, lat, lon,
                                          alt_mm, 50, 80, ground_cm_s, vn, ve, vd, cog, 12)
