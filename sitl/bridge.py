"""The SITL bridge: JSBSim behind MAVLink 2 over UDP (console script `fosmc-sitl`).

It speaks PX4's simulator protocol to the offboard controller on one socket and
ground-station telemetry on another (docs/mavlink.md lists every message, port
and rate):

- to the controller, every control tick, in two datagrams: first ODOMETRY (the
  ground truth in float32, which the controller uses), then HIL_STATE_QUATERNION
  (the same truth as PX4's simulator protocol rounds it) and HIL_SENSOR; HIL_GPS at
  10 Hz;
- from the controller: HIL_ACTUATOR_CONTROLS, motors in controls[0..3] in [0, 1],
  mode bit 128 = armed; motors stay at 0 until armed; COMMAND_LONG
  MAV_CMD_DO_FLIGHTTERMINATION (param1 = 1) when it gives the flight up, which ends the
  flight at once (exit code 5) instead of after the peer timeout;
- to ground stations: HEARTBEAT, SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED,
  GLOBAL_POSITION_INT, ACTUATOR_OUTPUT_STATUS (motors after faults), STATUSTEXT;
  from them PARAM_REQUEST_LIST/READ, PARAM_SET and COMMAND_LONG
  (MAV_CMD_INJECT_FAILURE, gated by the parameter SYS_FAILURE_EN).

Clock: in lockstep (the default) the bridge is the clock master: it sends the
state at sim time t, waits for the actuator message stamped t, then steps to the
next tick. In real time it steps at the wall clock's pace (times a speed factor),
holds the last command, and cuts the motors (failsafe) when no command arrived for
`command_timeout_s`.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.csvfloats import format_row, quoted, require_binary
from fosmc_link.protocol.ids import (
    BRIDGE_COMPONENT_ID,
    BRIDGE_SYSTEM_ID,
    CONTROLLER_COMPONENT_ID,
    CONTROLLER_SYSTEM_ID,
    EXIT_CONFIG,
    EXIT_INTERRUPTED,
    EXIT_LINK_LOST,
    EXIT_OK,
    EXIT_VEHICLE_LOST,
)
from fosmc_link.protocol.logs import BRIDGE_NUMBER_COLUMNS, BRIDGE_TEXT_COLUMNS, column_names
from fosmc_link.protocol.mavlink_udp import (
    LinkError,
    MavlinkEndpoint,
    peak_rss_mib,
    read_signing_key,
)
from sitl.config import ConfigError, SimConfig
from sitl.faults import Fault, FaultError
from sitl.impairment import LinkImpairment
from sitl.plant import STATE_VALUES, plant_state_from_values
from sitl.vehicle import SimulatedVehicle

ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED  # 128
# where the fields the bridge reads sit in JsbsimQuad.state_values' floats
_POSITION, _VELOCITY = STATE_VALUES["position_ned_m"], STATE_VALUES["velocity_ned_m_s"]
_QUATERNION, _ALTITUDE = STATE_VALUES["quaternion_wxyz"], STATE_VALUES["altitude_m"]
_RATES, _FORCE = STATE_VALUES["body_rate_frd_rad_s"], STATE_VALUES["specific_force_frd_m_s2"]
_LOGGED = slice(0, _RATES.stop)  # t_s, position, velocity, euler, quaternion, body rates
FAILURE_UNIT_MOTOR = 101  # FAILURE_UNIT_SYSTEM_MOTOR
MAV_CMD_INJECT_FAILURE = 420
#: FAILURE_TYPE -> how the bridge realises it on a motor (docs/mavlink.md)
FAILURE_TYPES = {0: "ok", 1: "off", 2: "stuck", 4: "wrong", 5: "slow"}

GCS_PERIODS_S = {  # ground-station message periods, in simulation time
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 0.02, "LOCAL_POSITION_NED": 1 / 30,
    "GLOBAL_POSITION_INT": 0.1, "ACTUATOR_OUTPUT_STATUS": 0.1,
}
GPS_PERIOD_S = 0.1
GCS_LOOK_S = 0.002  # wall time between looks at the ground-station socket while spinning
EARTH_FIELD_NED_GAUSS = (0.21, 0.01, 0.43)  # roughly Zurich's field
#: ODOMETRY after its 13 values: covariances unknown (NaN first), pose and velocity both
#: in MAV_FRAME_LOCAL_NED, reset counter 0, estimator unknown, quality 100 (ground truth)
ODOMETRY_TAIL = ((math.nan, *(0.0,) * 20) * 2
                 + (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_NED, 0,
                    mavlink2.MAV_ESTIMATOR_TYPE_UNKNOWN, 100))


def _int16(x: float) -> int:
    i = round(x)  # conditionals: a quarter of max(min()) in CPython (issue 7)
    return -32767 if i < -32767 else 32767 if i > 32767 else i


def _log(msg: str) -> None:
    print(f"fosmc-sitl: {msg}", file=sys.stderr, flush=True)


@dataclass
class BridgeCounters:
    actuator_messages: int = 0
    rejected_controls: int = 0  # NaN, inf, out of [0, 1], or wrong length
    wrong_system: int = 0  # from a system/component that is not the controller
    stale_controls: int = 0  # stamped with a time other than the one awaited
    unknown_messages: int = 0
    malformed_messages: int = 0  # decoded, but a field made no sense (NaN index, bad text)
    commands: int = 0
    params_set: int = 0
    resent_states: int = 0
    failsafes: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class FaultParameters:
    """MAVLink parameters that inject faults (so `param set` in MAVProxy does it).

    FLT_<T>_RHO, FLT_<T>_BIAS, FLT_<T>_DRIFT for T in M1..M4 (motors) and U1..U4
    (virtual channels): setting one to a non-neutral value starts that fault now
    (replacing the previous parameter fault of that kind on T); the neutral value
    (1, 0, 0) ends it. SYS_FAILURE_EN gates MAV_CMD_INJECT_FAILURE.
    FLT_INJ_RHO and FLT_INJ_BIAS size the SLOW and WRONG failure types.
    """

    KINDS = {"RHO": ("loss_of_effectiveness", "rho", 1.0), "BIAS": ("bias", "bias", 0.0),
             "DRIFT": ("drift", "rate", 0.0)}

    def __init__(self, vehicle: SimulatedVehicle, failure_enabled: bool) -> None:
        self.vehicle = vehicle
        self.values: dict[str, float] = {"SYS_FAILURE_EN": 1.0 if failure_enabled else 0.0,
                                         "FLT_INJ_RHO": 0.5, "FLT_INJ_BIAS": 0.2}
        for t in ("M1", "M2", "M3", "M4", "U1", "U2", "U3", "U4"):
            for k, (_, _, neutral) in self.KINDS.items():
                self.values[f"FLT_{t}_{k}"] = neutral
        self._active: dict[str, Fault] = {}

    @staticmethod
    def target_name(t: str) -> str:
        return f"motor{t[1]}" if t[0] == "M" else t

    def set(self, name: str, value: float, t_s: float) -> str | None:
        """Apply a PARAM_SET; returns an error text, or None when accepted."""
        if name not in self.values:
            return f"unknown parameter {name}"
        if not math.isfinite(value):
            return f"{name}: value must be finite"
        if name == "SYS_FAILURE_EN":
            if value not in (0.0, 1.0):
                return "SYS_FAILURE_EN must be 0 or 1"
        elif name.startswith("FLT_INJ_"):
            pass
        else:
            _, t, k = name.split("_")
            kind, attr, neutral = self.KINDS[k]
            old = self._active.pop(name, None)
            if old is not None:
                self.vehicle.faults.end(old, t_s)
            if value != neutral:
                try:
                    fault = Fault(self.target_name(t), kind, t_s, **{attr: value})
                except FaultError as exc:
                    return str(exc)
                self.vehicle.faults.add(fault)
                self._active[name] = fault
        self.values[name] = float(value)
        return None


class BridgeLog:
    """The bridge's time series: one CSV row per control tick (fosmc_link.protocol.csvfloats: every
    number exact, the two text columns quoted)."""

    COLUMNS = [*column_names(BRIDGE_NUMBER_COLUMNS), *BRIDGE_TEXT_COLUMNS]

    def __init__(self, fh: BinaryIO | None) -> None:
        require_binary(fh, "the bridge's")
        self.fh = fh
        self.rows = 0
        self._no_text = b',"",""\n'  # the usual tick: no fault active, no event
        if fh is not None:
            fh.write(",".join(self.COLUMNS).encode() + b"\n")

    def write(self, state: tuple[float, ...], cmd_in: Sequence[float], tick: tuple,
              armed: bool, failsafe: bool, event: str) -> None:
        """One row: the state at the tick's start (JsbsimQuad.state_values), the command
        held over the tick and what faults made of it (SimulatedVehicle.tick_values)."""
        if self.fh is None:
            return
        t, n, e, d, vn, ve, vd, roll, pitch, yaw, _, _, _, _, p, q, r = state[_LOGGED]
        applied, fault_u, dist, clipped, active = tick
        numbers = format_row((
            t, n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r, *map(float, cmd_in), *applied,
            *fault_u, *dist, float(clipped), float(armed), float(failsafe)))
        text = (b"," + quoted(";".join(active)) + b"," + quoted(event) + b"\n"
                if active or event else self._no_text)
        self.fh.write(numbers + text)
        self.rows += 1


class ControlSample(NamedTuple):
    """The controller's last accepted command (a NamedTuple: immutable, cheap to build)."""

    time_usec: int
    motor_cmd: tuple[float, float, float, float]  # checked: finite, in [0, 1]
    armed: bool


@dataclass
class Bridge:
    config: SimConfig
    tlog: BinaryIO | None = None
    csv: BinaryIO | None = None
    signing_key: bytes | None = None
    counters: BridgeCounters = field(default_factory=BridgeCounters)

    def __post_init__(self) -> None:
        cfg = self.config
        self.vehicle = cfg.build_vehicle()
        clock = self._sim_usec
        self.sim = MavlinkEndpoint(cfg.sim_bind, system_id=BRIDGE_SYSTEM_ID,
                                   component_id=BRIDGE_COMPONENT_ID, tlog=self.tlog,
                                   clock_usec=clock, signing_key=self.signing_key)
        self.gcs = MavlinkEndpoint(cfg.gcs_bind, system_id=BRIDGE_SYSTEM_ID,
                                   component_id=BRIDGE_COMPONENT_ID, remote=cfg.gcs_target,
                                   tlog=self.tlog, clock_usec=clock, signing_key=self.signing_key)
        self.gcs_peers: set[tuple[str, int]] = set()
        if cfg.gcs_target is not None:
            self.gcs_peers.add(cfg.gcs_target)
        self.params = FaultParameters(self.vehicle, cfg.failure_injection_enabled)
        self.log = BridgeLog(self.csv)
        self.controller_addr: tuple[str, int] | None = None
        self.latest: ControlSample | None = None
        self.failsafe = False
        self.events: list[str] = []
        self._pending_event = ""
        self._next_gcs = dict.fromkeys(GCS_PERIODS_S, 0.0)
        self._next_gps = 0.0
        self._stop = False
        self.terminated = False  # the controller sent MAV_CMD_DO_FLIGHTTERMINATION
        self._tick_usec = 1_000_000 // cfg.control_hz
        self._steps_per_tick = cfg.steps_per_tick  # read once: properties of the config
        self._n_ticks = cfg.n_ticks
        self.impairment = LinkImpairment(cfg.link) if cfg.link.active else None
        self.spin_s = cfg.spin_wait_s if cfg.mode == "lockstep" else 0.0
        self._next_gcs_look = 0.0
        self.sim.spin_s = self.spin_s
        # the actuator frame reaches the tlog after the state datagram it is answered with
        self.sim.defer_received_log = True
        packer = self.sim.packer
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

    # -- time -----------------------------------------------------------------
    def _sim_usec(self) -> int:
        return round(self.vehicle.t_s * 1e6)

    def event(self, text: str) -> None:
        t = self.vehicle.t_s
        line = f"t={t:.3f}s {text}"
        self.events.append(line)
        self._pending_event = (self._pending_event + "; " if self._pending_event else "") + text
        _log(line)

    # -- messages to the controller ------------------------------------------------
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
        if self.config.px4_sensors:
            msgs.append(self._hil_sensor(v, time_usec))
            if t_s + 1e-9 >= self._next_gps:
                self._next_gps += GPS_PERIOD_S
                msgs.append(self._hil_gps(v, time_usec, lat, lon, alt_mm))
        return msgs

    def _hil_sensor(self, v: tuple[float, ...], time_usec: int):
        w, x, y, z = v[_QUATERNION]
        bn, be, bd = EARTH_FIELD_NED_GAUSS
        # the Earth's field rotated from NED into FRD (transpose of body-to-NED)
        mag_x = (1 - 2 * (y * y + z * z)) * bn + 2 * (x * y + w * z) * be + 2 * (x * z - w * y) * bd
        mag_y = 2 * (x * y - w * z) * bn + (1 - 2 * (x * x + z * z)) * be + 2 * (y * z + w * x) * bd
        mag_z = 2 * (x * z + w * y) * bn + 2 * (y * z - w * x) * be + (1 - 2 * (x * x + y * y)) * bd
        alt = v[_ALTITUDE]
        temp_k = 288.15 - 0.0065 * alt
        pressure_hpa = 1013.25 * (temp_k / 288.15) ** 5.2558
        g0, g1, g2 = v[_RATES]
        f0, f1, f2 = v[_FORCE]
        return self._packers["sensor"].frame_wire(
            time_usec, f0, f1, f2, g0, g1, g2, mag_x, mag_y, mag_z,
            pressure_hpa, 0.0, alt, temp_k - 273.15, 0x1FFF)

    def _hil_gps(self, v: tuple[float, ...], time_usec: int, lat: int, lon: int, alt_mm: int):
        vel = v[_VELOCITY]
        ground = math.hypot(vel[0], vel[1])
        cog = round((math.degrees(math.atan2(vel[1], vel[0])) % 360) * 100) \
            if ground > 0.1 else 65535
        vn, ve, vd = (max(-32767, min(32767, round(c * 100))) for c in vel)
        return self._packers["gps"].frame(time_usec, 3, lat, lon, alt_mm, 50, 80,
                                          min(65534, round(ground * 100)), vn, ve, vd, cog, 12)

    def send_state(self, v: tuple[float, ...]) -> None:
        """Both datagrams of the state `v` (`JsbsimQuad.state_values`: the first tick,
        resends, real time)."""
        # ODOMETRY's order (JsbsimQuad.truth): position, quaternion, velocity, body rates
        self.send_truth(round(v[0] * 1e6), (*v[_POSITION], *v[_QUATERNION], *v[_VELOCITY],
                                            *v[_RATES]))
        self.send_ground_truth(v)

    def send_truth(self, time_usec: int, truth: tuple[float, ...]) -> None:
        """The state datagram (ODOMETRY), the one the controller waits for."""
        if self.controller_addr is not None:
            self._send_to_controller([self.state_frame(time_usec, truth)])

    def send_ground_truth(self, v: tuple[float, ...]) -> None:
        """The second datagram: sent while the controller already works on the first."""
        if self.controller_addr is not None:
            self._send_to_controller(self.ground_truth_frames(v))

    def _send_to_controller(self, msgs: list[bytes]) -> None:
        if self.impairment is not None:
            self.impairment.schedule(("out", msgs, self.controller_addr), time.monotonic(),
                                     self.vehicle.t_s)
        else:
            self.sim.send_frames(msgs, self.controller_addr)

    def _release_impaired(self) -> None:
        assert self.impairment is not None
        for direction, msgs, addr in self.impairment.due(time.monotonic()):
            if direction == "out":
                self.sim.send_frames(msgs, addr)
            else:
                self.handle_sim(msgs, addr)

    # -- ground station ------------------------------------------------------------
    def send_gcs(self, v: tuple[float, ...], motors_out: Sequence[float]) -> None:
        """Ground-station telemetry that is due at the state `v` (state_values' floats)."""
        if not self.gcs_peers:
            return
        t = v[0]
        due = [k for k, nxt in self._next_gcs.items() if t + 1e-9 >= nxt]
        if not due:
            return
        s = plant_state_from_values(v)
        mav = self.gcs.mav
        msgs = []
        for k in due:
            self._next_gcs[k] += GCS_PERIODS_S[k]
            t_ms = round(t * 1000)
            if k == "HEARTBEAT":
                armed = self.latest is not None and self.latest.armed and not self.failsafe
                base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (ARMED if armed else 0)
                msgs.append(mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR,
                                                 mavlink2.MAV_AUTOPILOT_GENERIC, base, 0,
                                                 mavlink2.MAV_STATE_ACTIVE if armed
                                                 else mavlink2.MAV_STATE_STANDBY))
            elif k == "SYS_STATUS":
                sensors = 0x20 | 0x8 | 0x1  # gps, absolute pressure, 3d gyro
                msgs.append(mav.sys_status_encode(sensors, sensors, sensors, 0, 12000, -1, -1,
                                                  0, 0, 0, 0, 0, 0))
            elif k == "ATTITUDE":
                e, r = s.euler_frd_rad, s.body_rate_frd_rad_s
                msgs.append(mav.attitude_encode(t_ms, *e, *r))
            elif k == "LOCAL_POSITION_NED":
                msgs.append(mav.local_position_ned_encode(t_ms, *s.position_ned_m,
                                                          *s.velocity_ned_m_s))
            elif k == "GLOBAL_POSITION_INT":
                v = s.velocity_ned_m_s
                hdg = round((math.degrees(s.euler_frd_rad[2]) % 360) * 100)
                msgs.append(mav.global_position_int_encode(
                    t_ms, round(s.latitude_deg * 1e7), round(s.longitude_deg * 1e7),
                    round(s.altitude_m * 1000), round(-s.position_ned_m[2] * 1000),
                    *(max(-32767, min(32767, round(c * 100))) for c in v), hdg))
            elif k == "ACTUATOR_OUTPUT_STATUS":
                out = [float(v) for v in motors_out] + [0.0] * 28
                msgs.append(mav.actuator_output_status_encode(round(t * 1e6), 0b1111, out))
        if msgs:
            for peer in self.gcs_peers:
                self.gcs.send(msgs, peer)

    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        msg = self.gcs.mav.statustext_encode(severity, text.encode()[:50])
        for peer in self.gcs_peers:
            self.gcs.send([msg], peer)

    def handle_gcs(self, msgs: list, addr: tuple[str, int]) -> None:
        for m in msgs:
            try:
                self._handle_gcs_message(m, addr)
            except (ValueError, TypeError, OverflowError, UnicodeDecodeError, AttributeError):
                self.counters.malformed_messages += 1

    def _handle_gcs_message(self, m, addr: tuple[str, int]) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if addr not in self.gcs_peers:
                self.gcs_peers.add(addr)
                _log(f"ground station at {addr[0]}:{addr[1]}")
        elif kind == "PARAM_REQUEST_LIST":
            self._send_params(addr)
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            self._send_params(addr, only=name.rstrip("\x00"), index=m.param_index)
        elif kind == "PARAM_SET":
            self._param_set(m, addr)
        elif kind == "COMMAND_LONG":
            self._command(m, addr)
        else:
            self.counters.unknown_messages += 1

    def _targets_us(self, m) -> bool:
        return m.target_system in (0, BRIDGE_SYSTEM_ID)

    def _send_params(self, addr, only: str | None = None, index: int = -1) -> None:
        names = list(self.params.values)
        msgs = []
        for i, name in enumerate(names):
            if only is not None and name != only and not (only == "" and i == index):
                continue
            msgs.append(self.gcs.mav.param_value_encode(
                name.encode(), self.params.values[name], mavlink2.MAV_PARAM_TYPE_REAL32,
                len(names), i))
        for start in range(0, len(msgs), 8):  # a few per datagram
            self.gcs.send(msgs[start:start + 8], addr)

    def _param_set(self, m, addr) -> None:
        if not self._targets_us(m):
            self.counters.wrong_system += 1
            return
        name = (m.param_id if isinstance(m.param_id, str) else m.param_id.decode()).rstrip("\x00")
        error = self.params.set(name, float(m.param_value), self.vehicle.t_s)
        self.counters.params_set += 1
        if error:
            self.event(f"PARAM_SET {name} refused: {error}")
            self.statustext(f"param {name}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
        else:
            self.event(f"PARAM_SET {name} = {float(m.param_value):g}")
        self._send_params(addr, only=name)

    def _command(self, m, addr) -> None:
        self.counters.commands += 1
        if not self._targets_us(m):
            self.counters.wrong_system += 1
            return
        result = mavlink2.MAV_RESULT_UNSUPPORTED
        if m.command == MAV_CMD_INJECT_FAILURE:
            params = (m.param1, m.param2, m.param3)
            if not all(math.isfinite(v) and v == int(v) for v in params):
                result = mavlink2.MAV_RESULT_DENIED
                self.counters.malformed_messages += 1
            else:
                result = self._inject_failure(*(int(v) for v in params))
        self._ack(self.gcs, m, result, addr)

    def _ack(self, link, m, result: int, addr: tuple[str, int]) -> None:  # noqa: ANN001
        """COMMAND_ACK of command `m` with `result`, to its sender over `link`."""
        link.send([link.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(),
                                               m.get_srcComponent())], addr)

    def _inject_failure(self, unit: int, ftype: int, instance: int) -> int:
        if self.params.values["SYS_FAILURE_EN"] != 1.0:
            self.event("INJECT_FAILURE denied: SYS_FAILURE_EN is 0")
            return mavlink2.MAV_RESULT_DENIED
        if unit != FAILURE_UNIT_MOTOR or ftype not in FAILURE_TYPES or not 0 <= instance <= 4:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        motors = range(1, 5) if instance == 0 else [instance]
        t = self.vehicle.t_s
        how = FAILURE_TYPES[ftype]
        for i in motors:
            target = f"motor{i}"
            self.vehicle.faults.clear(target, t)
            if how == "off":
                self.vehicle.faults.add(Fault(target, "off", t))
            elif how == "stuck":
                self.vehicle.faults.add(Fault(target, "stuck", t))
            elif how == "wrong":
                self.vehicle.faults.add(Fault(target, "bias", t,
                                              bias=self.params.values["FLT_INJ_BIAS"]))
            elif how == "slow":
                self.vehicle.faults.add(Fault(target, "loss_of_effectiveness", t,
                                              rho=self.params.values["FLT_INJ_RHO"]))
        self.event(f"INJECT_FAILURE motor {instance or 'all'}: {how}")
        return mavlink2.MAV_RESULT_ACCEPTED

    # -- from the controller -------------------------------------------------------
    def handle_sim(self, msgs: list, addr: tuple[str, int]) -> None:
        for m in msgs:
            try:
                self._handle_sim_message(m, addr)
            except (ValueError, TypeError, OverflowError, AttributeError):
                self.counters.malformed_messages += 1

    def _handle_sim_message(self, m, addr: tuple[str, int]) -> None:
        if (m.get_srcSystem(), m.get_srcComponent()) != (CONTROLLER_SYSTEM_ID,
                                                         CONTROLLER_COMPONENT_ID):
            self.counters.wrong_system += 1
            return
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if self.controller_addr != addr:
                self.controller_addr = addr
                _log(f"controller at {addr[0]}:{addr[1]}")
        elif kind == "COMMAND_LONG":
            self._controller_command(m, addr)
        elif kind == "HIL_ACTUATOR_CONTROLS":
            self.counters.actuator_messages += 1
            c0, c1, c2, c3 = values = tuple(map(float, m.controls[:4]))
            # NaN fails both comparisons, so it is rejected with everything out of [0, 1]
            if not (0.0 <= c0 <= 1.0 and 0.0 <= c1 <= 1.0 and 0.0 <= c2 <= 1.0
                    and 0.0 <= c3 <= 1.0):
                self.counters.rejected_controls += 1
                return
            self.controller_addr = addr
            self.latest = ControlSample(int(m.time_usec), values, bool(m.mode & ARMED))
        else:
            self.counters.unknown_messages += 1

    def _controller_command(self, m, addr: tuple[str, int]) -> None:  # noqa: ANN001
        """The controller's one command: MAV_CMD_DO_FLIGHTTERMINATION with param1 = 1 (>= 0.5,
        as PX4 takes it) ends the flight (exit 5). Targeted and answered as a ground
        station's commands are; any other is UNSUPPORTED."""
        self.counters.commands += 1
        if not self._targets_us(m):
            self.counters.wrong_system += 1
            return
        if m.command != mavlink2.MAV_CMD_DO_FLIGHTTERMINATION or not m.param1 >= 0.5:
            self._ack(self.sim, m, mavlink2.MAV_RESULT_UNSUPPORTED, addr)
            return
        self._ack(self.sim, m, mavlink2.MAV_RESULT_ACCEPTED, addr)
        if not self.terminated:
            self.terminated = True
            self._stop = True
            self.event("flight terminated by the controller")

    def poll(self, timeout_s: float) -> None:
        """Wait up to `timeout_s` for traffic on either socket and handle one datagram each
        (impaired controller traffic is handled when its delay is over)."""
        imp = self.impairment
        if imp is not None:
            nxt = imp.next_due()
            if nxt is not None:
                timeout_s = min(timeout_s, nxt - time.monotonic())
        if self.spin_s > 0.0 and imp is None:
            # lockstep on a small machine: polling the controller socket for a moment is
            # cheaper than being woken from select (see MavlinkEndpoint.receive); the
            # ground-station socket gets a look every time it had traffic, else after
            # GCS_LOOK_S of wall time (a look is a system call: 2 us a tick when idle)
            now = time.monotonic()
            if now >= self._next_gcs_look:
                msgs, addr = self.gcs.receive(0.0)
                if addr is not None:
                    self.handle_gcs(msgs, addr)
                else:
                    self._next_gcs_look = now + GCS_LOOK_S
            msgs, addr = self.sim.receive(min(timeout_s, self.spin_s))
            if addr is not None:
                self.handle_sim(msgs, addr)
                return
            timeout_s = max(0.0, timeout_s - self.spin_s)
        ready, _, _ = select.select([self.sim.sock, self.gcs.sock], [], [], max(0.0, timeout_s))
        for sock in ready:
            ep = self.sim if sock is self.sim.sock else self.gcs
            msgs, addr = ep.receive(0.0)
            if addr is None:
                continue
            if ep is self.gcs:
                self.handle_gcs(msgs, addr)
            elif imp is not None:
                imp.schedule(("in", msgs, addr), time.monotonic(), self.vehicle.t_s)
            else:
                self.handle_sim(msgs, addr)
        if imp is not None:
            self._release_impaired()

    # -- the loops -----------------------------------------------------------------
    def stop(self, *_: object) -> None:
        self._stop = True

    def wait_for_controller(self) -> bool:
        _log(f"waiting for a controller on udp {self.sim.address[0]}:{self.sim.address[1]} "
             "(HEARTBEAT from system 1, component 191)")
        start = time.monotonic()
        next_hb = 0.0
        while self.controller_addr is None and not self._stop:
            now = time.monotonic()
            if now - start > self.config.peer_timeout_s:
                return False
            if now >= next_hb:  # let ground stations see the vehicle while we wait
                next_hb = now + 1.0
                self._next_gcs["HEARTBEAT"] = 0.0
                self.send_gcs(self.vehicle.plant.state_values(), (0.0,) * 4)
            self.poll(0.1)
        return self.controller_addr is not None

    def _command_now(self) -> tuple[tuple[float, ...], bool]:
        if self.latest is None or not self.latest.armed or self.failsafe:
            return (0.0, 0.0, 0.0, 0.0), False
        return self.latest.motor_cmd, True

    def _step(self, state: tuple[float, ...], send_next: bool = False) -> tuple[float, ...]:
        """Advance one tick from the state `state` (state_values' floats) and return the new
        one; with `send_next` the new state goes out before this tick is logged, so the
        logging overlaps the controller's work (lockstep)."""
        cmd, armed = self._command_now()
        vehicle = self.vehicle
        vehicle.run_tick(cmd, self._steps_per_tick)
        if send_next:  # the controller waits for these 13 floats only: send them first
            self.send_truth(self._sim_usec(), vehicle.plant.truth())
        # the rest on floats: the arrays of PlantState and TickRecord cost more than their
        # use here (issue 7)
        new_state = vehicle.plant.state_values()
        if send_next:
            self.send_ground_truth(new_state)
        tick = vehicle.tick_values()
        self.log.write(state, cmd, tick, armed, self.failsafe, self._pending_event)
        self._pending_event = ""
        self.send_gcs(state, tick[0])
        if send_next:  # the next tick's disturbance, while the controller works
            vehicle.prepare_tick(self._steps_per_tick)
        return new_state

    def run_lockstep(self) -> int:
        cfg = self.config
        if not self.wait_for_controller():
            if self._stop:  # a signal, or a termination, before the first tick
                self._finish(self.vehicle.plant.state_values())
                return EXIT_VEHICLE_LOST if self.terminated else EXIT_INTERRUPTED
            _log(f"no controller after {cfg.peer_timeout_s:g} s: giving up")
            return EXIT_LINK_LOST
        state = self.vehicle.plant.state_values()
        k = 0
        n_ticks = self._n_ticks
        self.send_state(state)
        while (n_ticks is None or k < n_ticks) and not self._stop:
            t_usec = k * self._tick_usec
            waited = 0.0
            last_send = time.monotonic()
            while not self._stop and (self.latest is None or self.latest.time_usec != t_usec):
                before = self.latest
                self.poll(0.05)
                if self.latest is not before and self.latest is not None \
                        and self.latest.time_usec != t_usec:
                    self.counters.stale_controls += 1
                now = time.monotonic()
                if now - last_send > 0.2:  # a datagram may be lost: send the state again
                    waited += now - last_send
                    last_send = now
                    self.counters.resent_states += 1
                    self.send_state(state)
                    if waited > cfg.peer_timeout_s:
                        self.event(f"controller silent for {waited:.1f} s: stopping")
                        return EXIT_LINK_LOST
            if self._stop:
                break
            last_tick = n_ticks is not None and k + 1 >= n_ticks
            state = self._step(state, send_next=not last_tick)
            k += 1
        self._finish(state)
        if self.terminated:
            return EXIT_VEHICLE_LOST
        return EXIT_INTERRUPTED if self._stop and n_ticks is not None and k < n_ticks \
            else EXIT_OK

    def run_realtime(self) -> int:
        cfg = self.config
        self.wait_for_controller()  # in real time we fly on (motors off) without one
        state = self.vehicle.plant.state_values()
        tick_s = 1.0 / cfg.control_hz / cfg.speed_factor
        start = time.monotonic()
        last_cmd_wall = start
        k = 0
        while (self._n_ticks is None or k < self._n_ticks) and not self._stop:
            self.send_state(state)
            deadline = start + (k + 1) * tick_s
            while not self._stop:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                before = self.latest
                self.poll(remaining)
                if self.latest is not before:
                    last_cmd_wall = time.monotonic()
                    if self.failsafe and self.latest is not None:
                        self.failsafe = False
                        self.event("commands again: failsafe cleared")
            silent = time.monotonic() - last_cmd_wall
            if not self.failsafe and self.latest is not None and silent > cfg.command_timeout_s:
                self.failsafe = True
                self.counters.failsafes += 1
                self.event(f"failsafe: no actuator command for {silent:.2f} s "
                           f"(timeout {cfg.command_timeout_s:g} s): motors off")
                self.statustext("failsafe: controller lost, motors off",
                                mavlink2.MAV_SEVERITY_CRITICAL)
            state = self._step(state)
            k += 1
        self._finish(state)
        return EXIT_VEHICLE_LOST if self.terminated else EXIT_OK

    def _finish(self, state: tuple[float, ...]) -> None:
        text = f"flight {'terminated' if self.terminated else 'complete'} t={state[0]:.3f}"
        if self.controller_addr is not None:
            self.sim.send([self.sim.mav.statustext_encode(mavlink2.MAV_SEVERITY_NOTICE,
                                                          text.encode())], self.controller_addr)
        self.statustext(text)
        self.event(text)

    def run(self) -> int:
        try:
            return self.run_lockstep() if self.config.mode == "lockstep" else self.run_realtime()
        finally:
            self.sim.flush_log()
            if self.csv is not None:
                self.csv.flush()
            if self.tlog is not None:
                self.tlog.flush()

    def summary(self) -> dict[str, Any]:
        return {
            "t_end_s": self.vehicle.t_s,
            "ticks_logged": self.log.rows,
            "bridge": self.counters.as_dict(),
            "sim_link": self.sim.counters.as_dict(),
            "gcs_link": self.gcs.counters.as_dict(),
            "plant_clamped_commands": self.vehicle.plant.counters.clamped_commands,
            "link_impairment": None if self.impairment is None else self.impairment.counters,
            "events": self.events,
            "peak_rss_mib": peak_rss_mib(),
        }

    def close(self) -> None:
        self.sim.close()
        self.gcs.close()
        self.vehicle.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fosmc-sitl", description=__doc__.split("\n\n")[0],
                                allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, help="simulation config (JSON, see sitl/config.py)")
    p.add_argument("--duration", type=float, help="seconds of simulation (default: forever)")
    p.add_argument("--mode", choices=SimConfig.MODES, help="clock mode (default lockstep)")
    p.add_argument("--speed", type=float, help="real-time speed factor (default 1)")
    p.add_argument("--physics-hz", type=int)
    p.add_argument("--control-hz", type=int)
    p.add_argument("--sim-port", type=int, help="controller socket (default 14560)")
    p.add_argument("--gcs-port", type=int, help="ground-station socket (default 14551)")
    p.add_argument("--gcs-target", type=int, help="send telemetry to this port (default 14550)")
    p.add_argument("--failure-injection", action="store_true",
                   help="start with SYS_FAILURE_EN = 1")
    p.add_argument("--tlog", type=Path, help="write a MAVLink telemetry log")
    p.add_argument("--csv", type=Path, help="write the time series")
    p.add_argument("--summary", type=Path, help="write counters and events as JSON at exit")
    p.add_argument("--key-file", help="MAVLink 2 signing key file (or $FOSMC_MAVLINK_KEY)")
    p.add_argument("--ports-file", type=Path, help="once bound, write the actual ports as "
                   "JSON here (bind port 0 to let the OS choose: no race for a free port)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        raw: dict[str, Any] = {}
        if args.config:
            raw = json.loads(args.config.read_text())
        for key, value in (("duration_s", args.duration), ("mode", args.mode),
                           ("speed_factor", args.speed), ("physics_hz", args.physics_hz),
                           ("control_hz", args.control_hz)):
            if value is not None:
                raw[key] = value
        if args.sim_port is not None:
            raw["sim_bind"] = ["127.0.0.1", args.sim_port]
        if args.gcs_port is not None:
            raw["gcs_bind"] = ["127.0.0.1", args.gcs_port]
        if args.gcs_target is not None:
            raw["gcs_target"] = ["127.0.0.1", args.gcs_target]
        if args.failure_injection:
            raw["failure_injection_enabled"] = True
        config = SimConfig.from_dict(raw, str(args.config or "command line"))
        key = read_signing_key(args.key_file)
    except (ConfigError, LinkError, OSError, json.JSONDecodeError) as exc:
        _log(f"error: {exc}")
        return EXIT_CONFIG
    tlog = args.tlog.open("wb") if args.tlog else None
    csv_fh = args.csv.open("wb") if args.csv else None
    try:
        bridge = Bridge(config, tlog=tlog, csv=csv_fh, signing_key=key)
    except (LinkError, ConfigError, FaultError) as exc:
        _log(f"error: {exc}")
        return EXIT_CONFIG
    signal.signal(signal.SIGINT, bridge.stop)
    signal.signal(signal.SIGTERM, bridge.stop)
    if args.ports_file:
        tmp = args.ports_file.with_suffix(".tmp")
        tmp.write_text(json.dumps({"sim": bridge.sim.address[1], "gcs": bridge.gcs.address[1]}))
        tmp.replace(args.ports_file)  # atomic: a reader never sees half a file
    _log(f"{config.mode}, physics {config.physics_hz} Hz, control {config.control_hz} Hz; "
         f"ground stations: udp {bridge.gcs.address[0]}:{bridge.gcs.address[1]} -> "
         f"{config.gcs_target}")
    try:
        code = bridge.run()
    finally:
        if args.summary:
            args.summary.write_text(json.dumps(bridge.summary(), indent=2))
        bridge.close()
        for fh in (tlog, csv_fh):
            if fh is not None:
                fh.close()
    return code


if __name__ == "__main__":
    sys.exit(main())
