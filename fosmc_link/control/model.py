"""The controller's belief of the plant: Eq. 1 and Eq. 9-10 of Shi et al. (2020).

Everything here is in the paper's frame: world x north, y west, z up; body x
forward, y left, z up; Euler angles (phi, theta, psi) in that frame
(docs/frames.md). Pure numpy; no JSBSim.

Errata applied (docs/controller.md): f_2, f_3, f_4 in the three attitude rows (Eq. 10 prints
f_2 thrice); rotational drag -K*rate*|rate| (Eq. 7 prints -K*rate^2, which pushes
one way whatever the direction of rotation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import fosmc_aircraft
import numpy as np


@dataclass(frozen=True, slots=True)
class QuadModel:
    """Table 1 as the controller believes it, SI units: the fields of `fosmc_aircraft.Vehicle`
    the control laws use (`from_vehicle`), changed by a mission for model-mismatch tests."""

    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: tuple[float, float, float]
    arm_m: float
    thrust_coeff_n_s2: float
    yaw_coeff_n_m_s2: float
    rotor_inertia_kg_m2: float
    drag_coeff_n_s_m: tuple[float, float, float]
    rot_drag_coeff_n_m_s2: tuple[float, float, float]
    omega_max_rad_s: float
    gyroscopic_sign: float = 1.0

    @classmethod
    def default(cls) -> QuadModel:
        """The shipped vehicle (aircraft/fosmc_quad/params.toml, parsed once per process)."""
        return cls.from_vehicle(fosmc_aircraft.load_vehicle())

    @classmethod
    def from_vehicle(cls, vehicle: fosmc_aircraft.Vehicle) -> QuadModel:
        """The belief that `vehicle` is the plant (its Table 1 and motor values)."""
        return cls(**{f.name: getattr(vehicle, f.name) for f in dataclasses.fields(cls)})

    def replace(self, **changes: Any) -> QuadModel:
        return dataclasses.replace(self, **changes)

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def omega_sq_max(self) -> float:
        return self.omega_max_rad_s**2

    @property
    def rotor_thrust_max_n(self) -> float:
        """b omega_max^2: one healthy rotor's thrust at full command (N)."""
        return self.thrust_coeff_n_s2 * self.omega_sq_max

    @property
    def kappa_m(self) -> float:
        """kappa = d / b: a rotor's reaction torque per newton of its thrust (m), the yaw row
        of Eq. 1 on rotor thrusts (`thrust_moments`)."""
        return self.yaw_coeff_n_m_s2 / self.thrust_coeff_n_s2


def mixer_matrix(model: QuadModel) -> np.ndarray:
    """M of Eq. 1: [U_z, U_phi, U_theta, U_psi] = M @ Omega^2 (N, N*m), paper body frame,
    for the believed rotor constants (`fosmc_aircraft.mixer_rows`)."""
    return np.array(fosmc_aircraft.mixer_rows(model))


def thrust_moments(x1: float, x2: float, x3: float, x4: float, arm_m: float,
                   kappa_m: float) -> list[float]:
    """Eq. 1 on the rotor thrusts x_i = b Omega_i^2 (N; rotor 1 front, 2 right, 3 rear,
    4 left): [U_1 (N), U_2, U_3, U_4 (N*m)], paper body frame, `mixer_matrix` with b taken
    into the x_i. The form of the fault-tolerant allocation and the effectiveness estimate,
    whose rotors are bounded in thrust (a weak rotor gives a share of b Omega^2)."""
    return [x1 + x2 + x3 + x4, arm_m * (x4 - x2), arm_m * (x3 - x1),
            kappa_m * (x2 + x4 - x1 - x3)]


def yaw_pair_sum_n(u1_n: float, u4_n_m: float, kappa_m: float) -> float:
    """S13 = x1 + x3 (N), the thrust of rotors 1 and 3 that makes U_1 and U_4 in Eq. 1 on
    thrusts; x2 + x4 = U_1 - S13."""
    return 0.5 * (u1_n - u4_n_m / kappa_m)


