"""The ground station's commands: COMMAND_LONG, each answered with a COMMAND_ACK.

MAV_CMD_INJECT_FAILURE passes the fault gate (`sitl.gcs_params`); another command is
answered MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import BRIDGE_SYSTEM_ID
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters
from sitl.gcs_params import (
    FAILURE_TYPES,
    FAILURE_UNIT_MOTOR,
    MAV_CMD_INJECT_FAILURE,
    FaultParameters,
)
from sitl.vehicle import SimulatedVehicle

Address = tuple[str, int]


class GroundStation(Protocol):
    """What a command needs of `sitl.gcs.GroundStation`."""

    link: MavlinkEndpoint
    vehicle: SimulatedVehicle
    counters: BridgeCounters
    params: FaultParameters
    event: Callable[[str], None]

    def statustext(self, text: str, severity: int = ...) -> None: ...


def targets_us(m: Any) -> bool:
    """A command or PARAM_SET addressed to the bridge (or to every system)."""
    return m.target_system in (0, BRIDGE_SYSTEM_ID)


def ack(link: MavlinkEndpoint, m: Any, result: int, addr: Address) -> None:
    """COMMAND_ACK of command `m` with `result`, to its sender over `link`."""
    link.send([link.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(),
                                           m.get_srcComponent())], addr)


def command(gs: GroundStation, m: Any, addr: Address) -> None:
    """COMMAND_LONG `m` from the ground station at `addr`, answered with COMMAND_ACK."""
    gs.counters.commands += 1
    if not targets_us(m):
        gs.counters.wrong_system += 1
        return
    result, error = mavlink2.MAV_RESULT_UNSUPPORTED, None  # another command: said by the ack
    if m.command == MAV_CMD_INJECT_FAILURE:
        params = (m.param1, m.param2, m.param3)
        if not all(math.isfinite(v) and v == int(v) for v in params):
            result, error = mavlink2.MAV_RESULT_DENIED, "params 1-3 must be integers"
            gs.counters.malformed_messages += 1
        else:
            result, error = _inject_failure(gs, *(int(v) for v in params))
    if error is not None:
        gs.event(f"INJECT_FAILURE refused: {error}")
        gs.statustext(f"cmd {m.command}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
    ack(gs.link, m, result, addr)


def _inject_failure(gs: GroundStation, unit: int, ftype: int,
                    instance: int) -> tuple[int, str | None]:
    """MAV_CMD_INJECT_FAILURE through the fault gate: its MAV_RESULT and, unless it was
    accepted, why not."""
    if not gs.params.enabled:
        return mavlink2.MAV_RESULT_DENIED, "SYS_FAILURE_EN is 0"
    if unit != FAILURE_UNIT_MOTOR:
        return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure unit {unit} unsupported"
    if ftype not in FAILURE_TYPES:
        return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure type {ftype} unsupported"
    if not 0 <= instance <= 4:
        return mavlink2.MAV_RESULT_DENIED, f"no motor {instance} (1-4, 0 = all)"
    error = gs.params.inject(ftype, range(1, 5) if instance == 0 else [instance],
                             gs.vehicle.t_s)
    if error is not None:
        return mavlink2.MAV_RESULT_FAILED, error
    gs.event(f"INJECT_FAILURE motor {instance or 'all'}: {FAILURE_TYPES[ftype]}")
    return mavlink2.MAV_RESULT_ACCEPTED, None
