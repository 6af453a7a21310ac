"""The outer loop the paper leaves out: x, y errors -> phi_r, theta_r.

A PID on the horizontal position error, with the reference acceleration fed
forward and the translational drag compensated, gives the horizontal acceleration
wanted. Inverting Eq. 9 for the yaw reference and the thrust that the z channel
needs turns it into roll and pitch references. A critically damped second-order
command filter then gives phi_r, theta_r with smooth first and second derivatives
for Eq. 38-39 (never finite differences of a noisy signal).

One path: `PositionLoop.update` and `CommandFilter.update` on Python floats are the
implementation (the controllers' hot path); `AttitudeCommand` is their answer as a record.

Paper frame throughout: world x north, y west, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fosmc_link.control.base import require_finite_nonnegative
from fosmc_link.control.model import QuadModel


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
        require_finite_nonnegative(self, "position gain", (
            "kp", "kd", "ki", "integral_limit_m_s2", "integral_zone_m", "max_tilt_rad",
            "filter_omega_rad_s"))
        if not 0 < self.max_tilt_rad < math.pi / 2:
            raise ValueError("max_tilt_rad must be in (0, pi/2)")
        if self.filter_omega_rad_s <= 0:
            raise ValueError("filter_omega_rad_s must be > 0")


class CommandFilter:
    """x'' = w^2 (r - x) - 2 w x', integrated exactly over each step for a held input, for
    the two channels phi_r, theta_r.

    One path, written out for the two channels on floats: the controllers' hot path."""

    def __init__(self, omega_rad_s: float, dt_s: float) -> None:
        w, h = omega_rad_s, dt_s
        e = math.exp(-w * h)
        # state transition of the critically damped pair, and its input column
        self._a = ((e * (1 + w * h), e * h), (-w * w * h * e, e * (1 - w * h)))
        self._b = (1.0 - e * (1 + w * h), w * w * h * e)
        self._w = w
        self.x = [0.0, 0.0]
        self.v = [0.0, 0.0]
        self._started = False

    def reset(self, value: list[float] | None = None) -> None:
        """At rest at `value` (two floats), or at 0 and started by the first `update`'s target."""
        self.x = [0.0, 0.0] if value is None else [float(v) for v in value]
        self.v = [0.0, 0.0]
        self._started = value is not None

    def update(self, t0: float, t1: float) -> tuple[float, ...]:
        """Advance one step toward the targets (t0, t1); returns (x0, x1, v0, v1, a0, a1):
        value, rate and acceleration of each channel."""
        if not self._started:
            self.reset([t0, t1])
        (a00, a01), (a10, a11) = self._a
        b0, b1 = self._b
        (p0, p1), (q0, q1) = self.x, self.v
        x0, x1 = a00 * p0 + a01 * q0 + b0 * t0, a00 * p1 + a01 * q1 + b0 * t1
        v0, v1 = a10 * p0 + a11 * q0 + b1 * t0, a10 * p1 + a11 * q1 + b1 * t1
        self.x, self.v = [x0, x1], [v0, v1]
        w2, w = self._w**2, self._w
        return x0, x1, v0, v1, w2 * (t0 - x0) - 2 * w * v0, w2 * (t1 - x1) - 2 * w * v1


class AttitudeCommand(NamedTuple):
    """The position loop's answer. A NamedTuple: immutable like a frozen dataclass, at a
    third of its construction cost (built every control step)."""

    euler_rad: tuple[float, float, float]  # phi_r, theta_r (filtered), psi_r
    euler_rate_rad_s: tuple[float, float, float]
    euler_accel_rad_s2: tuple[float, float, float]
    accel_wanted_m_s2: tuple[float, float]  # horizontal acceleration asked for, after limits
    tilt_limited: bool


