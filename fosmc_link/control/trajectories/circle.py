"""A horizontal circle at constant altitude (paper world frame, z up)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fosmc_link.control.trajectories.base import (
    FlatOutput,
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
class Circle:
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

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        e0, e1, e2, e3, e4 = _phasor_derivatives(*_ramped_phase(t, self._omega, self.ramp_s))
        r = self.radius_m
        cx, cy, cz = self.center_m
        return _flat(
            cx + r * e0.real, cy + r * e0.imag, cz,
            r * e1.real, r * e1.imag, 0.0,
            r * e2.real, r * e2.imag, 0.0,
            r * e3.real, r * e3.imag, 0.0,
            r * e4.real, r * e4.imag, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )
