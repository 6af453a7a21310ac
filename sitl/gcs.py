"""The bridge's ground-station microservices, as PX4 answers them: telemetry, parameters,
commands, an empty mission, TIMESYNC and PING.

To ground stations (`gcs_target`, and up to `MAX_PEERS` that sent a HEARTBEAT, each until
`PEER_SILENCE_S` of silence; the most silent makes room for a new one): the telemetry of
`sitl.gcs_telemetry` at its periods in simulation time, and STATUSTEXT. From them:
PARAM_REQUEST_LIST/READ and PARAM_SET (answered with PARAM_VALUE, or PARAM_ERROR for a
name the bridge does not have; SET passes the fault gate of `sitl.gcs_params`),
COMMAND_LONG, COMMAND_INT and SET_MODE (answered with COMMAND_ACK, `sitl.gcs_commands`),
MISSION_REQUEST_LIST (MISSION_COUNT 0, whatever the mission type), MISSION_CLEAR_ALL
(MISSION_ACK accepted), TIMESYNC (tc1 = now in simulation time, ns) and PING requests
(answered with the same PING, to the sender).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters, say
from sitl.gcs_commands import (
    Address,
    ack,
    command,
    set_mode_message,
    targets_our_component,
    targets_us,
)
from sitl.gcs_params import (
    FAILURE_TYPES,
    READ_ONLY_PARAMS,
    FaultParameters,
    param_id,
    param_values,
    set_value,
)
from sitl.gcs_telemetry import GCS_PERIODS_S, Telemetry
from sitl.vehicle import SimulatedVehicle

__all__ = ["FAILURE_TYPES", "GCS_PERIODS_S", "MAX_PEERS", "PEER_SILENCE_S", "FaultParameters",
           "GroundStation", "ack", "targets_us"]

MAX_PEERS = 8  # ground stations heard (gcs_target aside): telemetry is sent to each
PEER_SILENCE_S = 5.0  # wall time without a message after which a ground station is dropped
_PARAM_BURST = 8  # PARAM_VALUEs per datagram


class GroundStation:
    """The ground-station socket's services; events go to `event` (the bridge's log)."""

    def __init__(self, link: MavlinkEndpoint, vehicle: SimulatedVehicle,
                 counters: BridgeCounters, event: Callable[[str], None],
                 target: Address | None, failure_enabled: bool) -> None:
        self.link = link
        self.vehicle = vehicle
        self.counters = counters
        self.event = event
        self.target = target
        #: the ground stations heard, by the wall time (monotonic) each last sent a message
        self.heard: dict[Address, float] = {}
        #: where telemetry goes: `target`, then `heard`; made by `_update_peers` alone
        self.peers: tuple[Address, ...] = ()
        self._update_peers()
        self.params = FaultParameters(vehicle, failure_enabled, self._note)
        self.telemetry = Telemetry(link.mav, vehicle)
        self.armed = False  # the motors run (the controller armed, no failsafe)
        #: the newest state and motors telemetry was sent of (None: none yet)
        self._last: tuple[tuple[float, ...], Sequence[float]] | None = None
        self._handlers: dict[str, Callable[[Any, Address], None]] = {
            "PARAM_REQUEST_LIST": self._param_request_list,
            "PARAM_REQUEST_READ": self._param_request_read,
            "PARAM_SET": self._param_set,
            "COMMAND_LONG": lambda m, addr: command(self, m, addr),
            "COMMAND_INT": lambda m, addr: command(self, m, addr),
            "SET_MODE": lambda m, addr: set_mode_message(self, m, addr),
            "MISSION_REQUEST_LIST": self._mission_request_list,
            "MISSION_CLEAR_ALL": self._mission_clear_all,
            "TIMESYNC": self._timesync,
            "PING": self._ping,
        }

    def heartbeat_now(self) -> None:
        """Send HEARTBEAT with the next telemetry, whatever its period says."""
        self.telemetry.send_now("HEARTBEAT")

    # -- telemetry ---------------------------------------------------------------
    def send_telemetry(self, v: tuple[float, ...], motors_out: Sequence[float],
                       armed: bool) -> None:
        """Telemetry that is due at the state `v` (JsbsimQuad.state_values' floats), with the
        motors after faults and whether the motors run (armed, no failsafe)."""
        self.armed, self._last = armed, (v, motors_out)  # what a request is answered with
        if not self.peers:
            return
        due = self.telemetry.due(v[0])
        if due:
            self._send_to_peers([self.telemetry.encode(k, v, motors_out, armed) for k in due])

    def message_now(self, k: str) -> Any:
        """Message `k` of the vehicle now, as a ground station asks for it."""
        if self._last is None:
            self._last = (self.vehicle.plant.state_values(), (0.0,) * 4)
        v, motors_out = self._last
        return self.telemetry.encode(k, v, motors_out, self.armed)

    def _send_to_peers(self, msgs: list) -> None:
        """Pack `msgs` once and send the frames to every ground station still heard."""
        if self.heard:
            self._forget_silent(time.monotonic())
        if not self.peers:
            return
        frames = [self.link.pack(m) for m in msgs]
        for peer in self.peers:
            self.link.send_frames(frames, peer)

    def _forget_silent(self, now: float) -> None:
        silent = [a for a, last in self.heard.items() if now - last > PEER_SILENCE_S]
        for addr in silent:
            del self.heard[addr]
        if silent:
            self._update_peers()

    def _hear(self, addr: Address) -> None:
        """A message from `addr`: a new ground station once it sent a HEARTBEAT (the most
        silent one makes room when MAX_PEERS are heard), or a known one heard again."""
        if addr == self.target:  # always a peer
            return
        if addr not in self.heard:
            if len(self.heard) >= MAX_PEERS:
                del self.heard[min(self.heard, key=self.heard.__getitem__)]
            say(f"ground station at {addr[0]}:{addr[1]}")
        self.heard[addr] = time.monotonic()
        self._update_peers()

    def _update_peers(self) -> None:
        target = () if self.target is None else (self.target,)
        self.peers = (*target, *self.heard)

    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        self._send_to_peers([self.link.mav.statustext_encode(severity, text.encode()[:50])])

    # -- from ground stations ----------------------------------------------------
    def handle(self, msgs: list, addr: Address) -> None:
        for m in msgs:
            try:
                self._handle_message(m, addr)
            except (ValueError, TypeError, OverflowError, UnicodeDecodeError, AttributeError):
                self.counters.malformed_messages += 1

    def _handle_message(self, m: Any, addr: Address) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT" or addr in self.heard:
            self._hear(addr)
        if kind == "HEARTBEAT":
            return
        handler = self._handlers.get(kind)
        if handler is None:
            self.counters.unknown_messages += 1
        else:
            handler(m, addr)

    def _for_us(self, m: Any) -> bool:
        """A PARAM_* or MISSION_* message for this system and component (or all), as PX4
        takes them; another is counted and left unanswered."""
        if targets_us(m) and targets_our_component(m):
            return True
        self.counters.wrong_system += 1
        return False

    # -- parameters --------------------------------------------------------------
    def _send_params(self, msgs: list, addr: Address) -> None:
        for start in range(0, len(msgs), _PARAM_BURST):  # a few per datagram
            self.link.send(msgs[start:start + _PARAM_BURST], addr)

    def _param_error(self, m: Any, name: str, index: int, addr: Address) -> None:
        """PARAM_ERROR MAV_PARAM_ERROR_DOES_NOT_EXIST, as PX4 answers a name or index it
        does not have (so a client's queue moves on)."""
        self.link.send([self.link.mav.param_error_encode(
            m.get_srcSystem(), m.get_srcComponent(), name.encode(), index,
            mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST)], addr)

    def param_table(self) -> dict[str, float]:
        """Every parameter and its value: the fault gate's, then the read-only ones."""
        return {**self.params.values, **READ_ONLY_PARAMS}

    def _param_request_list(self, m: Any, addr: Address) -> None:
        if self._for_us(m):
            self._send_params(param_values(self.link.mav, self.param_table()), addr)

    def _param_request_read(self, m: Any, addr: Address) -> None:
        """PARAM_REQUEST_READ: by index when it is 0 or more, else by name."""
        if not self._for_us(m):
            return
        name, index = param_id(m), m.param_index
        msgs = param_values(self.link.mav, self.param_table(), name, index)
        if msgs:
            self._send_params(msgs, addr)
        else:
            self._param_error(m, "" if index >= 0 else name, max(index, -1), addr)

    def _note(self, text: str, detail: str) -> None:
        """A fault replaced or ended by another: the bridge's log (with the faults it was
        about) and the ground stations."""
        self.event(f"{text} ({detail})")
        self.statustext(text, mavlink2.MAV_SEVERITY_WARNING)

    def _param_set(self, m: Any, addr: Address) -> None:
        """PARAM_SET through the fault gate: PARAM_VALUE with the value held (the old one if
        refused, with a STATUSTEXT of why); PARAM_ERROR for a name the bridge lacks."""
        if not self._for_us(m):
            return
        name = param_id(m)
        value = set_value(m)
        error = "read-only" if name in READ_ONLY_PARAMS \
            else self.params.set(name, value, self.vehicle.t_s)
        self.counters.params_set += 1
        if error:
            self.event(f"PARAM_SET {name} refused: {error}")
            self.statustext(f"param {name}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
        else:
            self.event(f"PARAM_SET {name} = {value:g}")
        msgs = param_values(self.link.mav, self.param_table(), name)
        if msgs:
            self._send_params(msgs, addr)
        else:
            self._param_error(m, name, -1, addr)

    # -- mission, time -----------------------------------------------------------
    def _mission_request_list(self, m: Any, addr: Address) -> None:
        """The mission (and the fence and rally points): empty, MISSION_COUNT 0."""
        if self._for_us(m):
            self.link.send([self.link.mav.mission_count_encode(
                m.get_srcSystem(), m.get_srcComponent(), 0, m.mission_type)], addr)

    def _mission_clear_all(self, m: Any, addr: Address) -> None:
        if self._for_us(m):
            self.link.send([self.link.mav.mission_ack_encode(
                m.get_srcSystem(), m.get_srcComponent(), mavlink2.MAV_MISSION_ACCEPTED,
                m.mission_type)], addr)

    def _timesync(self, m: Any, addr: Address) -> None:
        """A TIMESYNC request (tc1 = 0) is answered with tc1 = now (simulation time, ns, the
        clock the telemetry is stamped with) and the request's ts1."""
        if m.tc1 == 0:
            reply = self.link.mav.timesync_encode(round(self.vehicle.t_s * 1e9), m.ts1)
            if hasattr(reply, "target_system"):  # MAVLink 2 extensions, when the dialect has them
                reply.target_system, reply.target_component = m.get_srcSystem(), \
                    m.get_srcComponent()
            self.link.send([reply], addr)

    def _ping(self, m: Any, addr: Address) -> None:
        """A PING request (target 0/0) comes back to its sender, as PX4 answers one."""
        if m.target_system == 0 and m.target_component == 0:
            self.link.send([self.link.mav.ping_encode(
                m.time_usec, m.seq, m.get_srcSystem(), m.get_srcComponent())], addr)