class PositionLoop:
    """x, y tracking through roll and pitch references (paper frame), on floats."""

    def __init__(self, model: QuadModel, gains: PositionGains, dt_s: float) -> None:
        self._model = model
        self._gains = gains
        self.dt_s = dt_s
        self._filter = CommandFilter(gains.filter_omega_rad_s, dt_s)
        # the gains and model terms each step reads, looked up once (both are frozen)
        kdx, kdy, _ = model.drag_coeff_n_s_m
        self._terms = (gains.kp, gains.kd, gains.ki, model.mass_kg, kdx, kdy,
                       model.gravity_m_s2, 0.2 * model.gravity_m_s2,
                       math.tan(gains.max_tilt_rad))
        self.reset()

    @property
    def model(self) -> QuadModel:
        return self._model

    @property
    def gains(self) -> PositionGains:
        """Read at construction (the step uses terms computed from them then)."""
        return self._gains

    @property
    def integral(self) -> np.ndarray:
        """The x, y error integrals (m*s): a copy."""
        return np.array(self._integral)

    def reset(self) -> None:
        self._integral = [0.0, 0.0]
        self._filter.reset()

    def update(self, position_m: list[float], velocity_m_s: list[float],
               ref_position_m: list[float], ref_velocity_m_s: list[float],
               ref_accel_m_s2: list[float], z_accel_wanted_m_s2: float,
               yaw_ref: tuple[float, float, float], *, yaw_measured_rad: float | None = None,
               integrate: bool = True) -> AttitudeCommand:
        """Vectors as sequences of floats (x, y, z; only x and y are used here). The tilt is
        computed for the reference yaw, or for `yaw_measured_rad` (rad) if given; with
        `integrate` False the x-y integral is held this step (anti-windup)."""
        kp, kd, ki, m, kdx, kdy, gravity, floor, tan_max_tilt = self._terms
        ex, ey = ref_position_m[0] - position_m[0], ref_position_m[1] - position_m[1]
        dex, dey = ref_velocity_m_s[0] - velocity_m_s[0], ref_velocity_m_s[1] - velocity_m_s[1]
        ix, iy = self._integral
        if ki > 0 and integrate:
            g = self.gains
            bound = g.integral_limit_m_s2 / ki
            zone, h = g.integral_zone_m, self.dt_s
            # clamps as conditional expressions: a seventh of min(max())'s cost
            ix += (ex if abs(ex) < zone else 0.0) * h
            iy += (ey if abs(ey) < zone else 0.0) * h
            ix = -bound if ix < -bound else bound if ix > bound else ix
            iy = -bound if iy < -bound else bound if iy > bound else iy
            self._integral = [ix, iy]
        ax = (ref_accel_m_s2[0] + kp * ex + kd * dex + ki * ix
              + kdx * velocity_m_s[0] / m)
        ay = (ref_accel_m_s2[1] + kp * ey + kd * dey + ki * iy
              + kdy * velocity_m_s[1] / m)
        # specific thrust wanted along world z (Eq. 9, third row), never below 20 % of g
        az = z_accel_wanted_m_s2 + gravity
        az = floor if floor > az else az  # max(az, floor), NaN kept
        horizontal = math.hypot(ax, ay)
        max_h = az * tan_max_tilt
        tilt_limited = horizontal > max_h
        if tilt_limited:
            k = max_h / horizontal
            ax, ay = ax * k, ay * k
        psi, dpsi, ddpsi = yaw_ref
        tilt_psi = psi if yaw_measured_rad is None else yaw_measured_rad
        cpsi, spsi = math.cos(tilt_psi), math.sin(tilt_psi)
        # Eq. 9 rotated by -psi: a_fwd = s(theta)c(phi) U/m, a_left = ... s(phi) U/m
        a_fwd = cpsi * ax + spsi * ay
        a_side = spsi * ax - cpsi * ay
        thrust_acc = math.sqrt(a_fwd**2 + a_side**2 + az**2)
        sin_phi = a_side / thrust_acc
        phi_r = math.asin(-1.0 if sin_phi < -1.0 else 1.0 if sin_phi > 1.0 else sin_phi)
        theta_r = math.atan2(a_fwd, az)
        phi_f, theta_f, dphi_f, dtheta_f, ddphi_f, ddtheta_f = self._filter.update(phi_r,
                                                                                   theta_r)
        return AttitudeCommand(
            euler_rad=(phi_f, theta_f, psi),
            euler_rate_rad_s=(dphi_f, dtheta_f, dpsi),
            euler_accel_rad_s2=(ddphi_f, ddtheta_f, ddpsi),
            accel_wanted_m_s2=(ax, ay),
            tilt_limited=tilt_limited,
        )
