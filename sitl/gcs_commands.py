"""The ground station's commands, COMMAND_LONG and COMMAND_INT alike, each answered with a
COMMAND_ACK as PX4 answers it (src/modules/mavlink/mavlink_receiver.cpp).

- MAV_CMD_REQUEST_MESSAGE, and the older MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
  MAV_CMD_REQUEST_PROTOCOL_VERSION, MAV_CMD_GET_HOME_POSITION and
  MAV_CMD_REQUEST_FLIGHT_INFORMATION: the message to the sender, then ACCEPTED (DENIED
  for a message the bridge does not have).
- MAV_CMD_SET_MESSAGE_INTERVAL / MAV_CMD_GET_MESSAGE_INTERVAL of a streamed message.
- MAV_CMD_COMPONENT_ARM_DISARM and MAV_CMD_DO_SET_MODE (and the SET_MODE message): the
  offboard controller arms the vehicle and flies it in OFFBOARD, so a request for the state
  the vehicle is in is ACCEPTED and any other DENIED, with a STATUSTEXT saying why.
- MAV_CMD_INJECT_FAILURE through the fault gate (`sitl.gcs_params`).
- Another command: UNSUPPORTED.

A command for another system is dropped, one for another component of this system answered
FAILED (as PX4 does); both are counted (`wrong_system`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import BRIDGE_COMPONENT_ID, BRIDGE_SYSTEM_ID
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters
from sitl.gcs_params import (
    FAILURE_TYPES,
    FAILURE_UNIT_MOTOR,
    MAV_CMD_INJECT_FAILURE,
    FaultParameters,
)
from sitl.gcs_telemetry import GCS_PERIODS_S, MESSAGE_IDS, Telemetry
from sitl.status import PX4_MAIN_MODE_OFFBOARD
from sitl.vehicle import SimulatedVehicle

Address = tuple[str, int]
#: the older commands that each ask for one message
_REQUESTS = {
    mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION: 300,
    mavlink2.MAV_CMD_GET_HOME_POSITION: mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink2.MAV_CMD_REQUEST_FLIGHT_INFORMATION: mavlink2.MAVLINK_MSG_ID_FLIGHT_INFORMATION,
}
#: commands PX4 takes from any component of the system
_ANY_COMPONENT = {mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                  mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION}
_DENIED, _ACCEPTED = mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_ACCEPTED


class GroundStation(Protocol):
    """What a command needs of `sitl.gcs.GroundStation`."""

    link: MavlinkEndpoint
    vehicle: SimulatedVehicle
    counters: BridgeCounters
    params: FaultParameters
    telemetry: Telemetry
    armed: bool
    event: Callable[[str], None]

    def statustext(self, text: str, severity: int = ...) -> None: ...

    def message_now(self, k: str) -> Any: ...


def targets_us(m: Any) -> bool:
    """A command or PARAM_SET addressed to the bridge (or to every system)."""
    return m.target_system in (0, BRIDGE_SYSTEM_ID)


def targets_our_component(m: Any) -> bool:
    """A message addressed to the bridge's component (or to every component)."""
    return m.target_component in (0, BRIDGE_COMPONENT_ID)


def ack(link: MavlinkEndpoint, m: Any, result: int, addr: Address,
        cmd: int | None = None) -> None:
    """COMMAND_ACK of command `m` (of `cmd` for a message that stands for a command) with
    `result`, to its sender over `link`."""
    link.send([link.mav.command_ack_encode(m.command if cmd is None else cmd, result, 0, 0,
                                           m.get_srcSystem(), m.get_srcComponent())], addr)


