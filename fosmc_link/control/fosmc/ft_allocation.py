"""Effectiveness-aware allocation with prioritised saturation, for the `ft` preset.

The allocation works on the thrust each rotor is to deliver, x_i (N), bounded by what
the rotor can give now: 0 <= x_i <= eta_i * b * omega_max^2, with eta_i the estimated
effectiveness (ft_effectiveness.py). The commands follow as w_i = x_i / (eta_i b
omega_max^2), u_i = sqrt(w_i): a weak rotor is asked for more so that it gives what the
law wanted, up to its full command.

Eq. 1 on the x_i (rotor 1 front, 2 right, 3 rear, 4 left; paper body frame;
control/model.py's `thrust_moments`, inverted by `rotor_thrusts`):

    U_1 = x1 + x2 + x3 + x4,  U_2 = l (x4 - x2),  U_3 = l (x3 - x1),
    U_4 = kappa (x2 + x4 - x1 - x3),  kappa = d / b.

With S13 = x1 + x3 and S24 = x2 + x4 = U_1 - S13, each rotor is fixed by (U_2, U_3,
S13); S13 is the one free parameter, and it sets the yaw moment. Priorities, as the
plain mixer's (mixer.py): the thrust first (clipped to what zero roll and pitch moments
allow), then roll and pitch, scaled together by the largest k in [0, 1] that some S13
allows (each moment first clipped to what its two rotors can give at all, so a rotor
that can only push keeps the other axis alive), then yaw: S13 as near the yaw demand's
as the bounds allow. Closed form; no iteration.

Pure floats: the controller's hot path.
"""

from __future__ import annotations

import math

from fosmc_link.control.model import QuadModel, rotor_thrusts, thrust_moments, yaw_pair_sum_n

#: below this effectiveness a rotor is taken as dead: its bound is 0
DEAD_ETA = 0.05
#: ... and it is commanded this (u) all the same, so that the effectiveness estimate keeps
#: seeing it: a rotor wrongly believed dead (a transient misread) shows it is alive
DEAD_PROBE_CMD = 0.3


def _k_limit(k: float, a: float, b: float) -> float:
    """Largest k' <= k with a + b k' >= 0 (a >= 0 assumed)."""
    if b < 0.0:
        lim = a / -b
        if lim < k:
            return lim if lim > 0.0 else 0.0
    return k


class FtAllocator:
    """U_1..U_4 -> motor commands, given per-rotor effectiveness estimates."""

    def __init__(self, model: QuadModel) -> None:
        self._x_max = model.rotor_thrust_max_n  # N, one healthy rotor
        self._arm = model.arm_m
        self._kappa = model.kappa_m

    def allocate(self, u1: float, u2: float, u3: float, u4: float,
                 eta: list[float]) -> tuple:
        """(U_1 N, U_2..U_4 N*m, eta of rotors 1..4) -> (motor commands u_i in [0, 1],
        rotor thrusts x_i N, U achieved (the believed effective U), saturated,
        (thrust scale, roll-pitch scale, yaw met))."""
        if not math.isfinite(u1 + u2 + u3 + u4):
            raise ValueError(f"U must be 4 finite numbers, got {[u1, u2, u3, u4]!r}")
        xm, arm, kap = self._x_max, self._arm, self._kappa
        e1, e2, e3, e4 = [0.0 if e < DEAD_ETA else e for e in eta]
        c1, c2, c3, c4 = 2 * e1 * xm, 2 * e2 * xm, 2 * e3 * xm, 2 * e4 * xm  # twice the bounds
        # the thrust, into what zero roll and pitch moments allow
        t_max = min(c1, c3) + min(c2, c4)
        t_scale = 1.0
        if u1 > t_max or u1 < 0.0:
            clipped = t_max if u1 > t_max else 0.0
            t_scale = clipped / u1 if u1 != 0.0 else 0.0
            u1 = clipped
        # each moment into what its own two rotors can give: x3 - x1 within [-x1 max, x3 max]
        r3, r2 = u3 / arm, u2 / arm
        b1, b2, b3, b4 = 0.5 * c1, 0.5 * c2, 0.5 * c3, 0.5 * c4
        a3 = -b1 if r3 < -b1 else b3 if r3 > b3 else r3
        a2 = -b2 if r2 < -b2 else b4 if r2 > b4 else r2
        moment_clipped = a3 != r3 or a2 != r2
        # roll and pitch together: the largest k the remaining constraints allow
        k = _k_limit(1.0, u1, -(abs(a3) + abs(a2)))
        k = _k_limit(k, c1 + c2 - u1, a3 + a2)
        k = _k_limit(k, c1 + c4 - u1, a3 - a2)
        k = _k_limit(k, c3 + c2 - u1, -a3 + a2)
        k = _k_limit(k, c3 + c4 - u1, -a3 - a2)
        a3, a2 = k * a3, k * a2
        lo13 = abs(a3)
        hi13 = min(c1 + a3, c3 - a3)
        lo24, hi24 = abs(a2), min(c2 + a2, c4 - a2)
        lo = max(lo13, u1 - hi24)
        hi = min(hi13, u1 - lo24)
        want = yaw_pair_sum_n(u1, u4, kap)
        s13 = lo if want < lo else hi if want > hi else want
        if hi < lo:  # only by rounding: the k above made the interval non-empty
            s13 = 0.5 * (lo + hi)
        x = [0.0 if v < 0.0 else v for v in rotor_thrusts(u1, s13, a2, a3)]
        cmd = [math.sqrt(min(v / (e * xm), 1.0)) if e > 0.0 else DEAD_PROBE_CMD
               for v, e in zip(x, (e1, e2, e3, e4), strict=True)]
        achieved = thrust_moments(*x, arm, kap)
        yaw_met = abs(achieved[3] - u4) <= 1e-9 + 1e-6 * abs(u4)
        saturated = t_scale < 1.0 or k < 1.0 or not yaw_met or moment_clipped
        return cmd, x, achieved, saturated, (t_scale, k, yaw_met)
