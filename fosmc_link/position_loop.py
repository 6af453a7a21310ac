"""The outer loop the paper leaves out (NOTES 2.7): x, y errors -> phi_r, theta_r.

A PID on the horizontal position error, with the reference acceleration fed
forward and the translational drag compensated, gives the horizontal acceleration
wanted. Inverting Eq. 9 for the yaw reference and the thrust that the z channel
needs turns it into roll and pitch references. A critically damped second-order
command filter then gives phi_r, theta_r with smooth first and second derivatives
for Eq. 38-39 (never finite differences of a noisy signal).

Paper frame throughout: world x north, y west, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fosmc_link.model import QuadModel


@dataclass(frozen=True, slots=True)
class PositionGains:
    kp: float = 9.0  # 1/s^2
    kd: float = 6.0  # 1/s
    ki: float = 8.0  # 1/s^3
    integral_limit_m_s2: float = 3.0  # bound on ki * integral, per axis
    integral_zone_m: float = 0.05  # integrate only while |error| is below this (no wind-up)
    max_tilt_rad: float = math.radians(35.0)
    filter_omega_rad_s: float = 40.0  # natural frequency of the attitude command filter

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "integral_limit_m_s2", "integral_zone_m", "max_tilt_rad",
                     "filter_omega_rad_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"position gain {name} must be a finite number >= 0, got {v!r}")
        if not 0 < self.max_tilt_rad < math.pi / 2:
            raise ValueError("max_tilt_rad must be in (0, pi/2)")
        if self.filter_omega_rad_s <= 0:
            raise ValueError("filter_omega_rad_s must be > 0")


class CommandFilter:
    """x'' = w^2 (r - x) - 2 w x', integrated exactly over each step for a held input."""

    def __init__(self, omega_rad_s: float, dt_s: float, channels: int) -> None:
        w, h = omega_rad_s, dt_s
        e = math.exp(-w * h)
        # state transition of the critically damped pair, and its input column
        self._a = np.array([[e * (1 + w * h), e * h], [-w * w * h * e, e * (1 - w * h)]])
        self._b = np.array([1.0 - e * (1 + w * h), w * w * h * e])
        self._w = w
        self.x = np.zeros(channels)
        self.v = np.zeros(channels)
        self._started = False

    def reset(self, value: np.ndarray | None = None) -> None:
        self.x = np.zeros_like(self.x) if value is None else np.array(value, dtype=float)
        self.v = np.zeros_like(self.v)
        self._started = value is not None

    def update(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one step toward `target`; returns (value, rate, acceleration)."""
        if not self._started:
            self.reset(target)
        a, b = self._a, self._b
        x = a[0, 0] * self.x + a[0, 1] * self.v + b[0] * target
        v = a[1, 0] * self.x + a[1, 1] * self.v + b[1] * target
        self.x, self.v = x, v
        acc = self._w**2 * (target - x) - 2 * self._w * v
        return x.copy(), v.copy(), acc


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    euler_rad: np.ndarray  # phi_r, theta_r (filtered), psi_r
    euler_rate_rad_s: np.ndarray
    euler_accel_rad_s2: np.ndarray
    accel_wanted_m_s2: np.ndarray  # horizontal acceleration asked for (x, y), after limits
    tilt_limited: bool


class PositionLoop:
    """x, y tracking through roll and pitch references (paper frame)."""

    def __init__(self, model: QuadModel, gains: PositionGains, dt_s: float) -> None:
        self.model = model
        self.gains = gains
        self.dt_s = dt_s
        self._filter = CommandFilter(gains.filter_omega_rad_s, dt_s, 2)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self._filter.reset()

    def update(self, position_m: np.ndarray, velocity_m_s: np.ndarray,
               ref_position_m: np.ndarray, ref_velocity_m_s: np.ndarray,
               ref_accel_m_s2: np.ndarray, z_accel_wanted_m_s2: float,
               yaw_ref: tuple[float, float, float]) -> AttitudeCommand:
        g = self.gains
        m = self.model.mass_kg
        kdx, kdy, _ = self.model.drag_coeff_n_s_m
        e = ref_position_m[:2] - position_m[:2]
        de = ref_velocity_m_s[:2] - velocity_m_s[:2]
        limit = g.integral_limit_m_s2
        if g.ki > 0:
            inside = np.abs(e) < g.integral_zone_m
            bound = limit / g.ki
            self.integral = np.minimum(np.maximum(
                self.integral + np.where(inside, e, 0.0) * self.dt_s, -bound), bound)
        acc = (ref_accel_m_s2[:2] + g.kp * e + g.kd * de + g.ki * self.integral
               + np.array([kdx, kdy]) * velocity_m_s[:2] / m)
        # specific thrust wanted along world z (Eq. 9, third row), never below 20 % of g
        az = max(z_accel_wanted_m_s2 + self.model.gravity_m_s2, 0.2 * self.model.gravity_m_s2)
        horizontal = math.hypot(acc[0], acc[1])
        max_h = az * math.tan(g.max_tilt_rad)
        tilt_limited = horizontal > max_h
        if tilt_limited:
            acc = acc * (max_h / horizontal)
        psi, dpsi, ddpsi = yaw_ref
        cpsi, spsi = math.cos(psi), math.sin(psi)
        # Eq. 9 rotated by -psi: a_fwd = s(theta)c(phi) U/m, a_left = ... s(phi) U/m
        a_fwd = cpsi * acc[0] + spsi * acc[1]
        a_side = spsi * acc[0] - cpsi * acc[1]
        thrust_acc = math.sqrt(a_fwd**2 + a_side**2 + az**2)
        phi_r = math.asin(max(-1.0, min(1.0, a_side / thrust_acc)))
        theta_r = math.atan2(a_fwd, az)
        value, rate, accel = self._filter.update(np.array([phi_r, theta_r]))
        return AttitudeCommand(
            euler_rad=np.array([value[0], value[1], psi]),
            euler_rate_rad_s=np.array([rate[0], rate[1], dpsi]),
            euler_accel_rad_s2=np.array([accel[0], accel[1], ddpsi]),
            accel_wanted_m_s2=acc,
            tilt_limited=tilt_limited,
        )
