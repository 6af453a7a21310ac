"""The SITL bridge: JSBSim behind MAVLink 2 over UDP, or TCP for PX4 (console script `fosmc-sitl`).

It speaks PX4's simulator protocol to the offboard controller on one socket and
ground-station telemetry on another (docs/mavlink.md lists every message, port
and rate). This module is the process; each job has its own module:

- `sitl.loop`: the clock, lockstep (the default: the bridge is the clock master) or
  real time (with a failsafe that cuts the motors when the controller goes silent);
- `sitl.hil`: the frames to the controller, every control tick, in two datagrams:
  first ODOMETRY (the ground truth in float32, which the controller uses), then
  HIL_STATE_QUATERNION, HIL_SENSOR and HIL_GPS (10 Hz); and the HIL_ACTUATOR_CONTROLS
  it answers with (motors in controls[0..3] in [0, 1], mode bit 128 = armed; motors
  stay at 0 until armed);
- `sitl.gcs`: ground stations (telemetry, PARAM_* and MAV_CMD_INJECT_FAILURE);
- `sitl.bridge_log`: bridge.csv, the counters and the lines on stderr.

Here: the wiring, the sockets' traffic, and the controller's one command,
MAV_CMD_DO_FLIGHTTERMINATION (param1 = 1), which it sends when it gives the flight up;
it ends the flight at once (exit code 5) instead of after the peer timeout.
"""

from __future__ import annotations

import json
import select
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import BRIDGE_COMPONENT_ID, BRIDGE_SYSTEM_ID, EXIT_CONFIG
from fosmc_link.protocol.lifetime import watch_parent
from fosmc_link.protocol.mavlink_tcp import TcpServerEndpoint
from fosmc_link.protocol.mavlink_udp import (
    LinkError,
    MavlinkEndpoint,
    peak_rss_mib,
    read_signing_key,
)
from fosmc_link.protocol.signing_state import refusal_lines
from fosmc_link.protocol.tlog import tlog_clock
from sitl.bridge_args import build_parser, config_from_args
from sitl.bridge_log import BridgeCounters, BridgeLog, say
from sitl.config import ConfigError, SimConfig
from sitl.faults import FaultError
from sitl.gcs import GroundStation, ack, targets_us
from sitl.hil import ControlSample, HilFrames, control_sample, streams_hil_state, truth_of
from sitl.impairment import LinkImpairment
from sitl.loop import CommandGate, run_lockstep, run_realtime
from sitl.sensors import SensorModel
from sitl.status import StatusSchedule

GCS_LOOK_S = 0.002  # wall time between looks at the ground-station socket while spinning


