"""The bridge's ground-station microservices: telemetry, parameters and commands.

To ground stations (`gcs_target`, and up to `MAX_PEERS` that sent a HEARTBEAT, each until
`PEER_SILENCE_S` of silence; the most silent makes room for a new one): the telemetry of
`sitl.gcs_telemetry` at its periods in simulation time, and STATUSTEXT. From them:
PARAM_REQUEST_LIST/READ and PARAM_SET (answered with PARAM_VALUE, through the fault gate
of `sitl.gcs_params`), and COMMAND_LONG (answered with COMMAND_ACK, `sitl.gcs_commands`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters, say
from sitl.gcs_commands import Address, ack, command, targets_us
from sitl.gcs_params import FAILURE_TYPES, FaultParameters, param_id
from sitl.gcs_telemetry import GCS_PERIODS_S, encode
from sitl.state import plant_state_from_values
from sitl.vehicle import SimulatedVehicle

__all__ = ["FAILURE_TYPES", "GCS_PERIODS_S", "MAX_PEERS", "PEER_SILENCE_S", "FaultParameters",
           "GroundStation", "ack", "targets_us"]

MAX_PEERS = 8  # ground stations heard (gcs_target aside): telemetry is sent to each
PEER_SILENCE_S = 5.0  # wall time without a message after which a ground station is dropped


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
        self.peers: tuple[Address, ...] = () if target is None else (target,)
        self.params = FaultParameters(vehicle, failure_enabled, self._note)
        self._next = dict.fromkeys(GCS_PERIODS_S, 0.0)

    def heartbeat_now(self) -> None:
        """Send HEARTBEAT with the next telemetry, whatever its period says."""
        self._next["HEARTBEAT"] = 0.0

    # -- telemetry ---------------------------------------------------------------
    def send_telemetry(self, v: tuple[float, ...], motors_out: Sequence[float],
                       armed: bool) -> None:
        """Telemetry that is due at the state `v` (JsbsimQuad.state_values' floats), with the
        motors after faults and whether the motors run (armed, no failsafe)."""
        if not self.peers:
            return
        t = v[0]
        due = [k for k, nxt in self._next.items() if t + 1e-9 >= nxt]
        if not due:
            return
        s = plant_state_from_values(v)
        msgs = []
        for k in due:
            self._next[k] += GCS_PERIODS_S[k]
            msgs.append(encode(self.link.mav, k, t, s, motors_out, armed))
        self._send_to_peers(msgs)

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
        if kind == "PARAM_REQUEST_LIST":
            self._send_params(addr)
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            self._send_params(addr, only=name.rstrip("\x00"), index=m.param_index)
        elif kind == "PARAM_SET":
            self._param_set(m, addr)
        elif kind == "COMMAND_LONG":
            command(self, m, addr)
        else:
            self.counters.unknown_messages += 1

    def _send_params(self, addr: Address, only: str | None = None, index: int = -1) -> None:
        values = self.params.values
        names = list(values)
        msgs = []
        for i, name in enumerate(names):
            if only is not None and name != only and not (only == "" and i == index):
                continue
            msgs.append(self.link.mav.param_value_encode(
                name.encode(), values[name], mavlink2.MAV_PARAM_TYPE_REAL32, len(names), i))
        for start in range(0, len(msgs), 8):  # a few per datagram
            self.link.send(msgs[start:start + 8], addr)

    def _note(self, text: str, detail: str) -> None:
        """A fault replaced or ended by another: the bridge's log (with the faults it was
        about) and the ground stations."""
        self.event(f"{text} ({detail})")
        self.statustext(text, mavlink2.MAV_SEVERITY_WARNING)

    def _param_set(self, m: Any, addr: Address) -> None:
        """PARAM_SET through the fault gate: PARAM_VALUE with the value held (the old one if
        refused, with a STATUSTEXT of why)."""
        if not targets_us(m):
            self.counters.wrong_system += 1
            return
        name = param_id(m)
        error = self.params.set(name, float(m.param_value), self.vehicle.t_s)
        self.counters.params_set += 1
        if error:
            self.event(f"PARAM_SET {name} refused: {error}")
            self.statustext(f"param {name}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
        else:
            self.event(f"PARAM_SET {name} = {float(m.param_value):g}")
        self._send_params(addr, only=name)
