"""Control allocation: U_1..U_4 -> Omega^2 -> normalised motor commands (inverse of Eq. 1).

Saturation keeps the thrust first, then roll and pitch, and gives up yaw first:
yaw authority is tiny on this vehicle (d/b = 0.024 m), and a clipping mixer that
honours a yaw demand drives two motors to zero (docs/controller.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import fosmc_aircraft
import numpy as np

from fosmc_link.control.model import QuadModel, mixer_matrix


@dataclass(frozen=True, slots=True)
class MixerOutput:
    motor_cmd: np.ndarray  # u_i in [0, 1], rotor 1 front, 2 right, 3 rear, 4 left
    omega_sq_rad2_s2: np.ndarray
    u_achieved: np.ndarray  # M @ Omega^2 actually commanded
    saturated: bool
    thrust_scale: float  # 1 = thrust as asked
    roll_pitch_scale: float
    yaw_scale: float


def _max_scale(base: list[float], delta: list[float], upper: float) -> float:
    """Largest k in [0, 1] with 0 <= base + k*delta <= upper (base assumed inside)."""
    k = 1.0
    for b, dv in zip(base, delta, strict=True):
        if dv > 0.0 and b + dv > upper:
            k = min(k, (upper - b) / dv)
        elif dv < 0.0 and b + dv < 0.0:
            k = min(k, -b / dv)
    return max(0.0, k)


class Mixer:
    """Inverse of Eq. 1 with prioritised saturation.

    `allocate` works on four floats (the controllers' hot path: numpy costs more than the
    arithmetic on 4-vectors); calling the mixer returns the same as a `MixerOutput`."""

    def __init__(self, model: QuadModel) -> None:
        self.model = model
        self.matrix = mixer_matrix(model)
        self.inverse = np.linalg.inv(self.matrix)
        self._upper = model.omega_sq_max
        self._omega_max = float(model.omega_max_rad_s)
        self._columns = tuple(tuple(col) for col in self.inverse.T.tolist())  # per U_j
        self._rows = tuple(tuple(row) for row in self.matrix.tolist())

    def omega_sq(self, u: np.ndarray) -> np.ndarray:
        """Unconstrained M^-1 U (may be negative or above the motor limit)."""
        return self.inverse @ np.asarray(u, dtype=float)

    def __call__(self, u: np.ndarray) -> MixerOutput:
        arr = np.asarray(u, dtype=float)
        if arr.shape != (4,):
            raise ValueError(f"U must be 4 finite numbers, got {u!r}")
        cmd, omega_sq, achieved, saturated, scales = self.allocate(*arr.tolist())
        return MixerOutput(motor_cmd=np.array(cmd), omega_sq_rad2_s2=np.array(omega_sq),
                           u_achieved=np.array(achieved), saturated=saturated,
                           thrust_scale=scales[0], roll_pitch_scale=scales[1],
                           yaw_scale=scales[2])

    def allocate(self, u1: float, u2: float, u3: float, u4: float) -> tuple:
        """U_1 (N), U_2..U_4 (N*m) -> (motor commands, Omega^2, U achieved, saturated,
        (thrust, roll-pitch, yaw scale)); lists of 4 floats, motors 1..4."""
        if not math.isfinite(u1 + u2 + u3 + u4):
            raise ValueError(f"U must be 4 finite numbers, got {[u1, u2, u3, u4]!r}")
        upper = self._upper
        # four motors written out: a third of the cost of zips and comprehensions
        (a0, a1, a2, a3), (b0, b1, b2, b3), (d0, d1, d2, d3), (e0, e1, e2, e3) = self._columns
        thrust_part = [a0 * u1, a1 * u1, a2 * u1, a3 * u1]
        rp_part = [b0 * u2 + d0 * u3, b1 * u2 + d1 * u3, b2 * u2 + d2 * u3, b3 * u2 + d3 * u3]
        yaw_part = [e0 * u4, e1 * u4, e2 * u4, e3 * u4]
        f0 = thrust_part[0] + rp_part[0] + yaw_part[0]
        f1 = thrust_part[1] + rp_part[1] + yaw_part[1]
        f2 = thrust_part[2] + rp_part[2] + yaw_part[2]
        f3 = thrust_part[3] + rp_part[3] + yaw_part[3]
        thrust_scale = rp_scale = yaw_scale = 1.0
        if (0.0 <= f0 <= upper and 0.0 <= f1 <= upper and 0.0 <= f2 <= upper
                and 0.0 <= f3 <= upper):
            omega_sq = [f0, f1, f2, f3]
            saturated = False
        else:
            saturated = True
            # thrust alone: every motor carries U_z/4b; clip it into [0, upper]
            per_motor = thrust_part[0]
            if per_motor > upper or per_motor < 0.0:
                clipped = min(max(per_motor, 0.0), upper)
                thrust_scale = clipped / per_motor if per_motor != 0.0 else 0.0
                thrust_part = [clipped] * 4
            rp_scale = _max_scale(thrust_part, rp_part, upper)
            base = [t + rp_scale * r for t, r in zip(thrust_part, rp_part, strict=True)]
            # strict priority: no yaw at all unless roll and pitch were met in full
            yaw_scale = _max_scale(base, yaw_part, upper) if rp_scale >= 1.0 else 0.0
            # clamps as conditional expressions: a seventh of min(max())'s cost
            omega_sq = [0.0 if x < 0.0 else upper if x > upper else x
                        for b, y in zip(base, yaw_part, strict=True) for x in (b + yaw_scale * y,)]
        w0, w1, w2, w3 = omega_sq
        om_max = self._omega_max
        sqrt = math.sqrt
        motor_cmd = [sqrt(w0) / om_max, sqrt(w1) / om_max, sqrt(w2) / om_max, sqrt(w3) / om_max]
        (r00, r01, r02, r03), (r10, r11, r12, r13), (r20, r21, r22, r23), \
            (r30, r31, r32, r33) = self._rows
        achieved = [r00 * w0 + r01 * w1 + r02 * w2 + r03 * w3,
                    r10 * w0 + r11 * w1 + r12 * w2 + r13 * w3,
                    r20 * w0 + r21 * w1 + r22 * w2 + r23 * w3,
                    r30 * w0 + r31 * w1 + r32 * w2 + r33 * w3]
        return motor_cmd, omega_sq, achieved, saturated, (thrust_scale, rp_scale, yaw_scale)

    def omega_from_cmd(self, motor_cmd) -> list[float]:  # noqa: ANN001 - 4 numbers
        """Rotor speeds (rad/s) the commands give on the believed motor (Omega = u * omega_max,
        u clamped to [0, 1])."""
        om = self._omega_max
        return [(0.0 if c < 0.0 else 1.0 if c > 1.0 else c) * om
                for c in map(float, motor_cmd)]


def hover_command(model: QuadModel) -> float:
    """Normalised motor command u that holds hover on the believed vehicle, four equal
    motors (`fosmc_aircraft.hover_command`)."""
    return fosmc_aircraft.hover_command(model)
