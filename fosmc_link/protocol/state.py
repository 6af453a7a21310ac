"""What travels between the two processes, as numbers: the vehicle's state and the motor
commands, each with the precision the wire gives it (float32)."""

from __future__ import annotations

import struct
from typing import NamedTuple


class StateSample(NamedTuple):
    """Ground truth at `time_usec` (sim time), NED/FRD, as it travels on the wire: the
    float32 fields of ODOMETRY (velocity in NED). The bridge sends it, the controller's
    transport reads it back, the in-process runner builds it with `truth_fields`. A
    NamedTuple: immutable, and a third of a frozen dataclass's construction cost."""

    time_usec: int
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]
    body_rate_frd_rad_s: tuple[float, float, float]


_FLOAT32_X4 = struct.Struct("<4f")


def float32_command(motor_cmd) -> tuple[float, float, float, float]:  # noqa: ANN001
    """Four motor commands rounded as HIL_ACTUATOR_CONTROLS's float32 fields round them, so
    that every path (over MAVLink or in one process) flies the same values."""
    return _FLOAT32_X4.unpack(_FLOAT32_X4.pack(*motor_cmd))  # type: ignore[return-value]
