"""A stand-in for PX4 SITL's simulator side, written from the behaviour of PX4's
simulator_mavlink (src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp) and
PX4's control allocator, for tests of `fosmc-sitl --px4` (no PX4 build here).

What it does as PX4 does:
- a TCP *client* to the simulator's port (4560 by default; the tests pass a free one),
  retrying until the server accepts;
- speaks as system 1, component 1: a HEARTBEAT at once, then COMMAND_LONG
  SET_MESSAGE_INTERVAL asking for HIL_STATE_QUATERNION (as `request_hil_state_quaternion`);
- reads every frame but sends no HIL_ACTUATOR_CONTROLS for its boot (1.5 s of wall
  time), then answers each HIL_SENSOR with one, stamped with that sensor's time_usec
  (PX4's clock in lockstep; a sensor sent again with the same time gets the same answer,
  its loops not stepped again), `mode` 1 | 128 when armed, `flags` 1 (lockstep), 16 controls;
- reads its geometry, thrust model and rate gains from the PX4 airframe file, and mixes
  as PX4's allocator does (normalised pseudo-inverse, THR_MDL_FAC = 1: u = sqrt(f)).

Its own (not PX4's, and not the project's controller): a cascade of position, attitude
and rate loops on the ground truth of HIL_STATE_QUATERNION and the gyro of HIL_SENSOR
(PX4 would estimate the state). It arms at `--arm-at` s of sim time, climbs to
`--altitude` m and holds there. With `--hold-at` it stops answering at that sim time,
writes `--go-file` + ".held" (holding the sensor's time_usec), and waits until the file
`--go-file` exists: the sim clock stands still meanwhile, so a test can put a ground
station's command at an exact tick. It exits when the bridge closes the link.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

BOOT_S = 1.5  # wall time before the first actuator message
ATT_P = (6.5, 6.5, 2.8)  # PX4's MC_ROLL_P, MC_PITCH_P, MC_YAW_P defaults (rad/s per rad)
EARTH_RADIUS_M = 6_371_000.0


def read_airframe(path: Path) -> dict[str, float]:
    """The `param set-default NAME VALUE` lines of a PX4 airframe file."""
    params = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[:2] == ["param", "set-default"]:
            params[parts[2]] = float(parts[3])
    return params


def allocation(params: dict[str, float]) -> np.ndarray:
    """PX4's normalised mix (n x 4: roll, pitch, yaw torque, collective thrust -> f)."""
    n = int(params["CA_ROTOR_COUNT"])
    eff = np.zeros((4, n))
    for i in range(n):
        px, py = params[f"CA_ROTOR{i}_PX"], params[f"CA_ROTOR{i}_PY"]
        ct, km = params[f"CA_ROTOR{i}_CT"], params[f"CA_ROTOR{i}_KM"]
        # thrust along -z (FRD) at (px, py, 0): moment r x F = (-py T, px T, 0), yaw KM T
        eff[:, i] = (-py * ct, px * ct, km * ct, ct)
    mix = np.linalg.pinv(eff)
    rp = math.sqrt(max(np.sum(mix[:, 0] ** 2), np.sum(mix[:, 1] ** 2)) / (n / 2))
    mix[:, 0] /= rp
    mix[:, 1] /= rp
    mix[:, 2] /= np.max(mix[:, 2])
    mix[:, 3] /= np.mean(np.abs(mix[:, 3]))
    mix[np.abs(mix) < 1e-3] = 0.0
    return mix


