"""The bridge's logs: its time series (bridge.csv), its counters and its lines on stderr.

The CSV's columns come from fosmc_link.protocol.logs (the schema both processes share);
every number is written exact (fosmc_link.protocol.csvfloats), the two text columns quoted.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import BinaryIO

from fosmc_link.protocol.csvfloats import format_row, quoted, require_binary
from fosmc_link.protocol.logs import BRIDGE_NUMBER_COLUMNS, BRIDGE_TEXT_COLUMNS, column_names
from sitl.state import STATE_VALUES

# t_s, position, velocity, euler, quaternion, body rates of JsbsimQuad.state_values
_LOGGED = slice(0, STATE_VALUES["body_rate_frd_rad_s"].stop)


def say(msg: str) -> None:
    """One line of the bridge's on stderr."""
    print(f"fosmc-sitl: {msg}", file=sys.stderr, flush=True)


@dataclass
class BridgeCounters:
    """What the bridge counted of its traffic (the summary's "bridge")."""

    actuator_messages: int = 0
    rejected_controls: int = 0  # NaN, inf, out of [0, 1], or wrong length
    wrong_system: int = 0  # from a system/component that is not the controller
    stale_controls: int = 0  # stamped with a time other than the one awaited
    superseded_controls: int = 0  # real time: of a state older than the command held
    expired_controls: int = 0  # real time: of a state older than command_timeout_s
    unknown_messages: int = 0
    malformed_messages: int = 0  # decoded, but a field made no sense (NaN index, bad text)
    commands: int = 0
    params_set: int = 0
    resent_states: int = 0
    failsafes: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class BridgeLog:
    """The bridge's time series: one CSV row per kept control tick, tick k kept when
    k % every_n_ticks == 0 (fosmc_link.protocol.csvfloats: every number exact, the two text
    columns quoted). An event of a tick that is not kept waits for the next row."""

    COLUMNS = [*column_names(BRIDGE_NUMBER_COLUMNS), *BRIDGE_TEXT_COLUMNS]

    def __init__(self, fh: BinaryIO | None, every_n_ticks: int = 1) -> None:
        require_binary(fh, "the bridge's")
        self.fh = fh
        self.rows = 0
        self.ticks = 0  # ticks seen, kept or not
        self.every_n_ticks = every_n_ticks
        self._no_text = b',"",""\n'  # the usual tick: no fault active, no event
        if fh is not None:
            fh.write(",".join(self.COLUMNS).encode() + b"\n")

    def keeps(self, tick: int) -> bool:
        """Whether the log keeps tick `tick` (the sim link's tlog keeps the same ticks)."""
        return tick % self.every_n_ticks == 0

    def write(self, state: tuple[float, ...], cmd_in: Sequence[float], tick: tuple,
              armed: bool, failsafe: bool, event: str) -> bool:
        """One row: the state at the tick's start (JsbsimQuad.state_values), the command
        held over the tick and what faults made of it (SimulatedVehicle.tick_values).
        False for a tick the log does not keep (its event waits for the next kept one)."""
        k = self.ticks
        self.ticks += 1
        if k % self.every_n_ticks:
            return False
        if self.fh is None:
            return True
        t, n, e, d, vn, ve, vd, roll, pitch, yaw, _, _, _, _, p, q, r = state[_LOGGED]
        applied, fault_u, dist, clipped, active = tick
        numbers = format_row((
            t, n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r, *map(float, cmd_in), *applied,
            *fault_u, *dist, float(clipped), float(armed), float(failsafe)))
        text = (b"," + quoted(";".join(active)) + b"," + quoted(event) + b"\n"
                if active or event else self._no_text)
        self.fh.write(numbers + text)
        self.rows += 1
        return True
