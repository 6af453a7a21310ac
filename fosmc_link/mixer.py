"""Control allocation: U_1..U_4 -> Omega^2 -> normalised motor commands (inverse of Eq. 1).

Saturation keeps the thrust first, then roll and pitch, and gives up yaw first:
yaw authority is tiny on this vehicle (d/b = 0.024 m), and a clipping mixer that
honours a yaw demand drives two motors to zero (NOTES 2.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fosmc_link.model import QuadModel, mixer_matrix


@dataclass(frozen=True, slots=True)
class MixerOutput:
    motor_cmd: np.ndarray  # u_i in [0, 1], rotor 1 front, 2 right, 3 rear, 4 left
    omega_sq_rad2_s2: np.ndarray
    u_achieved: np.ndarray  # M @ Omega^2 actually commanded
    saturated: bool
    thrust_scale: float  # 1 = thrust as asked
    roll_pitch_scale: float
    yaw_scale: float


def _max_scale(base: np.ndarray, delta: np.ndarray, upper: float) -> float:
    """Largest k in [0, 1] with 0 <= base + k*delta <= upper (base assumed inside)."""
    k = 1.0
    for b, dv in zip(base.tolist(), delta.tolist(), strict=True):
        if dv > 0.0 and b + dv > upper:
            k = min(k, (upper - b) / dv)
        elif dv < 0.0 and b + dv < 0.0:
            k = min(k, -b / dv)
    return max(0.0, k)


class Mixer:
    """Inverse of Eq. 1 with prioritised saturation."""

    def __init__(self, model: QuadModel) -> None:
        self.model = model
        self.matrix = mixer_matrix(model)
        self.inverse = np.linalg.inv(self.matrix)
        self._upper = model.omega_sq_max
        self._omega_max = model.omega_max_rad_s

    def omega_sq(self, u: np.ndarray) -> np.ndarray:
        """Unconstrained M^-1 U (may be negative or above the motor limit)."""
        return self.inverse @ np.asarray(u, dtype=float)

    def __call__(self, u: np.ndarray) -> MixerOutput:
        u = np.asarray(u, dtype=float)
        if u.shape != (4,) or not math.isfinite(float(u.sum())):
            raise ValueError(f"U must be 4 finite numbers, got {u!r}")
        inv, upper = self.inverse, self._upper
        thrust_part = inv[:, 0] * u[0]
        rp_part = inv[:, 1] * u[1] + inv[:, 2] * u[2]
        yaw_part = inv[:, 3] * u[3]
        full = thrust_part + rp_part + yaw_part
        thrust_scale = rp_scale = yaw_scale = 1.0
        if full.min() >= 0.0 and full.max() <= upper:
            omega_sq = full
            saturated = False
        else:
            saturated = True
            # thrust alone: every motor carries U_z/4b; clip it into [0, upper]
            per_motor = float(thrust_part[0])
            if per_motor > upper or per_motor < 0.0:
                clipped = min(max(per_motor, 0.0), upper)
                thrust_scale = clipped / per_motor if per_motor != 0.0 else 0.0
                thrust_part = np.full(4, clipped)
            rp_scale = _max_scale(thrust_part, rp_part, upper)
            base = thrust_part + rp_scale * rp_part
            # strict priority: no yaw at all unless roll and pitch were met in full
            yaw_scale = _max_scale(base, yaw_part, upper) if rp_scale >= 1.0 else 0.0
            omega_sq = np.clip(base + yaw_scale * yaw_part, 0.0, upper)
        motor_cmd = np.sqrt(omega_sq) / self._omega_max
        return MixerOutput(
            motor_cmd=motor_cmd,
            omega_sq_rad2_s2=omega_sq,
            u_achieved=self.matrix @ omega_sq,
            saturated=saturated,
            thrust_scale=thrust_scale,
            roll_pitch_scale=rp_scale,
            yaw_scale=yaw_scale,
        )

    def omega_from_cmd(self, motor_cmd: np.ndarray) -> np.ndarray:
        """Rotor speeds the commands give on the believed motor (Omega = u * omega_max)."""
        return np.clip(np.asarray(motor_cmd, dtype=float), 0.0, 1.0) * self._omega_max


def hover_command(model: QuadModel) -> float:
    return math.sqrt(model.hover_thrust_n / (4 * model.thrust_coeff_n_s2)) / model.omega_max_rad_s
