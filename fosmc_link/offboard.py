"""The offboard controller process (`fosmc-link control`).

It waits for the bridge, arms, and flies: for every state it receives it runs the
controller once and answers with HIL_ACTUATOR_CONTROLS stamped with that state's
time. A state sent again (the bridge resends when a reply was lost) gets the same
answer again, so the controller steps exactly once per tick and a lockstep flight
is deterministic. It logs its internals per tick (CSV) and prints a summary at the
end of the flight and on Ctrl-C.

Exit codes: 0 flight complete; 2 bad configuration; 3 the bridge went silent;
4 too many non-finite states; 5 the vehicle is lost: it left the link's envelope, or a
rule of its loss monitor held after a tick (crash, flip, flyaway;
fosmc_link.protocol.loss); the bridge is told to end the flight,
MAV_CMD_DO_FLIGHTTERMINATION; 130 interrupted (a signal here, or the bridge said a signal
ended its flight).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from fosmc_link.control.base import OUTPUT_VALUES, Controller, NonFiniteStateError, output_values
from fosmc_link.control.frames import state_values_from_truth, vehicle_state_from_values
from fosmc_link.control.registry import SpecError, build_controller, build_trajectory
from fosmc_link.control.trajectories import Trajectory, flat_output
from fosmc_link.protocol.bounds import UPPER_BOUNDS
from fosmc_link.protocol.csvfloats import format_row, require_binary
from fosmc_link.protocol.ids import (
    EXIT_CONFIG,
    EXIT_INTERRUPTED,
    EXIT_LINK_LOST,
    EXIT_NONFINITE,
    EXIT_OK,
    EXIT_VEHICLE_LOST,
)
from fosmc_link.protocol.lifetime import watch_parent
from fosmc_link.protocol.logs import CONTROLLER_COLUMNS, column_names
from fosmc_link.protocol.loss import LossMonitor, loss_line, loss_record, monitor_from_config
from fosmc_link.protocol.mavlink_udp import LinkError, peak_rss_mib, read_signing_key
from fosmc_link.protocol.signing_state import refusal_line
from fosmc_link.protocol.state import float32_command
from fosmc_link.transport.base import LinkLost, VehicleLink, VehicleLost
from fosmc_link.transport.hil_mavlink import HilMavlinkLink

MAX_NONFINITE = 25  # consecutive bad states before the controller disarms and exits



def _say(msg: str) -> None:
    print(f"fosmc-link: {msg}", file=sys.stderr, flush=True)


# where controller_row_values finds CONTROLLER_COLUMNS' output fields in output_values
_ATT, _U_DEMAND, _U_ACHIEVED, _CMD = (OUTPUT_VALUES[k] for k in (
    "attitude_ref_rad", "u_demand", "u_achieved", "motor_cmd"))
_SATURATED, _TILT = OUTPUT_VALUES["saturated"], OUTPUT_VALUES["tilt_limited"]
_S_TO_DIST_HAT = slice(OUTPUT_VALUES["s"].start, OUTPUT_VALUES["dist_hat"].stop)  # s, f^, d^


def controller_row_values(state: tuple[float, ...], ref_position_m: list[float],
                          ref_yaw_rad: float, out: tuple) -> tuple:
    """One CSV row (CONTROLLER_COLUMNS) from floats: the state's 16 (`frames.state_values`;
    the row takes time, position, velocity and Euler angles), the reference's position and
    yaw, and the step's output as `controller.output_values` flattens it (a controller's
    ControlOutput record goes through output_values first)."""
    return (*state[0:10], *ref_position_m, ref_yaw_rad, *out[_ATT], *out[_U_DEMAND],
            *out[_U_ACHIEVED], *out[_CMD], float(out[_SATURATED]), float(out[_TILT]),
            *out[_S_TO_DIST_HAT])


@dataclass
class OffboardStats:
    ticks: int = 0
    resent_states: int = 0
    nonfinite_states: int = 0
    saturated_ticks: int = 0
    wall_s: float = 0.0
    t_end_s: float = 0.0
    max_position_error_m: float = 0.0
    sum_sq_error: float = 0.0
    exit_reason: str = ""
    vehicle_lost: dict[str, Any] | None = None  # the loss record (protocol.loss)

    def summary(self) -> dict[str, Any]:
        rms = (self.sum_sq_error / self.ticks) ** 0.5 if self.ticks else float("nan")
        return {"ticks": self.ticks, "t_end_s": self.t_end_s, "wall_s": self.wall_s,
                "real_time_factor": self.t_end_s / self.wall_s if self.wall_s else None,
                "rms_position_error_m": rms, "max_position_error_m": self.max_position_error_m,
                "saturated_ticks": self.saturated_ticks, "resent_states": self.resent_states,
                "nonfinite_states": self.nonfinite_states, "exit": self.exit_reason,
                "vehicle_lost": self.vehicle_lost}


class _Interrupted(Exception):
    """A signal while the controller waited for the bridge."""


class Offboard:
    def __init__(self, controller: Controller, trajectory: Trajectory, link: VehicleLink,
                 log: BinaryIO | None = None, peer_timeout_s: float = 5.0,
                 loss: LossMonitor | None = None, log_every_n_ticks: int = 1) -> None:
        self.controller = controller
        self.loss = loss
        self.trajectory = trajectory
        self.link = link
        self.log = log
        #: the log keeps the state of tick k (time k * dt) when k % this == 0, as the bridge's
        self.log_every_n_ticks = log_every_n_ticks
        self.peer_timeout_s = peer_timeout_s
        self.stats = OffboardStats()
        self._stop = False
        self._waiting = False  # in a wait for the bridge: a signal ends it at once
        require_binary(log, "the controller's")
        if log is not None:
            log.write(",".join(column_names(CONTROLLER_COLUMNS)).encode() + b"\n")

    def stop(self, *_: object) -> None:
        """SIGINT and SIGTERM: the flight ends after this tick, or at once while the
        controller waits for the bridge (which can take up to the peer timeout)."""
        self._stop = True
        if self._waiting:
            raise _Interrupted

    def _lose(self, record: dict[str, Any]) -> int:
        """End a flight whose vehicle is lost: say why, and tell the bridge (it need not
        wait for its peer timeout)."""
        self.stats.vehicle_lost = record
        self.stats.exit_reason = loss_line(record)
        _say(self.stats.exit_reason)
        terminate = getattr(self.link, "terminate_flight", None)
        if terminate is not None:
            terminate()
        return EXIT_VEHICLE_LOST

    def _keeps(self, time_usec: int, tick_usec: int) -> bool:
        """Whether the log keeps this tick (one in log_every_n_ticks, as the bridge's)."""
        every = self.log_every_n_ticks
        return every == 1 or round(time_usec / tick_usec) % every == 0

    def _flight_over(self) -> int:
        """The bridge said its flight is over: complete, or ended by a signal."""
        if self.link.interrupted:
            self.stats.exit_reason = "interrupted (the bridge's flight)"
            return EXIT_INTERRUPTED
        self.stats.exit_reason = "flight complete"
        return EXIT_OK

    def run(self) -> int:
        """Fly until the bridge ends the flight, a signal, a lost link or vehicle; the
        process's exit code."""
        try:
            return self._fly()
        except _Interrupted:
            self.stats.exit_reason = "interrupted while waiting for the bridge"
            return EXIT_INTERRUPTED

    def _fly(self) -> int:
        stats = self.stats
        self.controller.reset()
        last_usec: int | None = None
        last_cmd: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        armed = True
        bad_run = 0
        # lockstep makes the next state's time known: its reference is computed while the
        # bridge steps the physics, off the critical path
        tick_usec = round(self.controller.dt_s * 1e6)
        next_usec: int | None = None
        next_ref: tuple[float, ...] | None = None  # Trajectory.values' 18 floats
        # a controller that can give its motor commands before its full record (FOSMC)
        command = getattr(self.controller, "command_values", None)
        if command is not None and not hasattr(self.controller, "last_output_values"):
            command = None
        monitor = self.loss
        if monitor is not None:
            monitor.reset()
        start = time.perf_counter()
        try:
            self._waiting = True
            self.link.wait_for_vehicle(self.peer_timeout_s)
            while not self._stop:
                self._waiting = True
                sample = self.link.receive_state(self.peer_timeout_s)
                self._waiting = False
                if sample is None:
                    return self._flight_over()
                if sample.time_usec == last_usec:  # the bridge resent: answer the same
                    stats.resent_states += 1
                    self.link.send_motors(sample.time_usec, last_cmd, armed)
                    continue
                values = state_values_from_truth(sample.time_usec, sample.position_ned_m,
                                                 sample.velocity_ned_m_s,
                                                 sample.quaternion_wxyz,
                                                 sample.body_rate_frd_rad_s)
                ref = next_ref if sample.time_usec == next_usec else \
                    self.trajectory.values(values[0])
                try:
                    if command is not None:  # motors first, then the log, from floats
                        wire_cmd = float32_command(command(values, ref))
                        self.link.send_motors(sample.time_usec, wire_cmd, armed)
                        out = self.controller.last_output_values()  # type: ignore[attr-defined]
                    else:
                        record = self.controller.update(vehicle_state_from_values(values),
                                                        flat_output(ref))
                        wire_cmd = float32_command(record.motor_cmd.tolist())
                        self.link.send_motors(sample.time_usec, wire_cmd, armed)
                        out = output_values(record)
                except NonFiniteStateError:
                    stats.nonfinite_states += 1
                    bad_run += 1
                    if bad_run >= MAX_NONFINITE:
                        self.link.send_motors(sample.time_usec, np.zeros(4), False)
                        stats.exit_reason = f"{bad_run} non-finite states in a row: disarmed"
                        return EXIT_NONFINITE
                    self.link.send_motors(sample.time_usec, last_cmd, armed)  # hold
                    last_usec = sample.time_usec
                    continue
                bad_run = 0
                last_cmd = wire_cmd  # what the wire carried
                last_usec = sample.time_usec
                stats.ticks += 1
                stats.t_end_s = values[0]
                stats.saturated_ticks += int(out[_SATURATED])
                ref_position = ref[0:3]
                err = math.dist(values[1:4], ref_position)
                stats.sum_sq_error += err * err
                stats.max_position_error_m = max(stats.max_position_error_m, err)
                if self.log is not None and self._keeps(sample.time_usec, tick_usec):
                    self.log.write(format_row(controller_row_values(  # exact numbers
                        values, ref_position, ref[15], out)) + b"\n")
                if monitor is not None:  # after the row: the log holds the tick it saw
                    lost = monitor.update(values[0], values[1:4], values[4:7], values[7:10],
                                          ref_position)
                    if lost is not None:
                        return self._lose(lost)
                next_usec = sample.time_usec + tick_usec
                next_ref = self.trajectory.values(next_usec * 1e-6)
            stats.exit_reason = "interrupted"
            return EXIT_INTERRUPTED
        except LinkLost as exc:
            stats.exit_reason = str(exc)
            _say(f"error: {exc}")
            return EXIT_LINK_LOST
        except VehicleLost as exc:
            return self._lose(exc.record or loss_record("envelope", stats.t_end_s, str(exc)))
        finally:
            self._waiting = False
            stats.wall_s = time.perf_counter() - start
            if self.log is not None:
                self.log.flush()


def load_config(path: Path | None, overrides: dict[str, Any]) -> dict[str, Any]:
    cfg: dict[str, Any] = {"controller": {"kind": "fosmc", "preset": "tuned"},
                           "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 2.0]},
                           "control_hz": 250}
    if path is not None:
        cfg.update(json.loads(path.read_text()))
    cfg.update({k: v for k, v in overrides.items() if v is not None})
    unknown = sorted(set(cfg) - {"controller", "trajectory", "control_hz", "peer_timeout_s",
                                 "loss", "log_every_n_ticks"})
    if unknown:
        raise SpecError(f"controller config: unknown key(s) {unknown}")
    every = cfg.setdefault("log_every_n_ticks", 1)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise SpecError(f"controller config: key 'log_every_n_ticks' must be an integer >= 1, "
                        f"got {every!r}")
    return cfg


def bridge_port_from_file(path: Path, timeout_s: float) -> int:
    """The controller port in the JSON a bridge's --ports-file writes (atomically, once
    bound), waited for up to `timeout_s`; LinkLost if it does not appear."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            ports = json.loads(path.read_text())
        except FileNotFoundError:
            if time.monotonic() > deadline:
                raise LinkLost(f"no bridge ports file {path} after {timeout_s:g} s") from None
            time.sleep(0.002)
            continue
        if not isinstance(ports, dict) or not isinstance(ports.get("sim"), int):
            raise LinkError(f"{path} does not name the bridge's port ('sim'): {ports!r}")
        return ports["sim"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, help="controller config (JSON): controller, "
                   "trajectory, control_hz")
    p.add_argument("--bridge", default="127.0.0.1:14560", help="bridge address host:port "
                   "(default 127.0.0.1:14560)")
    p.add_argument("--bridge-ports-file", type=Path, help="instead of --bridge: the JSON the "
                   "bridge's --ports-file writes on 127.0.0.1, waited for up to --peer-timeout "
                   "once this process is ready (so both processes can start at once)")
    p.add_argument("--control-hz", type=int, help="control rate (default 250)")
    p.add_argument("--log", type=Path, help="write the controller's time series (CSV)")
    p.add_argument("--tlog", type=Path, help="write a MAVLink telemetry log")
    p.add_argument("--summary", type=Path, help="write the summary as JSON at exit")
    p.add_argument("--peer-timeout", type=_seconds(low_s=0.0, zero=False), default=5.0,
                   help="seconds of bridge silence before giving up (default 5)")
    p.add_argument("--key-file", help="MAVLink 2 signing key file (or $FOSMC_MAVLINK_KEY)")
    p.add_argument("--spin-wait", type=_seconds(low_s=0.0, zero=True), default=0.002,
                   help="poll the socket this many seconds before blocking (default 0.002: "
                   "faster lockstep on small machines; polling stops by itself while the "
                   "bridge's states come slower than that, as in real time; 0: never poll)")


def _seconds(*, low_s: float, zero: bool) -> Any:
    """An argparse type: a finite number of seconds, above `low_s` (or equal if `zero`), at
    most the peer timeout's bound (protocol.bounds); nan and inf (which float() takes) are
    refused with the bound."""
    high_s = UPPER_BOUNDS["peer_timeout_s"]

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
        if not math.isfinite(v) or v < low_s or (v == low_s and not zero) or v > high_s:
            bound = ">=" if zero else ">"
            raise argparse.ArgumentTypeError(
                f"must be {bound} {low_s:g} s and <= {high_s:g} s, got {text!r}")
        return v

    return parse


def control_main(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, {"control_hz": args.control_hz})
        controller = build_controller(cfg["controller"], int(cfg["control_hz"]))
        trajectory = build_trajectory(cfg["trajectory"])
        # a mission gives its monitor (or null); a config without one: no ground is known
        loss = monitor_from_config(cfg.get("loss", {}), "controller config")
        if args.bridge_ports_file is not None:  # built first: the bridge starts meanwhile
            host, port = "127.0.0.1", bridge_port_from_file(args.bridge_ports_file,
                                                             args.peer_timeout)
        else:
            host, _, port = args.bridge.rpartition(":")
        key = read_signing_key(args.key_file)
        tlog = args.tlog.open("wb") if args.tlog else None
        link = HilMavlinkLink((host or "127.0.0.1", int(port)), signing_key=key, tlog=tlog,
                              spin_wait_s=args.spin_wait)
    except LinkLost as exc:
        _say(f"error: {exc}")
        return EXIT_LINK_LOST
    except (SpecError, ValueError, OSError, LinkError, json.JSONDecodeError) as exc:
        _say(f"error: {exc}")
        return EXIT_CONFIG
    log = args.log.open("wb") if args.log else None
    off = Offboard(controller, trajectory, link, log, args.peer_timeout, loss,
                   cfg["log_every_n_ticks"])
    signal.signal(signal.SIGINT, off.stop)
    signal.signal(signal.SIGTERM, off.stop)
    try:
        watch_parent()  # started by a run: SIGTERM once the run is gone
    except ValueError as exc:
        _say(f"error: {exc}")
        return EXIT_CONFIG
    code = off.run()
    if line := refusal_line(link.endpoint.counters):
        _say(line)
    elif key is not None and code == EXIT_LINK_LOST and \
            not link.endpoint.counters.datagrams_received:
        _say("signed link, and nothing came back: a bridge with another key (or none) refuses "
             "every frame sent to it (its log counts them as bad signatures or unsigned)")
    summary = off.stats.summary()
    summary["controller"] = controller.name
    summary["link"] = link.counters()
    summary["bind"] = list(link.endpoint.address)
    summary["spin_wait_s"] = link.endpoint.spin_s
    summary["peak_rss_mib"] = peak_rss_mib()
    _say(f"{summary['exit']}: {summary['ticks']} ticks, t = {summary['t_end_s']:.3f} s, "
         f"RMS error {summary['rms_position_error_m']:.4f} m, "
         f"max {summary['max_position_error_m']:.4f} m")
    if args.summary:
        args.summary.write_text(json.dumps(summary, indent=2))
    link.close()
    for fh in (log, tlog):
        if fh is not None:
            fh.close()
    return code