def euler_frd(q: list[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class HoverLaw:
    """Position -> attitude -> rate cascade, PX4-shaped; motors in [0, 1]."""

    def __init__(self, params: dict[str, float], altitude_m: float, dt_s: float) -> None:
        self.mix = allocation(params)
        self.hover = params["MPC_THR_HOVER"]
        self.rate_p = np.array([params[f"MC_{a}RATE_P"] for a in ("ROLL", "PITCH", "YAW")])
        self.rate_i = np.array([params[f"MC_{a}RATE_I"] for a in ("ROLL", "PITCH", "YAW")])
        self.rate_int = np.zeros(3)
        self.vel_int = np.zeros(3)
        self.target_ned = np.array([0.0, 0.0, -altitude_m])
        self.dt_s = dt_s
        self.origin: tuple[float, float, float] | None = None

    def position_ned(self, s) -> np.ndarray:  # noqa: ANN001 - a HIL_STATE_QUATERNION
        if self.origin is None:
            self.origin = (s.lat * 1e-7, s.lon * 1e-7, s.alt * 1e-3)
        lat0, lon0, alt0 = self.origin
        north = math.radians(s.lat * 1e-7 - lat0) * EARTH_RADIUS_M
        east = math.radians(s.lon * 1e-7 - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        return np.array([north, east, -(s.alt * 1e-3 - alt0)])

    def motors(self, s, gyro: np.ndarray) -> list[float]:  # noqa: ANN001
        g = 9.81
        pos = self.position_ned(s)
        vel = np.array([s.vx, s.vy, s.vz]) * 0.01
        vel_sp = np.clip(1.0 * (self.target_ned - pos), -1.0, 1.0)
        err = vel_sp - vel
        self.vel_int = np.clip(self.vel_int + err * self.dt_s, -2.0, 2.0)
        acc = np.array([3.0, 3.0, 4.0]) * err + np.array([0.5, 0.5, 2.0]) * self.vel_int
        roll, pitch, yaw = euler_frd(list(s.attitude_quaternion))
        # yaw 0: body and NED axes line up, so a tilt gives acceleration directly
        att_sp = np.array([np.clip(acc[1] / g, -0.35, 0.35), np.clip(-acc[0] / g, -0.35, 0.35),
                           0.0])
        att_err = att_sp - np.array([roll, pitch, yaw])
        att_err[2] = math.atan2(math.sin(att_err[2]), math.cos(att_err[2]))
        rate_err = np.array(ATT_P) * att_err - gyro
        self.rate_int = np.clip(self.rate_int + self.rate_i * rate_err * self.dt_s, -0.3, 0.3)
        torque = self.rate_p * rate_err + self.rate_int
        collective = self.hover * (1.0 - acc[2] / g) / max(0.5, math.cos(roll) * math.cos(pitch))
        f = np.clip(self.mix @ np.array([*torque, collective]), 0.0, 1.0)
        return [float(math.sqrt(x)) for x in f]


class Px4Double:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.mav = mavlink2.MAVLink(None, 1, 1)
        self.law = HoverLaw(read_airframe(Path(args.airframe)), args.altitude, 1 / args.rate)
        self.state = None  # the newest HIL_STATE_QUATERNION
        self.sock = self._connect()
        self.booted_at = time.monotonic() + BOOT_S
        self.sent = 0
        # the last answer: a HIL_SENSOR the simulator sends again (its resend while it waits)
        # carries the same time, and PX4's lockstep clock does not move for it, so neither do
        # its controllers: the same controls go back
        self._answered: tuple[int, list[float]] | None = None

    def _connect(self) -> socket.socket:
        for _ in range(2000):  # bounded: as PX4, retry until the simulator listens
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                sock.connect(("127.0.0.1", self.args.port))
                return sock
            except OSError:
                sock.close()
                time.sleep(0.01)
        raise SystemExit("px4 double: the simulator never accepted")

    def send(self, msg) -> None:  # noqa: ANN001
        self.sock.sendall(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def run(self) -> None:
        self.send(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR,
                                            mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 0))
        self.send(self.mav.command_long_encode(0, 0, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                               115, 5000, 0, 0, 0, 0, 0))
        for _ in range(10_000_000):  # bounded; ends when the bridge closes the link
            data = self.sock.recv(65536)
            if not data:
                return
            for m in self.mav.parse_buffer(data) or []:
                self.handle(m)

    def handle(self, m) -> None:  # noqa: ANN001
        kind = m.get_type()
        if kind == "HIL_STATE_QUATERNION":
            self.state = m
        elif kind == "HIL_SENSOR" and self.state is not None and \
                time.monotonic() >= self.booted_at:
            self._hold_if_asked(m.time_usec)
            t_s = m.time_usec * 1e-6
            armed = t_s >= self.args.arm_at
            if self._answered is not None and self._answered[0] == m.time_usec:
                motors = self._answered[1]
            else:
                gyro = np.array([m.xgyro, m.ygyro, m.zgyro])
                motors = self.law.motors(self.state, gyro) if armed else [0.0] * 4
                self._answered = (m.time_usec, motors)
            mode = 1 | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            self.send(self.mav.hil_actuator_controls_encode(
                m.time_usec, [*motors, *([0.0] * 12)], mode, 1))
            self.sent += 1

    def _hold_if_asked(self, time_usec: int) -> None:
        args = self.args
        if args.hold_at is None or time_usec * 1e-6 < args.hold_at:
            return
        cue = Path(args.go_file + ".tmp")
        cue.write_text(str(time_usec))
        cue.replace(args.go_file + ".held")  # the test's cue, whole or not at all
        for _ in range(60_000):  # bounded: up to 60 s
            if os.path.exists(args.go_file):
                args.hold_at = None
                return
            time.sleep(0.001)
        raise SystemExit("px4 double: never told to go on")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--port", type=int, default=4560)
    p.add_argument("--airframe", required=True)
    p.add_argument("--rate", type=float, default=250.0, help="the simulator's HIL_SENSOR rate")
    p.add_argument("--arm-at", type=float, default=3.0)
    p.add_argument("--altitude", type=float, default=1.5)
    p.add_argument("--hold-at", type=float)
    p.add_argument("--go-file", default="")
    Px4Double(p.parse_args(argv)).run()


if __name__ == "__main__":
    main()
