"""Reduced-attitude control of the thrust axis, for flight with yaw given up.

When yaw cannot be held (a rotor too weak, or dead), the vehicle spins about its thrust
axis and only that axis' direction is controlled: the relaxed hover of Mueller and
D'Andrea, "Stability and control of a quadrocopter despite the complete loss of one, two,
or three propellers", ICRA 2014; Sun et al., "Incremental nonlinear fault-tolerant
control of a quadrotor with complete loss of two opposing rotors", IEEE T-RO 37 (2021).

The wanted thrust direction n (world, paper frame) comes from the position loop's
acceleration. In the body frame it is n_b = R^T n, and the tilt error is
e = z_b x n_b = (-n_b,y, n_b,x, 0): body rates (p, q)_want = k_att e bring the thrust
axis onto n whatever the spin r. The rate loop asks, each control step, for a fraction
a = 1 - exp(-h / tau_rate) of the way from the rates the free motion reaches to the
rates wanted, and inverts the zero-order-hold solution of the roll-pitch dynamics

    (p, q)' = G J (p, q) + (tau - K w|w|) / I,   G = (I_r Omega + (I_z - I_x) r) / I_x,

which the rotor inertia of Table 1 makes a rotation at about 180 rad/s once a rotor is
dead (0.7 rad per 4 ms step: a difference quotient would be wrong by that angle).

Pure floats.
"""

from __future__ import annotations

import math

from fosmc_link.control.fosmc.ft_effectiveness import zoh_rotation
from fosmc_link.control.model import QuadModel


class ThrustAxisControl:
    """(wanted thrust direction, attitude, body rates, Omega) -> roll and pitch moments."""

    def __init__(self, model: QuadModel, dt_s: float, attitude_gain_1_s: float,
                 rate_time_constant_s: float) -> None:
        self._h = dt_s
        self._k = attitude_gain_1_s
        self._a = 1.0 - math.exp(-dt_s / rate_time_constant_s)
        ix, iy, iz = model.inertia_kg_m2
        self._terms = (ix, iy, iz, model.gyroscopic_sign * model.rotor_inertia_kg_m2,
                       model.rot_drag_coeff_n_m_s2[0], model.rot_drag_coeff_n_m_s2[1])

    def moments(self, n_world: tuple[float, float, float], phi: float, theta: float,
                psi: float, p: float, q: float, r: float,
                rotor_speed_sum_rad_s: float) -> tuple[float, float]:
        """U_2, U_3 (N*m) that turn the thrust axis towards n."""
        nx, ny, nz = n_world
        cphi, sphi, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        # n in the body frame: R^T n, R = Rz(psi) Ry(theta) Rx(phi); its z is z_b . n
        bx = cpsi * cth * nx + spsi * cth * ny - sth * nz
        by = ((cpsi * sth * sphi - spsi * cphi) * nx + (spsi * sth * sphi + cpsi * cphi) * ny
              + cth * sphi * nz)
        bz = ((cpsi * sth * cphi + spsi * sphi) * nx + (spsi * sth * cphi - cpsi * sphi) * ny
              + cth * cphi * nz)
        ex, ey = -by, bx
        if bz < 0.0:  # beyond 90 degrees: turn at the full rate the short way
            norm = math.hypot(ex, ey) or 1.0
            ex, ey = ex / norm, ey / norm
        k = self._k
        pw, qw = k * ex, k * ey
        ix, iy, iz, ir, kax, kay = self._terms
        g = (ir * rotor_speed_sum_rad_s + (iz - ix) * r) / ix
        c, s, ga, gb = zoh_rotation(g, self._h)
        pf, qf = c * p - s * q, s * p + c * q  # where the free motion goes in one step
        a = self._a
        dp, dq = a * (pw - pf), a * (qw - qf)
        u2 = ix * (ga * dp + gb * dq) + kax * p * abs(p)
        u3 = iy * (-gb * dp + ga * dq) + kay * q * abs(q)
        return u2, u3
