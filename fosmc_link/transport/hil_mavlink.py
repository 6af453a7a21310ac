"""The controller's end of the fosmc-sitl bridge's link: PX4's simulator (HIL) protocol
over UDP, MAVLink 2 (`VehicleLink` in transport.base is the contract it keeps)."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.control.frames import rotate_frd_to_ned
from fosmc_link.protocol.envelope import (
    ENVELOPE_TIMEOUT_S,
    envelope_breach,
    plausible,
)
from fosmc_link.protocol.ids import (
    BRIDGE_COMPONENT_ID,
    BRIDGE_SYSTEM_ID,
    CONTROLLER_COMPONENT_ID,
    CONTROLLER_SYSTEM_ID,
    LOCKSTEP_FLAG,
)
from fosmc_link.protocol.loss import envelope_loss
from fosmc_link.protocol.mavlink_udp import Address, LinkError, MavlinkEndpoint
from fosmc_link.protocol.state import StateSample
from fosmc_link.protocol.tlog import tlog_clock
from fosmc_link.transport.base import LinkLost, VehicleLost

ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
#: wall time without a state after which the refusals start over: more than twice the
#: lockstep bridge's 0.2 s resend, so that a stalled bridge's silence is never a refusal
REFUSALS_START_OVER_S = 0.5


class HilMavlinkLink:
    """The controller's end of the bridge's HIL link (UDP, MAVLink 2).

    A state is believed only when it is complete, finite and plausible, and when
    its time is the last one (a resend) or later by at most `max_gap_usec` (lost
    datagrams skip ticks in real time); everything else is dropped and counted. After a
    longer gap (a stalled bridge or link, in real time) the stream is believed again once
    it has resumed: a state later than the last believed one, following a state refused
    for its time alone by at most `max_gap_usec` (or resent), resynchronises the link
    (`resyncs`). A time older than the last believed one is never believed again. When every
    state for `envelope_timeout_s` of wall time was refused as implausible, and none
    accepted, `receive_state` raises VehicleLost instead of waiting for the peer timeout:
    in lockstep the bridge keeps resending the state it cannot get past. Those refused
    states must span the time: silence is not refusal, and after a silence longer than
    REFUSALS_START_OVER_S (a stalled bridge) the next refused state starts them over."""

    def __init__(self, bridge: Address, bind: Address = ("127.0.0.1", 0), *,
                 signing_key: bytes | None = None, tlog=None,
                 max_gap_usec: int = 1_000_000, spin_wait_s: float = 0.0,
                 envelope_timeout_s: float = ENVELOPE_TIMEOUT_S,
                 tlog_start_unix_us: int | None = None) -> None:
        # the tlog's stamps: the start on the wall clock (now when None) plus the sim time
        # of the last believed state (fosmc_link.protocol.tlog)
        self.tlog_start_unix_us, clock = tlog_clock(tlog_start_unix_us, lambda: self._last_usec)
        self.endpoint = MavlinkEndpoint(bind, system_id=CONTROLLER_SYSTEM_ID,
                                        component_id=CONTROLLER_COMPONENT_ID, remote=bridge,
                                        signing_key=signing_key, tlog=tlog, clock_usec=clock)
        self.bridge = bridge
        self.endpoint.spin_s = spin_wait_s
        self.finished = False
        self.interrupted = False
        self.final_text = ""
        self.wrong_system = 0
        self.unsupported_frames = 0  # ODOMETRY in frames we do not read (docs/mavlink.md)
        self.rejected_states = 0  # implausible values or an unexpected time
        self.max_gap_usec = max_gap_usec
        self.resyncs = 0  # times the stream was believed again after a longer gap
        self._past_gap_usec: int | None = None  # the last state refused for its time alone
        self.envelope_timeout_s = envelope_timeout_s
        # since when (monotonic) every state was refused as implausible, the last such
        # refusal, and the first one
        self._implausible_since: float | None = None
        self._implausible_last = 0.0
        self._implausible_first = ""
        self._implausible_record: dict | None = None  # the same, as a loss record
        self._accepted_usec: int | None = None
        self._last_usec = 0
        self._pending: StateSample | None = None
        mav = self.endpoint.mav
        self._heartbeat = mav.heartbeat_encode(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                                               mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                               mavlink2.MAV_STATE_ACTIVE)
        self._actuators = self.endpoint.packer(
            mavlink2.MAVLink_hil_actuator_controls_message).require_wire_order(
            ("time_usec", "flags", *(f"controls[{i}]" for i in range(16)), "mode"))
        # controls[4..15] unused and the mode byte: packed once per armed state
        self._actuator_frames = {armed: self._actuators.with_fixed_tail(
            (0.0,) * 12 + (ARMED if armed else 0,)) for armed in (False, True)}

    def _heartbeat_now(self) -> None:
        self.endpoint.send([self._heartbeat])

    def _read(self, timeout_s: float) -> StateSample | None:
        msgs, addr = self.endpoint.receive(timeout_s)
        if addr is None:
            return None
        odometry = None
        for m in msgs:
            if m.get_srcSystem() != BRIDGE_SYSTEM_ID:
                self.wrong_system += 1
                continue
            kind = m.get_type()
            if kind == "ODOMETRY":
                odometry = m
            elif kind == "STATUSTEXT" and str(m.text).startswith(
                    ("flight complete", "flight interrupted")):
                self.finished = True
                self.interrupted = str(m.text).startswith("flight interrupted")
                self.final_text = str(m.text)
        if odometry is None:
            return None
        m = odometry
        if m.frame_id != mavlink2.MAV_FRAME_LOCAL_NED or m.child_frame_id not in (
                mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD):
            self.unsupported_frames += 1
            return None
        t_usec = m.time_usec
        pos, quat = (m.x, m.y, m.z), tuple(m.q)
        vel, rates = (m.vx, m.vy, m.vz), (m.rollspeed, m.pitchspeed, m.yawspeed)
        if not plausible(pos, vel, quat, rates):
            self.rejected_states += 1
            now, last = time.monotonic(), self._implausible_last
            self._implausible_last = now
            if self._implausible_since is None or now - last > REFUSALS_START_OVER_S:
                self._implausible_since = now
                self._implausible_first = envelope_breach(t_usec, pos, vel, quat, rates)
                self._implausible_record = envelope_loss(t_usec, pos, vel, quat, rates)
            return None
        if m.child_frame_id == mavlink2.MAV_FRAME_BODY_FRD:  # as older PX4 sends it: into NED
            vel = rotate_frd_to_ned(quat, vel)
        last = self._accepted_usec
        if last is not None and not last <= t_usec <= last + self.max_gap_usec and \
                not self._resumed(t_usec, last):
            self.rejected_states += 1
            return None
        self._past_gap_usec = None
        self._accepted_usec = t_usec
        self._last_usec = t_usec
        self._implausible_since = None
        return StateSample(t_usec, pos, vel, quat, rates)  # type: ignore[arg-type]

    def _resumed(self, t_usec: int, last_usec: int) -> bool:
        """Whether a state past the gap continues the one refused before it, later than
        the last believed state: the stream has resumed."""
        before, self._past_gap_usec = self._past_gap_usec, t_usec
        if t_usec > last_usec and before is not None and \
                before <= t_usec <= before + self.max_gap_usec:
            self.resyncs += 1
            return True
        return False

    def wait_for_vehicle(self, timeout_s: float) -> None:
        """Send HEARTBEATs until the bridge answers with a state; LinkLost after `timeout_s`."""
        start = time.monotonic()
        here = self.endpoint.address
        print(f"fosmc-link: waiting for the bridge at udp {self.bridge[0]}:{self.bridge[1]} "
              f"(ODOMETRY), from udp {here[0]}:{here[1]}", file=sys.stderr,
              flush=True)
        while True:
            self._heartbeat_now()
            sample = self._read(0.25)
            if sample is not None:
                self._pending = sample
                return
            if time.monotonic() - start > timeout_s:
                raise LinkLost(f"no state from the bridge at {self.bridge[0]}:{self.bridge[1]} "
                               f"after {timeout_s:g} s")

    def receive_state(self, timeout_s: float) -> StateSample | None:
        """The next state; None when the bridge said the flight is complete.
        LinkLost when nothing arrives for `timeout_s`."""
        if self._pending is not None:
            sample, self._pending = self._pending, None
            return sample
        deadline = time.monotonic() + timeout_s
        next_hb = time.monotonic() + 1.0
        refused = self.rejected_states + self.unsupported_frames
        while True:
            now = time.monotonic()
            if now >= deadline:
                refused = self.rejected_states + self.unsupported_frames - refused
                if refused:  # it talked, but nothing it sent could be flown on
                    raise LinkLost(
                        f"no usable state from the bridge at {self.bridge[0]}:{self.bridge[1]} "
                        f"for {timeout_s:g} s: {refused} states refused (implausible, out of "
                        "time order or in an unsupported frame)")
                raise LinkLost(f"the bridge at {self.bridge[0]}:{self.bridge[1]} has been "
                               f"silent for {timeout_s:g} s")
            sample = self._read(min(deadline - now, 0.5))
            if self.finished:
                return None
            if sample is not None:
                return sample
            since = self._implausible_since
            if since is not None and self._implausible_last - since >= self.envelope_timeout_s:
                waited = f"every state since was refused ({self.envelope_timeout_s:g} s)"
                record = self._implausible_record
                if record is not None:
                    record = {**record, "detail": f"{record['detail']}; {waited}"}
                raise VehicleLost(f"{self._implausible_first}; {waited}", record)
            if time.monotonic() >= next_hb:  # keep the bridge's view of us fresh
                next_hb += 1.0
                self._heartbeat_now()

    def terminate_flight(self) -> None:
        """Tell the bridge this controller gives the flight up (MAV_CMD_DO_FLIGHTTERMINATION,
        param1 = 1, as PX4 takes it): the bridge ends the flight at once instead of waiting
        for its peer timeout. Best effort: a lost datagram leaves the bridge to that
        timeout."""
        cmd = self.endpoint.mav.command_long_encode(
            BRIDGE_SYSTEM_ID, BRIDGE_COMPONENT_ID, mavlink2.MAV_CMD_DO_FLIGHTTERMINATION, 0,
            1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        try:
            self.endpoint.send([cmd])
        except LinkError:
            pass

    def send_motors(self, time_usec: int, motor_cmd: Sequence[float] | np.ndarray,
                    armed: bool) -> None:
        c0, c1, c2, c3 = motor_cmd.tolist() if isinstance(motor_cmd, np.ndarray) else motor_cmd
        frame = self._actuator_frames[bool(armed)](time_usec, LOCKSTEP_FLAG, c0, c1, c2, c3)
        self.endpoint.send_frames([frame])

    def counters(self) -> dict[str, int]:
        return {**self.endpoint.counters.as_dict(), "wrong_system": self.wrong_system,
                "unsupported_frames": self.unsupported_frames,
                "rejected_states": self.rejected_states, "resyncs": self.resyncs}

    def close(self) -> None:
        self.endpoint.close()
