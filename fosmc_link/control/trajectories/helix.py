"""The helix of Shi et al. (IEEE Access 2020), Example 1 (paper world frame, z up)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from fosmc_link.control.trajectories.base import (
    FlatOutput,
    _as_float,
    _check_time,
    _flat,
    _phasor_derivatives,
    _positive,
)


@dataclass(frozen=True, slots=True)
class PaperHelix:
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

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        d = self.duration_s
        k = math.pi / d
        th0 = k * (2.0 * t - t * t / d)
        th1 = k * (2.0 - 2.0 * t / d)
        th2 = -2.0 * k / d
        e0, e1, e2, e3, e4 = _phasor_derivatives(th0, th1, th2, 0.0, 0.0)
        r = self.radius_m
        c = self.climb_rate_m_s
        return _flat(
            r * e0.real, r * e0.imag, c * t,
            r * e1.real, r * e1.imag, c,
            r * e2.real, r * e2.imag, 0.0,
            r * e3.real, r * e3.imag, 0.0,
            r * e4.real, r * e4.imag, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )
