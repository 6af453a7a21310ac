"""A 1:2 Lissajous figure-eight at constant altitude (paper world frame, z up)."""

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
class FigureEight(FlatTrajectory):
    """Lissajous 1:2 figure-eight at constant altitude, paper world frame (z up).

    ``x = cx + amplitude_x_m * sin(theta)``, ``y = cy + amplitude_y_m * sin(2 theta)``,
    ``z = cz``.  The curve spans ``[-amplitude_x_m, amplitude_x_m]`` in x and
    ``[-amplitude_y_m, amplitude_y_m]`` in y about ``center_m``; it starts at
    the centre (the crossing point), heading +x and +y.  At full speed one
    full figure-eight takes ``period_s`` [s].

    ``ramp_s`` [s] (default 3 s) ramps the phase rate from 0 exactly as in
    :class:`Circle`, so the reference starts at rest.  Yaw is the constant
    ``yaw_rad``; ``duration_s`` is ``None`` (unbounded).
    """

    amplitude_x_m: float = 2.0
    amplitude_y_m: float = 1.0
    period_s: float = 20.0
    center_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    ramp_s: float = 3.0
    _omega: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude_x_m", _positive(self.amplitude_x_m, "amplitude_x_m"))
        object.__setattr__(self, "amplitude_y_m", _positive(self.amplitude_y_m, "amplitude_y_m"))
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
        th = _ramped_phase(t, self._omega, self.ramp_s)
        p = _phasor_derivatives(*th)
        q = _phasor_derivatives(*(2.0 * v for v in th))
        ax = self.amplitude_x_m
        ay = self.amplitude_y_m
        cx, cy, cz = self.center_m
        # the imaginary parts (the sines' derivatives): odd places of _phasor_derivatives
        return _flat(
            cx + ax * p[1], cy + ay * q[1], cz,
            ax * p[3], ay * q[3], 0.0,
            ax * p[5], ay * q[5], 0.0,
            ax * p[7], ay * q[7], 0.0,
            ax * p[9], ay * q[9], 0.0,
            self.yaw_rad, 0.0, 0.0,
        )
