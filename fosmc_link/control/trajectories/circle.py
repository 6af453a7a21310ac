"""A horizontal circle at constant altitude (paper world frame, z up)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fosmc_link.control.trajectories.base import (
    FlatTrajectory,
    Vec3,
    _as_float,
    _as_vec3,
    _check_time,
    _flat,
    _non_negative,
    _phasor_derivatives,
    _positive,
    _ramped_phase,
)


@dataclass(frozen=True, slots=True)
class Circle(FlatTrajectory):
    """Horizontal circle at constant altitude, paper world frame (x north, y west, z up).

    ``position = center_m + radius_m * (cos(theta), sin(theta), 0)``: the
    reference starts at ``center_m + (radius_m, 0, 0)`` and turns
    counter-clockwise seen from above (from +x towards +y).  At full speed
    one revolution takes ``period_s`` [s] (angular speed ``2*pi/period_s``).

    ``ramp_s`` [s] (default 3 s): the angular speed rises smoothly from 0 to
    full speed over ``ramp_s`` following the rest-to-rest septic profile, so
    the reference starts at rest (zero velocity, acceleration, jerk, snap)
    and position is C^4 everywhere.  ``ramp_s = 0`` starts at full speed.
    Yaw is the constant ``yaw_rad``; ``duration_s`` is ``None`` (unbounded).
    """

    radius_m: float = 1.0
    period_s: float = 10.0
    center_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    ramp_s: float = 3.0
    _omega: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", _positive(self.radius_m, "radius_m"))
        object.__setattr__(self, "period_s", _positive(self.period_s, "period_s"))
        object.__setattr__(self, "center_m", _as_vec3(self.center_m, "center_m"))
        object.__setattr__(self, "yaw_rad", _as_float(self.yaw_rad, "yaw_rad"))
        object.__setattr__(self, "ramp_s", _non_negative(self.ramp_s, "ramp_s"))
        object.__setattr__(self, "_omega", 2.0 * math.pi / self.period_s)

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def values(self, t_s: float) -> tuple[float, ...]:
        """Reference at ``t_s`` [s] as 18 floats; ``t_s < 0`` returns ``values(0.0)``."""
        t = _check_time(t_s)
        c0, s0, c1, s1, c2, s2, c3, s3, c4, s4 = _phasor_derivatives(
            *_ramped_phase(t, self._omega, self.ramp_s))
        r = self.radius_m
        cx, cy, cz = self.center_m
        return _flat(
            cx + r * c0, cy + r * s0, cz,
            r * c1, r * s1, 0.0,
            r * c2, r * s2, 0.0,
            r * c3, r * s3, 0.0,
            r * c4, r * s4, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )
