"""Per-rotor effectiveness from what the controller sees: its own commands and the state.

Between two states h apart the vehicle felt the thrust and moments of the commands sent
in between. From the change of velocity and body rates (paper frame), Eq. 9-10 give

    U_1 = (m a + K_d v + m g e_z) . z_b                   (thrust along the body z axis)
    (p, q)_k = R(G h) (p, q)_{k-1} + Gamma(G h) (tau - K w|w|) / I    (roll, pitch)
    U_4 = I_z (r_k - r_{k-1}) / h - (I_x - I_y) p q + K_az r |r|      (yaw)

with G = (I_r Omega + (I_z - I_x) r) / I_x the gyroscopic rate: the rotor inertia of
Table 1 makes it about 180 rad/s with a rotor dead, 0.7 rad per 4 ms control step, so
roll and pitch are solved with the exact zero-order-hold solution of that rotation,
not with a difference quotient. Eq. 1 inverted gives each rotor's thrust x_i (N);
against the thrust its command asks of a healthy rotor, b (u_i omega_max)^2, a
low-pass filtered ratio is the effectiveness eta_i (1 = healthy, 0 = dead). It is held
while a rotor is asked for too little to tell (below `min_share` of its maximum).

It sees the sum of what acts, so it also takes in a mass mismatch (eta scales with
m_true / m_believed) and disturbances (a 0.5 m/s^2 one shifts eta by about 0.03): the
allocation then gives what the law asked, which is the point. It never reads the
injected fault. Pure floats.
"""

from __future__ import annotations

import math

from fosmc_link.control.model import QuadModel, rotor_thrusts, yaw_pair_sum_n


def zoh_rotation(g_rad_s: float, h_s: float) -> tuple[float, float, float, float]:
    """(cos, sin) of the rotation G h and the two entries (a, b) of Gamma^-1 =
    [[a, b], [-b, a]] for x' = G J x + v, J = [[0, -1], [1, 0]], v held over h."""
    th = g_rad_s * h_s
    c, s = math.cos(th), math.sin(th)
    if abs(th) < 1e-6:
        return c, s, 1.0 / h_s, 0.5 * g_rad_s
    f = g_rad_s / (2.0 * (1.0 - c))
    return c, s, f * s, f * (1.0 - c)


class EffectivenessEstimator:
    """eta_1..eta_4 from consecutive states and the commands held between them."""

    def __init__(self, model: QuadModel, dt_s: float, filter_s: float,
                 min_share: float = 0.05, moment_gate_n_m: float = math.inf) -> None:
        self._h = dt_s
        self.moment_gate_n_m = moment_gate_n_m
        self._alpha = 1.0 - math.exp(-dt_s / filter_s)
        self._x_max = model.rotor_thrust_max_n
        self._min = min_share * self._x_max
        ix, iy, iz = model.inertia_kg_m2
        self._terms = (model.mass_kg, model.gravity_m_s2, *model.drag_coeff_n_s_m, ix, iy, iz,
                       *model.rot_drag_coeff_n_m_s2,
                       model.gyroscopic_sign * model.rotor_inertia_kg_m2,
                       model.arm_m, model.kappa_m, model.omega_max_rad_s)
        self.reset()

    def reset(self) -> None:
        self.eta = [1.0, 1.0, 1.0, 1.0]
        self._eta_root = [1.0, 1.0, 1.0, 1.0]  # sqrt(eta_i), taken when eta_i changes
        self._prev = None
        self._x_meas = [0.0] * 4
        self._x_cmd = [0.0] * 4
        self.isolated: int | None = None

    def rotor_speed_sum(self, cmd: list[float]) -> float:
        """Omega of the gyroscopic terms (rad/s) for the commands `cmd`, each rotor at the
        speed its estimated effectiveness leaves it (w = eta u^2)."""
        om = self._terms[-1]
        e = self._eta_root
        return om * (-e[0] * cmd[0] + e[1] * cmd[1] - e[2] * cmd[2] + e[3] * cmd[3])

    def update(self, state: tuple[float, ...], cmd: list[float] | None,
               moment_n_m: float = 0.0) -> list[float]:
        """Take the state (its 16 floats, frames.state_values' order) reached under `cmd`
        (the last commands sent, u_i; None before the first); returns eta (the list held:
        read it, never write it, as its roots are kept beside it).
        `moment_n_m`: the roll-pitch moment those commands asked for (N*m); above
        `moment_gate_n_m` eta is held, since an inertia the model has wrong would read a
        large commanded moment as rotors that do not deliver."""
        prev, self._prev = self._prev, state
        if prev is None or cmd is None or moment_n_m > self.moment_gate_n_m:
            return self.eta
        m, g, kdx, kdy, kdz, ix, iy, iz, kax, kay, kaz, ir, arm, kap, _ = self._terms
        h = self._h
        (_, _, _, _, vx, vy, vz, phi, theta, psi, _, _, _, p, q, r) = state
        vx0, vy0, vz0 = prev[4], prev[5], prev[6]
        p0, q0, r0 = prev[13], prev[14], prev[15]
        cphi, sphi, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        fx = m * (vx - vx0) / h + kdx * vx
        fy = m * (vy - vy0) / h + kdy * vy
        fz = m * (vz - vz0) / h + kdz * vz + m * g
        u1 = (fx * (sth * cphi * cpsi + sphi * spsi) + fy * (sth * cphi * spsi - sphi * cpsi)
              + fz * cth * cphi)
        rm = 0.5 * (r + r0)
        gyro = (ir * self.rotor_speed_sum(cmd) + (iz - ix) * rm) / ix
        c, s, ga, gb = zoh_rotation(gyro, h)
        dp, dq = p - (c * p0 - s * q0), q - (s * p0 + c * q0)
        pm, qm = 0.5 * (p + p0), 0.5 * (q + q0)
        u2 = ix * (ga * dp + gb * dq) + kax * pm * abs(pm)
        u3 = iy * (-gb * dp + ga * dq) + kay * qm * abs(qm)
        u4 = iz * (r - r0) / h - (ix - iy) * pm * qm + kaz * rm * abs(rm)
        meas = rotor_thrusts(u1, yaw_pair_sum_n(u1, u4, kap), u2 / arm, u3 / arm)
        a, xm, lo = self._alpha, self._x_max, self._min
        xf, xc, eta, root = self._x_meas, self._x_cmd, self.eta, self._eta_root
        only = self.isolated
        for i in range(4):
            xf[i] += a * (meas[i] - xf[i])
            xc[i] += a * (xm * cmd[i] * cmd[i] - xc[i])
            if xc[i] > lo and (only is None or i == only):
                e = xf[i] / xc[i]
                e = 0.0 if e < 0.0 else 1.5 if e > 1.5 else e
                eta[i], root[i] = e, math.sqrt(e)  # the root once, for rotor_speed_sum
        return eta
