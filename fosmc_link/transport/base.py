"""The contract between a controller process and a vehicle, whatever carries it.

The control core never sees MAVLink: it gets `StateSample`s and returns four
normalised motor commands. `VehicleLink` is the contract; `hil_mavlink.HilMavlinkLink`
is the adapter for the fosmc-sitl bridge, which speaks PX4's simulator (HIL) protocol.
An adapter for a real autopilot would implement the same calls (docs/mavlink.md,
"A real autopilot link").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from fosmc_link.protocol.state import StateSample


class LinkLost(RuntimeError):
    """The vehicle stopped talking; the message says for how long."""


class VehicleLost(RuntimeError):
    """The vehicle's state left the envelope the link believes (`plausible`) and stayed out:
    a tumbling or runaway vehicle, whose flight is over. The message says which bound;
    `record` is the same as a loss record (fosmc_link.protocol.loss), or None."""

    def __init__(self, message: str, record: dict | None = None) -> None:
        super().__init__(message)
        self.record = record


class VehicleLink(Protocol):
    finished: bool  # the bridge said its flight is over
    interrupted: bool  # ... and that a signal ended it before its last tick

    def wait_for_vehicle(self, timeout_s: float) -> None: ...

    def receive_state(self, timeout_s: float) -> StateSample | None: ...

    def send_motors(self, time_usec: int, motor_cmd: Sequence[float] | np.ndarray,
                    armed: bool) -> None: ...

    def close(self) -> None: ...
