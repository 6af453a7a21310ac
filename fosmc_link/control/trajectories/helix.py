"""The helix of Shi et al. (IEEE Access 2020), Example 1 (paper world frame, z up)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from fosmc_link.control.trajectories.base import (
    FlatTrajectory,
    _as_float,
    _check_time,
    _flat,
    _phasor_derivatives,
    _positive,
)


@dataclass(frozen=True, slots=True)
class PaperHelix(FlatTrajectory):
    """Helix of Shi et al. (IEEE Access 2020), Example 1, paper world frame (z up).

    With ``D = duration_s``::

        tau(t)   = 2 t - t^2 / D          (D = 40 s: tau = -0.025 t^2 + 2 t)
        theta(t) = pi * tau / D           (D = 40 s: pi * tau / 40)
        x = radius_m * cos(theta),  y = radius_m * sin(theta),  z = climb_rate_m_s * t

    With the defaults (radius 1 m, climb 2 m/s, D = 40 s, yaw 0) this is exactly
    the paper's reference: at ``t = 0`` it is at (1, 0, 0) m with velocity
    (0, 2*pi/40, 2) m/s, while the paper's vehicle starts at rest at the
    origin (kept as in the paper).  Half a turn is completed at ``t = D``
    where the horizontal velocity vanishes.  Beyond ``duration_s`` the same
    formulas are evaluated unchanged.  Yaw is the constant ``yaw_rad``.
    """

    radius_m: float = 1.0
    climb_rate_m_s: float = 2.0
    duration_s: float = 40.0
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", _positive(self.radius_m, "radius_m"))
        object.__setattr__(self, "climb_rate_m_s", _as_float(self.climb_rate_m_s, "climb_rate_m_s"))
        object.__setattr__(self, "duration_s", _positive(self.duration_s, "duration_s"))
        object.__setattr__(self, "yaw_rad", _as_float(self.yaw_rad, "yaw_rad"))

    def values(self, t_s: float) -> tuple[float, ...]:
        """Reference at ``t_s`` [s] as 18 floats; ``t_s < 0`` returns ``values(0.0)``."""
        return _helix_values(_check_time(t_s), self.duration_s, self.radius_m,
                             self.climb_rate_m_s, self.yaw_rad)


def _helix_values(t: float, d: float, r: float, c: float, yaw: float) -> tuple[float, ...]:
    """`PaperHelix.values` at the checked time `t` (s) on floats: duration `d` (s), radius
    `r` (m), climb rate `c` (m/s), yaw (rad)."""
    k = math.pi / d
    th0 = k * (2.0 * t - t * t / d)
    th1 = k * (2.0 - 2.0 * t / d)
    th2 = -2.0 * k / d
    c0, s0, c1, s1, c2, s2, c3, s3, c4, s4 = _phasor_derivatives(th0, th1, th2, 0.0, 0.0)
    return _flat(
        r * c0, r * s0, c * t,
        r * c1, r * s1, c,
        r * c2, r * s2, 0.0,
        r * c3, r * s3, 0.0,
        r * c4, r * s4, 0.0,
        yaw, 0.0, 0.0,
    )