@dataclass
class Bridge:
    """The simulator process's parts, wired: the vehicle, the controller's socket and its
    frames (`hil`), the ground stations (`station`), the log; `run` hands them to the
    clock (sitl.loop)."""

    config: SimConfig
    tlog: BinaryIO | None = None
    csv: BinaryIO | None = None
    signing_key: bytes | None = None
    counters: BridgeCounters = field(default_factory=BridgeCounters)

    def __post_init__(self) -> None:
        cfg = self.config
        self.vehicle = cfg.build_vehicle()
        self.start_time_unix_us, clock = tlog_clock(cfg.start_time_unix_us, self._sim_usec)
        link = TcpServerEndpoint if cfg.sim_transport == "tcp" else MavlinkEndpoint
        self.sim = link(cfg.sim_bind, system_id=BRIDGE_SYSTEM_ID,
                        component_id=BRIDGE_COMPONENT_ID, tlog=self.tlog,
                        clock_usec=clock, signing_key=self.signing_key)
        self.gcs = MavlinkEndpoint(cfg.gcs_bind, system_id=BRIDGE_SYSTEM_ID,
                                   component_id=BRIDGE_COMPONENT_ID, remote=cfg.gcs_target,
                                   tlog=self.tlog, clock_usec=clock, signing_key=self.signing_key,
                                   share_with=self.sim)  # one sequence, one log order
        self.station = GroundStation(self.gcs, self.vehicle, self.counters, self.event,
                                     cfg.gcs_target, cfg.failure_injection_enabled)
        self.log = BridgeLog(self.csv, cfg.log_every_n_ticks)
        #: UDP with `sim_remote`: the peer waits for the bridge to speak first
        self.controller_addr: tuple[str, int] | None = cfg.sim_remote
        self.autopilot_id = cfg.autopilot_id
        self.lockstep_from_s: float | None = None  # free-running: when lockstep began
        self.latest: ControlSample | None = None
        self.failsafe = False
        self.events: list[str] = []
        self._pending_event = ""
        self.stopping = False  # a signal, or the controller's termination
        self.end: str | None = None  # how the flight ended (finish)
        self.terminated = False  # the controller sent MAV_CMD_DO_FLIGHTTERMINATION
        self._steps_per_tick = cfg.steps_per_tick  # read once: properties of the config
        self.impairment = LinkImpairment(cfg.link) if cfg.link.active else None
        self.gate = CommandGate(cfg, self.counters) \
            if cfg.mode == "realtime" or cfg.lockstep_newest else None
        self.spin_s = cfg.spin_wait_s if cfg.mode == "lockstep" else 0.0
        self._next_gcs_look = 0.0
        self.sim.spin_s = self.spin_s
        # the actuator frame reaches the tlog after the state datagram it is answered with
        self.sim.defer_received_log = True
        self.hil = HilFrames(self.sim.packer, cfg.px4_sensors, sensors=SensorModel(
            cfg, self.start_time_unix_us), odometry=cfg.send_odometry)
        self.status = StatusSchedule(self.sim)

    def _sim_usec(self) -> int:
        return round(self.vehicle.t_s * 1e6)

    def event(self, text: str) -> None:
        """Log `text` at the sim time: the summary's events, the next CSV row, stderr."""
        t = self.vehicle.t_s
        line = f"t={t:.3f}s {text}"
        self.events.append(line)
        self._pending_event = (self._pending_event + "; " if self._pending_event else "") + text
        say(line)

    # -- to the controller ---------------------------------------------------------
    def send_state(self, v: tuple[float, ...]) -> None:
        """Both datagrams of the state `v` (`JsbsimQuad.state_values`: the first tick,
        resends, real time)."""
        self.send_truth(round(v[0] * 1e6), truth_of(v))
        self.send_ground_truth(v)

    def send_truth(self, time_usec: int, truth: tuple[float, ...]) -> None:
        """The state datagram (ODOMETRY), the one the controller waits for."""
        if self.controller_addr is not None and self.hil.odometry:
            self._send_to_controller([self.hil.state_frame(time_usec, truth)])

    def send_ground_truth(self, v: tuple[float, ...]) -> None:
        """The second datagram: sent while the controller already works on the first."""
        if self.controller_addr is not None:
            self._send_to_controller(self.hil.ground_truth_frames(v))
            self.status.send_due(v, self.command_now()[1], self._send_to_controller)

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

    # -- from the controller -------------------------------------------------------
    def handle_sim(self, msgs: list, addr: tuple[str, int]) -> None:
        for m in msgs:
            try:
                self._handle_sim_message(m, addr)
            except (ValueError, TypeError, OverflowError, AttributeError):
                self.counters.malformed_messages += 1

    def _handle_sim_message(self, m, addr: tuple[str, int]) -> None:
        if (m.get_srcSystem(), m.get_srcComponent()) != self.autopilot_id:
            self.counters.wrong_system += 1
            return
        kind = m.get_type()
        if kind == "HEARTBEAT":
            if self.controller_addr != addr:
                self.controller_addr = addr
                say(f"controller at {addr[0]}:{addr[1]}")
        elif kind == "COMMAND_LONG":
            self._controller_command(m, addr)
        elif kind == "HIL_ACTUATOR_CONTROLS":
            self.counters.actuator_messages += 1
            sample = control_sample(m)
            if sample is None:
                self.counters.rejected_controls += 1
                return
            if self.gate is not None and not self.gate.admit(sample, self.latest, self._sim_usec()):
                return  # real time: older than the command held, or than command_timeout_s
            self.controller_addr = addr
            self.latest = sample
        else:
            self.counters.unknown_messages += 1

    def _controller_command(self, m, addr: tuple[str, int]) -> None:  # noqa: ANN001
        """The controller's one command: MAV_CMD_DO_FLIGHTTERMINATION with param1 = 1 (>= 0.5,
        as PX4 takes it) ends the flight (exit 5). Targeted and answered as a ground
        station's commands are; any other is UNSUPPORTED."""
        self.counters.commands += 1
        if not targets_us(m):
            self.counters.wrong_system += 1
            return
        if streams_hil_state(m):  # PX4 asks for the ground truth, which comes every tick
            ack(self.sim, m, mavlink2.MAV_RESULT_ACCEPTED, addr)
            return
        if m.command != mavlink2.MAV_CMD_DO_FLIGHTTERMINATION or not m.param1 >= 0.5:
            ack(self.sim, m, mavlink2.MAV_RESULT_UNSUPPORTED, addr)
            return
        ack(self.sim, m, mavlink2.MAV_RESULT_ACCEPTED, addr)
        if not self.terminated:
            self.terminated = True
            self.stopping = True
            self.event("flight terminated by the controller")

    def poll(self, timeout_s: float) -> int:
        """Wait up to `timeout_s` for traffic on either socket, handle one datagram each
        (impaired controller traffic once its delay is over); how many were read."""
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
                    self.station.handle(msgs, addr)
                else:
                    self._next_gcs_look = now + GCS_LOOK_S
            msgs, addr = self.sim.receive(min(timeout_s, self.spin_s))
            if addr is not None:
                self.handle_sim(msgs, addr)
                return 1
            timeout_s = max(0.0, timeout_s - self.spin_s)
        ready, _, _ = select.select([self.sim.sock, self.gcs.sock], [], [], max(0.0, timeout_s))
        n = 0
        for sock in ready:
            ep = self.sim if sock is self.sim.sock else self.gcs
            msgs, addr = ep.receive(0.0)
            if addr is None:
                continue
            n += 1
            if ep is self.gcs:
                self.station.handle(msgs, addr)
            elif imp is not None:
                imp.schedule(("in", msgs, addr), time.monotonic(), self.vehicle.t_s)
            else:
                self.handle_sim(msgs, addr)
        if imp is not None:
            self._release_impaired()
        return n

    # -- a tick ----------------------------------------------------------------------
    def stop(self, *_: object) -> None:
        self.stopping = True

    def command_now(self) -> tuple[tuple[float, ...], bool]:
        """The motors now (held, or 0 before arming and in failsafe), and whether they run."""
        if self.latest is None or not self.latest.armed or self.failsafe:
            return (0.0, 0.0, 0.0, 0.0), False
        return self.latest.motor_cmd, True

    def tick(self, state: tuple[float, ...], send_next: bool = False) -> tuple[float, ...]:
        """Advance one tick from the state `state` (state_values' floats) and return the new
        one; with `send_next` the new state goes out before this tick is logged, so the
        logging overlaps the controller's work (lockstep)."""
        cmd, armed = self.command_now()
        vehicle = self.vehicle
        vehicle.run_tick(cmd, self._steps_per_tick)
        # the sim link's traffic of the next tick (its state, the answer) goes to the tlog
        # when the log keeps that tick
        self.sim.log_traffic = self.log.keeps(self.log.ticks + 1)
        if send_next:  # the controller waits for these 13 floats only: send them first
            self.send_truth(self._sim_usec(), vehicle.plant.truth())
        new_state = vehicle.plant.state_values()
        if send_next:
            self.send_ground_truth(new_state)
        tick = vehicle.tick_values()
        if self.log.write(state, cmd, tick, armed, self.failsafe, self._pending_event):
            self._pending_event = ""
        self.station.send_telemetry(state, tick[0], armed)
        if send_next:  # the next tick's disturbance, while the controller works
            vehicle.prepare_tick(self._steps_per_tick)
        return new_state

    def finish(self, state: tuple[float, ...], *, interrupted: bool = False) -> None:
        """Tell the controller and the ground stations that the flight is over, and how:
        complete, terminated by the controller, or interrupted by a signal."""
        self.end = "terminated" if self.terminated else \
            "interrupted" if interrupted else "complete"
        text = f"flight {self.end} t={state[0]:.3f}"
        self.sim.log_traffic = True  # the end of the flight is always in the tlog
        if self.controller_addr is not None:
            self.sim.send([self.sim.mav.statustext_encode(mavlink2.MAV_SEVERITY_NOTICE,
                                                          text.encode())], self.controller_addr)
        self.station.statustext(text)
        self.event(text)

    def run(self) -> int:
        try:
            return run_lockstep(self) if self.config.mode == "lockstep" else run_realtime(self)
        finally:
            self.sim.flush_log()
            if self.csv is not None:
                self.csv.flush()
            if self.tlog is not None:
                self.tlog.flush()

    def summary(self) -> dict[str, Any]:
        free_run = {"lockstep_from_s": self.lockstep_from_s} \
            if self.config.free_run_until_command else {}  # free-running until then
        return free_run | {
            "end": self.end,  # complete, terminated, interrupted (None: never flew)
            "t_end_s": self.vehicle.t_s,
            "start_time_unix_us": self.start_time_unix_us,  # the tlog's stamps: this + t
            "ticks_logged": self.log.rows,
            "bridge": self.counters.as_dict(),
            "sim_link": self.sim.counters.as_dict(),
            "gcs_link": self.gcs.counters.as_dict(),
            "plant_clamped_commands": self.vehicle.plant.counters.clamped_commands,
            "link_impairment": None if self.impairment is None else self.impairment.counters,
            "realtime": self.gate.stats.as_dict()  # type: ignore[union-attr]
            if self.config.mode == "realtime" else None,
            "events": self.events,
            "peak_rss_mib": peak_rss_mib(),
        }

    def close(self) -> None:
        for line in refusal_lines({"controller link": self.sim.counters,  # a key mismatch
                                   "ground-station link": self.gcs.counters}):  # says so
            say(line)
        self.sim.close()
        self.gcs.close()
        self.vehicle.close()


def main(argv: list[str] | None = None) -> int:
    args = build_parser(__doc__).parse_args(argv)
    try:
        config = config_from_args(args)
        key = read_signing_key(args.key_file)
    except (ConfigError, LinkError, OSError, json.JSONDecodeError) as exc:
        say(f"error: {exc}")
        return EXIT_CONFIG
    tlog = args.tlog.open("wb") if args.tlog else None
    csv_fh = args.csv.open("wb") if args.csv else None
    try:
        bridge = Bridge(config, tlog=tlog, csv=csv_fh, signing_key=key)
    except (LinkError, ConfigError, FaultError) as exc:
        say(f"error: {exc}")
        return EXIT_CONFIG
    signal.signal(signal.SIGINT, bridge.stop)
    signal.signal(signal.SIGTERM, bridge.stop)
    try:
        watch_parent()  # started by a run: SIGTERM once the run is gone
    except ValueError as exc:
        say(f"error: {exc}")
        return EXIT_CONFIG
    if args.ports_file:
        tmp = args.ports_file.with_suffix(".tmp")
        tmp.write_text(json.dumps({"sim": bridge.sim.address[1], "gcs": bridge.gcs.address[1]}))
        tmp.replace(args.ports_file)  # atomic: a reader never sees half a file
    say(f"{config.mode}, physics {config.physics_hz} Hz, control {config.control_hz} Hz; "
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