def _answer(gs: GroundStation, m: Any, addr: Address, outcome: tuple[int, str | None],
            cmd: int, said_as: tuple[str, str]) -> None:
    """The COMMAND_ACK of `cmd` with `outcome`'s MAV_RESULT; a refusal with a reason is
    said first, in the events and in a STATUSTEXT (`said_as`: how each names the command)."""
    result, error = outcome
    if error is not None:
        event_name, text_prefix = said_as
        gs.event(f"{event_name} refused: {error}")
        gs.statustext(f"{text_prefix}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
    ack(gs.link, m, result, addr, cmd)


def command(gs: GroundStation, m: Any, addr: Address) -> None:
    """COMMAND_LONG or COMMAND_INT `m` from the ground station at `addr`, answered with a
    COMMAND_ACK (after the message asked for, if any)."""
    gs.counters.commands += 1
    if not targets_us(m):
        gs.counters.wrong_system += 1
        return
    if not targets_our_component(m) and m.command not in _ANY_COMPONENT:
        gs.counters.wrong_system += 1
        ack(gs.link, m, mavlink2.MAV_RESULT_FAILED, addr)
        return
    _answer(gs, m, addr, _result(gs, m, addr), m.command,
            (_name(m.command), f"cmd {m.command}"))


def set_mode_message(gs: GroundStation, m: Any, addr: Address) -> None:
    """The SET_MODE message, answered as PX4 does: as MAV_CMD_DO_SET_MODE, with its
    COMMAND_ACK."""
    if not targets_us(m):
        gs.counters.wrong_system += 1
        return
    _answer(gs, m, addr, set_mode(m.base_mode, (m.custom_mode >> 16) & 0xFF),
            mavlink2.MAV_CMD_DO_SET_MODE, ("SET_MODE", "mode"))


def _result(gs: GroundStation, m: Any, addr: Address) -> tuple[int, str | None]:
    """What command `m` does: its MAV_RESULT and, when refused for a reason a person should
    hear, why (a STATUSTEXT)."""
    cmd = m.command
    if cmd in _REQUESTS or cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
        msg_id = _REQUESTS.get(cmd, m.param1)
        return _request_message(gs, msg_id, addr), None
    if cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
        return _set_interval(gs, m.param1, m.param2, m.param3), None
    if cmd == mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL:
        k = MESSAGE_IDS.get(int(m.param1)) if _integer(m.param1) else None
        if k not in GCS_PERIODS_S:
            return mavlink2.MAV_RESULT_UNSUPPORTED, None
        gs.link.send([gs.link.mav.message_interval_encode(int(m.param1),
                                                          gs.telemetry.interval_us(k))], addr)
        return _ACCEPTED, None
    if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
        return arm_disarm(gs, m.param1)
    if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
        return set_mode(m.param1, m.param2)
    if cmd == MAV_CMD_INJECT_FAILURE:
        params = (m.param1, m.param2, m.param3)
        if not all(_integer(v) for v in params):
            gs.counters.malformed_messages += 1
            return _DENIED, "params 1-3 must be integers"
        return _inject_failure(gs, *(int(v) for v in params))
    return mavlink2.MAV_RESULT_UNSUPPORTED, None  # said by the ack alone


def _name(cmd: int) -> str:
    """A command as the events name it: INJECT_FAILURE for MAV_CMD_INJECT_FAILURE."""
    entry = mavlink2.enums["MAV_CMD"].get(cmd)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(cmd)


def _integer(v: float) -> bool:
    return math.isfinite(v) and v == int(v)


def _request_message(gs: GroundStation, msg_id: float, addr: Address) -> int:
    """MAV_CMD_REQUEST_MESSAGE: the message to the sender now; DENIED for one the bridge
    does not send (as PX4)."""
    k = MESSAGE_IDS.get(int(msg_id)) if _integer(msg_id) else None
    if k is None:
        return _DENIED
    gs.link.send([gs.message_now(k)], addr)
    return _ACCEPTED


def _set_interval(gs: GroundStation, msg_id: float, interval_us: float,
                  response_target: float) -> int:
    """MAV_CMD_SET_MESSAGE_INTERVAL of a streamed message, in simulation time: -1 (any
    negative) stops it, 0 restores its default. UNSUPPORTED for a message the bridge does
    not stream, DENIED for HEARTBEAT (kept at 1 Hz: ground stations time a link out by it),
    a response target other than the default (0), or an interval that is not a number."""
    k = MESSAGE_IDS.get(int(msg_id)) if _integer(msg_id) else None
    if k not in GCS_PERIODS_S:
        return mavlink2.MAV_RESULT_UNSUPPORTED
    if k == "HEARTBEAT" or response_target != 0 or not math.isfinite(interval_us):
        return _DENIED
    gs.telemetry.set_interval(k, interval_us, gs.vehicle.t_s)
    return _ACCEPTED


def arm_disarm(gs: GroundStation, param1: float) -> tuple[int, str | None]:
    """MAV_CMD_COMPONENT_ARM_DISARM: the offboard controller arms and disarms, so asking for
    the state the vehicle is in is ACCEPTED, the other DENIED."""
    wanted = param1 == 1.0
    if wanted == gs.armed:
        return _ACCEPTED, None
    return _DENIED, f"{'arming' if wanted else 'disarming'} is the controller's"


def set_mode(base_mode: float, main_mode: float) -> tuple[int, str | None]:
    """MAV_CMD_DO_SET_MODE (and SET_MODE): the vehicle flies in PX4's OFFBOARD mode only."""
    if int(base_mode) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED \
            and main_mode == PX4_MAIN_MODE_OFFBOARD:
        return _ACCEPTED, None
    return _DENIED, "only OFFBOARD: the controller flies"


def _inject_failure(gs: GroundStation, unit: int, ftype: int,
                    instance: int) -> tuple[int, str | None]:
    """MAV_CMD_INJECT_FAILURE through the fault gate: its MAV_RESULT and, unless it was
    accepted, why not."""
    if not gs.params.enabled:
        return _DENIED, "SYS_FAILURE_EN is 0"
    if unit != FAILURE_UNIT_MOTOR:
        return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure unit {unit} unsupported"
    if ftype not in FAILURE_TYPES:
        return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure type {ftype} unsupported"
    if not 0 <= instance <= 4:
        return _DENIED, f"no motor {instance} (1-4, 0 = all)"
    error = gs.params.inject(ftype, range(1, 5) if instance == 0 else [instance],
                             gs.vehicle.t_s)
    if error is not None:
        return mavlink2.MAV_RESULT_FAILED, error
    gs.event(f"INJECT_FAILURE motor {instance or 'all'}: {FAILURE_TYPES[ftype]}")
    return _ACCEPTED, None
