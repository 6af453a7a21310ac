"""A stationary reference (paper world frame, z up)."""

from __future__ import annotations

from dataclasses import dataclass, field

from fosmc_link.control.trajectories.base import (
    FlatOutput,
    Vec3,
    _as_float,
    _as_vec3,
    _check_time,
    _rest_output,
)


@dataclass(frozen=True, slots=True)
class Hover:
    """Stationary reference at ``position_m`` [m] with constant yaw ``yaw_rad`` [rad].

    Paper world frame (x north, y west, z up).  All derivatives are zero;
    ``duration_s`` is ``None`` (unbounded).
    """

    position_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    _output: FlatOutput = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        position = _as_vec3(self.position_m, "position_m")
        yaw = _as_float(self.yaw_rad, "yaw_rad")
        object.__setattr__(self, "position_m", position)
        object.__setattr__(self, "yaw_rad", yaw)
        object.__setattr__(self, "_output", _rest_output(position, yaw))

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s] (the same immutable object for every time)."""
        _check_time(t_s)
        return self._output
