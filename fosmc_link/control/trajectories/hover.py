"""A stationary reference (paper world frame, z up)."""

from __future__ import annotations

from dataclasses import dataclass, field

from fosmc_link.control.trajectories.base import (
    FlatOutput,
    FlatTrajectory,
    Vec3,
    _as_float,
    _as_vec3,
    _check_time,
    _rest_values,
    flat_output,
)


@dataclass(frozen=True, slots=True)
class Hover(FlatTrajectory):
    """Stationary reference at ``position_m`` [m] with constant yaw ``yaw_rad`` [rad].

    Paper world frame (x north, y west, z up).  All derivatives are zero;
    ``duration_s`` is ``None`` (unbounded).
    """

    position_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    _values: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _output: FlatOutput = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        position = _as_vec3(self.position_m, "position_m")
        yaw = _as_float(self.yaw_rad, "yaw_rad")
        object.__setattr__(self, "position_m", position)
        object.__setattr__(self, "yaw_rad", yaw)
        object.__setattr__(self, "_values", _rest_values(position, yaw))
        object.__setattr__(self, "_output", flat_output(self._values))

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def values(self, t_s: float) -> tuple[float, ...]:
        """Reference at ``t_s`` [s] as 18 floats (the same tuple for every time)."""
        _check_time(t_s)
        return self._values

    def update(self, t_s: float) -> FlatOutput:
        """The record of `values` (the same immutable object for every time)."""
        _check_time(t_s)
        return self._output