def rotor_thrusts(u1_n: float, s13_n: float, x4_minus_x2_n: float,
                  x3_minus_x1_n: float) -> list[float]:
    """Eq. 1 on thrusts inverted: x_1..x_4 (N) for the total U_1, the pair sum S13
    (`yaw_pair_sum_n`) and the two differences U_2 / l and U_3 / l."""
    s24 = u1_n - s13_n
    return [0.5 * (s13_n - x3_minus_x1_n), 0.5 * (s24 - x4_minus_x2_n),
            0.5 * (s13_n + x3_minus_x1_n), 0.5 * (s24 + x4_minus_x2_n)]


def rotor_speed_sum(omega_rad_s: np.ndarray) -> float:
    """Omega of the gyroscopic terms: sum (-1)^i Omega_i = -O1 + O2 - O3 + O4."""
    o = omega_rad_s
    return float(-o[0] + o[1] - o[2] + o[3])


def paper_dynamics(
    model: QuadModel,
    x: np.ndarray,
    omega_rad_s: np.ndarray,
    fault_u: np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
    wind_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """Time derivative of Eq. 9-10.

    x = [x, y, z, phi, theta, psi, xdot, ydot, zdot, phidot, thetadot, psidot] (paper frame).
    `fault_u` = f_1..f_4 added to U_1..U_4 (N, N*m); `disturbance` = d_x, d_y, d_z
    (m/s^2), d_phi, d_theta, d_psi (rad/s^2); `wind_m_s`: air velocity over ground
    (paper frame); drag acts on the velocity relative to it.
    """
    u = mixer_matrix(model) @ (omega_rad_s**2)
    if fault_u is not None:
        u = u + fault_u
    d = np.zeros(6) if disturbance is None else disturbance
    m, g = model.mass_kg, model.gravity_m_s2
    ix, iy, iz = model.inertia_kg_m2
    kdx, kdy, kdz = model.drag_coeff_n_s_m
    kax, kay, kaz = model.rot_drag_coeff_n_m_s2
    ir = model.gyroscopic_sign * model.rotor_inertia_kg_m2
    om = rotor_speed_sum(omega_rad_s)
    phi, theta, psi = x[3], x[4], x[5]
    vx, vy, vz = x[6], x[7], x[8]  # air-relative from here on
    if wind_m_s is not None:
        vx, vy, vz = vx - wind_m_s[0], vy - wind_m_s[1], vz - wind_m_s[2]
    dphi, dtheta, dpsi = x[9], x[10], x[11]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    uz = u[0]
    ddx = (sth * cphi * cpsi + sphi * spsi) * uz / m - kdx * vx / m + d[0]
    ddy = (sth * cphi * spsi - sphi * cpsi) * uz / m - kdy * vy / m + d[1]
    ddz = cth * cphi * uz / m - g - kdz * vz / m + d[2]
    ddphi = ((iy - iz) / ix * dtheta * dpsi - kax * dphi * abs(dphi) / ix
             - ir / ix * om * dtheta + u[1] / ix + d[3])
    ddtheta = ((iz - ix) / iy * dphi * dpsi - kay * dtheta * abs(dtheta) / iy
               + ir / iy * om * dphi + u[2] / iy + d[4])
    ddpsi = (ix - iy) / iz * dphi * dtheta - kaz * dpsi * abs(dpsi) / iz + u[3] / iz + d[5]
    return np.array([x[6], x[7], x[8], dphi, dtheta, dpsi, ddx, ddy, ddz, ddphi, ddtheta, ddpsi])


def rk4_step(model: QuadModel, x: np.ndarray, omega_rad_s: np.ndarray, dt_s: float,
             fault_u: np.ndarray | None = None, disturbance: np.ndarray | None = None,
             wind_m_s: np.ndarray | None = None) -> np.ndarray:
    """One classical Runge-Kutta step of Eq. 9-10 with inputs held over the step."""
    def f(xx: np.ndarray) -> np.ndarray:
        return paper_dynamics(model, xx, omega_rad_s, fault_u, disturbance, wind_m_s)

    k1 = f(x)
    k2 = f(x + 0.5 * dt_s * k1)
    k3 = f(x + 0.5 * dt_s * k2)
    k4 = f(x + dt_s * k3)
    return x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
