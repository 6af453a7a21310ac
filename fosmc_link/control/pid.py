"""Cascaded PID baseline in the style of PX4's multicopter controller.

The cascade follows PX4's mc_pos_control (PositionControl), mc_att_control
(AttitudeControl) and mc_rate_control (RateControl):

1. position P (per axis) -> velocity setpoint, plus the reference velocity fed
   forward, limited (horizontal norm, and separately up / down);
2. velocity PID (integral with anti-windup, derivative on the measured
   velocity) -> acceleration setpoint, plus the reference acceleration fed forward;
3. thrust vector = acceleration setpoint + g, with vertical priority: the vertical
   part is clipped to the thrust limits, the horizontal part to the tilt limit and
   to what the thrust limit leaves;
4. attitude setpoint: phi_r, theta_r from the thrust direction (the inversion of
   Eq. 9 that `fosmc_link.control.position_loop.PositionLoop` uses), psi_r = reference yaw;
5. attitude P on the quaternion error with PX4's reduced-attitude yaw weighting,
   plus the reference yaw rate fed forward -> body rate setpoint (limited);
6. rate PID (derivative on the measured rate) -> body angular acceleration, times
   the believed inertia -> U_2..U_4 (N*m); U_1 = mass * |thrust acceleration| (N);
7. the project's `Mixer` (thrust first, then roll and pitch, yaw given up first).

PX4 normalises its rate-loop output to [-1, 1] of the actuator range; here the rate
gains act on angular acceleration (rad/s^2), so they are PX4's gains times the
vehicle's angular-acceleration authority, and multiplying by the inertia gives the
moments. No model terms beyond mass, inertia, g and the thrust range are used.

One path: `PidController.update` on numpy 3-vectors is the implementation (it has no
float twin; the offboard process flies it through `update` and logs its record).

Frames and units: the paper's frame throughout (world x north, y west, z up; body
x forward, y left, z up; Euler angles (phi, theta, psi) ZYX in that frame), SI units,
angles in rad. Pure: the caller owns the clock, the transport and the log.

Anti-windup: the velocity integrators follow PX4 (tracking anti-windup on the
horizontal acceleration that the tilt / thrust limits removed; vertical integration
stopped in the direction of a thrust limit). Both integrator sets are updated after
the mixer has run, and an axis the mixer could not give in full does not integrate
in the direction that would ask for more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fosmc_link.control.base import (
    Controller,
    ControllerKind,
    ControlOutput,
    check_finite,
    require_finite_nonnegative,
)
from fosmc_link.control.frames import VehicleState
from fosmc_link.control.mixer import Mixer, MixerOutput
from fosmc_link.control.model import QuadModel
from fosmc_link.control.trajectories import FlatOutput

Quat = tuple[float, float, float, float]  # w, x, y, z (Hamilton, body -> world)


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains of the cascade (PX4 parameter names in brackets). All finite and >= 0."""

    # -- position P [MPC_XY_P, MPC_Z_P] --
    pos_p_xy: float = 1.5  # 1/s: velocity setpoint per metre of horizontal error
    pos_p_z: float = 1.5  # 1/s: velocity setpoint per metre of vertical error
    vel_max_xy: float = 5.0  # m/s: horizontal velocity setpoint limit (norm) [MPC_XY_VEL_MAX]
    vel_max_up: float = 4.0  # m/s: climb rate limit [MPC_Z_VEL_MAX_UP]
    vel_max_down: float = 3.0  # m/s: descent rate limit [MPC_Z_VEL_MAX_DN]
    # -- velocity PID [MPC_XY_VEL_*_ACC, MPC_Z_VEL_*_ACC] --
    vel_p_xy: float = 5.0  # 1/s: m/s^2 per m/s of horizontal velocity error
    vel_i_xy: float = 8.0  # 1/s^2: m/s^2 per metre of integrated velocity error
    vel_d_xy: float = 0.3  # 1 (s/s): m/s^2 per m/s^2 of measured horizontal acceleration
    vel_p_z: float = 15.0  # 1/s: m/s^2 per m/s of vertical velocity error
    vel_i_z: float = 80.0  # 1/s^2 (high: it also does the job of PX4's hover-thrust estimator)
    vel_d_z: float = 0.0  # 1 (s/s): m/s^2 per m/s^2 of measured vertical acceleration
    vel_i_limit_xy: float = 5.0  # m/s^2: bound on each horizontal integral term
    vel_i_limit_z: float = 20.0  # m/s^2: bound on the vertical integral term
    vel_d_cutoff_hz: float = 10.0  # Hz: low-pass on the measured acceleration
    # -- thrust vector [MPC_TILTMAX_AIR, MPC_THR_MIN, MPC_THR_MAX] --
    max_tilt_rad: float = math.radians(35.0)  # rad: tilt of the thrust vector
    thrust_min: float = 0.12  # 1: fraction of the maximum collective thrust 4 b w_max^2
    thrust_max: float = 0.9  # 1: fraction of the maximum collective thrust
    # -- attitude P [MC_ROLL_P, MC_PITCH_P, MC_YAW_P, MC_YAW_WEIGHT] --
    att_p_rp: float = 6.5  # 1/s: body rate setpoint per rad of roll / pitch error
    att_p_yaw: float = 2.8  # 1/s: body rate setpoint per rad of yaw error
    yaw_weight: float = 0.4  # 1: PX4's reduced-attitude yaw weight, in [0, 1]
    rate_max_rp: float = math.radians(220.0)  # rad/s [MC_ROLLRATE_MAX, MC_PITCHRATE_MAX]
    rate_max_yaw: float = math.radians(200.0)  # rad/s [MC_YAWRATE_MAX]
    # -- rate PID, in angular acceleration [MC_ROLLRATE_*, MC_YAWRATE_*]; this vehicle's roll
    # authority is ~185 rad/s^2 (b l w_max^2 / I_x), so PX4's P 0.15, I 0.2, D 0.003, INT_LIM
    # 0.3 (normalised) would be ~28, 37, 0.55 and 55 here --
    rate_p_rp: float = 30.0  # 1/s: rad/s^2 per rad/s of roll / pitch rate error
    rate_i_rp: float = 40.0  # 1/s^2: rad/s^2 per rad of integrated rate error
    rate_d_rp: float = 0.5  # 1 (s/s): rad/s^2 per rad/s^2 of measured angular acceleration
    rate_p_yaw: float = 20.0  # 1/s: rad/s^2 per rad/s of yaw rate error
    rate_i_yaw: float = 20.0  # 1/s^2: rad/s^2 per rad of integrated yaw rate error
    rate_d_yaw: float = 0.0  # 1 (s/s): rad/s^2 per rad/s^2 of measured yaw acceleration
    rate_i_limit_rp: float = 120.0  # rad/s^2: per roll / pitch integral (holds a motor at 30 %)
    rate_i_limit_yaw: float = 15.0  # rad/s^2: bound on the yaw integral term
    rate_d_cutoff_hz: float = 30.0  # Hz: low-pass on the measured angular acceleration

    def __post_init__(self) -> None:
        require_finite_nonnegative(self, "PID gain")
        if not 0 < self.max_tilt_rad < math.pi / 2:
            raise ValueError(f"PID gain max_tilt_rad must be in (0, pi/2), got {self.max_tilt_rad}")
        if not self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError("PID gains thrust_min < thrust_max <= 1 required, got "
                             f"thrust_min={self.thrust_min}, thrust_max={self.thrust_max}")
        if self.yaw_weight > 1.0:
            raise ValueError(f"PID gain yaw_weight must be in [0, 1], got {self.yaw_weight}")
        for name in ("vel_max_xy", "vel_max_up", "vel_max_down", "vel_d_cutoff_hz",
                     "rate_max_rp", "rate_max_yaw", "rate_d_cutoff_hz"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PID gain {name} must be > 0, got {getattr(self, name)}")


# -- quaternions (w, x, y, z), plain floats: this runs at the control rate ----------

def _q_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def _q_conj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def _q_from_euler(phi: float, theta: float, psi: float) -> Quat:
    """R = Rz(psi) Ry(theta) Rx(phi), body -> world (the paper's Eq. 9 rotation)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def _q_dcm_z(q: Quat) -> tuple[float, float, float]:
    """Third column of the rotation matrix: the body z axis in world coordinates."""
    w, x, y, z = q
    return (2 * (w * y + x * z), 2 * (y * z - w * x), w * w - x * x - y * y + z * z)


def _q_between(u: tuple[float, float, float], v: tuple[float, float, float]) -> Quat | None:
    """Shortest rotation taking unit vector u onto unit vector v; None if opposite."""
    dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    if dot < -1.0 + 1e-6:
        return None
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    w = dot + 1.0
    n = math.sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return (w / n, cx / n, cy / n, cz / n)


def _canonical(q: Quat) -> Quat:
    return q if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def _lowpass_alpha(cutoff_hz: float, dt_s: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt_s / (dt_s + tau)


class PidController:
    """PX4-style cascaded PID on the `Controller` interface (see the module docstring)."""

    def __init__(self, model: QuadModel, dt_s: float, gains: PidGains = PidGains(),
                 name: str = "pid") -> None:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.name = name
        self.model = model
        self.gains = gains
        self.dt_s = float(dt_s)
        self.mixer = Mixer(model)
        self._inertia = np.asarray(model.inertia_kg_m2, dtype=float)
        max_thrust_acc = 4.0 * model.thrust_coeff_n_s2 * model.omega_sq_max / model.mass_kg
        self._acc_min = gains.thrust_min * max_thrust_acc  # m/s^2, specific thrust
        self._acc_max = gains.thrust_max * max_thrust_acc
        self._vel_alpha = _lowpass_alpha(gains.vel_d_cutoff_hz, self.dt_s)
        self._rate_alpha = _lowpass_alpha(gains.rate_d_cutoff_hz, self.dt_s)
        g = gains
        self._vel_p = np.array([g.vel_p_xy, g.vel_p_xy, g.vel_p_z])
        self._vel_i = np.array([g.vel_i_xy, g.vel_i_xy, g.vel_i_z])
        self._vel_d = np.array([g.vel_d_xy, g.vel_d_xy, g.vel_d_z])
        self._vel_i_lim = np.array([g.vel_i_limit_xy, g.vel_i_limit_xy, g.vel_i_limit_z])
        self._rate_p = np.array([g.rate_p_rp, g.rate_p_rp, g.rate_p_yaw])
        self._rate_i = np.array([g.rate_i_rp, g.rate_i_rp, g.rate_i_yaw])
        self._rate_d = np.array([g.rate_d_rp, g.rate_d_rp, g.rate_d_yaw])
        self._rate_i_lim = np.array([g.rate_i_limit_rp, g.rate_i_limit_rp, g.rate_i_limit_yaw])
        self._rate_max = np.array([g.rate_max_rp, g.rate_max_rp, g.rate_max_yaw])
        # PX4 divides the yaw gain by the yaw weight to undo the weighting's rescaling
        yaw_w = g.yaw_weight
        self._yaw_w = yaw_w
        self._att_p = np.array([g.att_p_rp, g.att_p_rp,
                                g.att_p_yaw / yaw_w if yaw_w > 1e-4 else g.att_p_yaw])
        self.reset()

    def reset(self) -> None:
        self.vel_integral = np.zeros(3)  # m/s^2 (paper world frame)
        self.rate_integral = np.zeros(3)  # rad/s^2 (paper body frame)
        self._prev_vel: np.ndarray | None = None
        self._prev_rate: np.ndarray | None = None
        self._acc_meas = np.zeros(3)  # filtered d(velocity)/dt, m/s^2
        self._ang_acc_meas = np.zeros(3)  # filtered d(body rate)/dt, rad/s^2

    # -- the cascade ------------------------------------------------------------
    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        check_finite(state, ref)
        g = self.gains
        dt = self.dt_s
        grav = self.model.gravity_m_s2
        pos = np.asarray(state.position_m, dtype=float)
        vel = np.asarray(state.velocity_m_s, dtype=float)
        rate = np.asarray(state.body_rate_rad_s, dtype=float)

        # measured accelerations (derivative on measurement), low-pass filtered
        if self._prev_vel is None:
            acc_meas = np.zeros(3)
            ang_acc_meas = np.zeros(3)
        else:
            acc_meas = self._acc_meas + self._vel_alpha * (
                (vel - self._prev_vel) / dt - self._acc_meas)
            ang_acc_meas = self._ang_acc_meas + self._rate_alpha * (
                (rate - self._prev_rate) / dt - self._ang_acc_meas)

        # 1. position P + velocity feed-forward, limited
        e_pos = np.asarray(ref.position_m, dtype=float) - pos
        vel_sp = np.asarray(ref.velocity_m_s, dtype=float) + np.array(
            [g.pos_p_xy * e_pos[0], g.pos_p_xy * e_pos[1], g.pos_p_z * e_pos[2]])
        vxy = math.hypot(vel_sp[0], vel_sp[1])
        if vxy > g.vel_max_xy:
            vel_sp[:2] *= g.vel_max_xy / vxy
        vel_sp[2] = min(max(vel_sp[2], -g.vel_max_down), g.vel_max_up)

        # 2. velocity PID + acceleration feed-forward
        e_vel = vel_sp - vel
        acc_sp = (np.asarray(ref.acceleration_m_s2, dtype=float) + self._vel_p * e_vel
                  + self.vel_integral - self._vel_d * acc_meas)

        # 3. thrust vector (specific thrust, m/s^2), vertical first
        tz_wanted = acc_sp[2] + grav
        tz = min(max(tz_wanted, self._acc_min), self._acc_max)
        txy = acc_sp[:2].copy()
        h = math.hypot(txy[0], txy[1])
        max_h = min(tz * math.tan(g.max_tilt_rad), math.sqrt(max(self._acc_max**2 - tz**2, 0.0)))
        tilt_limited = h > max_h
        if tilt_limited:
            txy *= max_h / h
        thrust_acc = math.sqrt(txy[0] ** 2 + txy[1] ** 2 + tz * tz)

        # 4. attitude setpoint (Eq. 9 inverted, as in PositionLoop)
        psi_r = float(ref.yaw_rad)
        cpsi, spsi = math.cos(psi_r), math.sin(psi_r)
        a_fwd = cpsi * txy[0] + spsi * txy[1]
        a_side = spsi * txy[0] - cpsi * txy[1]
        phi_r = math.asin(max(-1.0, min(1.0, a_side / thrust_acc)))
        theta_r = math.atan2(a_fwd, tz)

        # 5. attitude P (PX4 AttitudeControl) -> body rate setpoint
        phi, theta, psi = (float(v) for v in state.euler_rad)
        q = _q_from_euler(phi, theta, psi)
        rate_sp = self._attitude_rates(q, _q_from_euler(phi_r, theta_r, psi_r),
                                       float(ref.yaw_rate_rad_s))

        # 6. rate PID -> angular acceleration -> moments; collective thrust
        e_rate = rate_sp - rate
        ang_acc_sp = self._rate_p * e_rate + self.rate_integral - self._rate_d * ang_acc_meas
        u = np.empty(4)
        u[0] = self.model.mass_kg * thrust_acc
        u[1:] = self._inertia * ang_acc_sp

        # 7. mixer
        mix = self.mixer(u)

        # integrators, after the mixer: no wind-up against any limit
        self._update_velocity_integral(e_vel, acc_sp, txy, tz, tz_wanted, mix)
        self._update_rate_integral(e_rate, u, mix)
        self._prev_vel = vel.copy()
        self._prev_rate = rate.copy()
        self._acc_meas = acc_meas
        self._ang_acc_meas = ang_acc_meas

        zeros = np.zeros(4)
        return ControlOutput(
            t_s=state.t_s, motor_cmd=mix.motor_cmd, u_demand=u, u_achieved=mix.u_achieved,
            saturated=mix.saturated, s=zeros, fault_hat=zeros.copy(), dist_hat=zeros.copy(),
            attitude_ref_rad=np.array([phi_r, theta_r, psi_r]), tilt_limited=tilt_limited,
        )

    def _attitude_rates(self, q: Quat, qd: Quat, yaw_rate_ff: float) -> np.ndarray:
        """PX4 AttitudeControl::update: reduced attitude first, yaw weighted, then P."""
        e_z = _q_dcm_z(q)
        red = _q_between(e_z, _q_dcm_z(qd))
        if red is None or abs(red[1]) > 1 - 1e-5 or abs(red[2]) > 1 - 1e-5:
            qd_red = qd  # thrust axes opposite: no unique reduced attitude
        else:
            qd_red = _q_mul(red, q)
        q_mix = _canonical(_q_mul(_q_conj(qd_red), qd))
        w_mix = max(-1.0, min(1.0, q_mix[0]))
        z_mix = max(-1.0, min(1.0, q_mix[3]))
        yaw_w = self._yaw_w
        qd = _q_mul(qd_red, (math.cos(yaw_w * math.acos(w_mix)), 0.0, 0.0,
                             math.sin(yaw_w * math.asin(z_mix))))
        qe = _canonical(_q_mul(_q_conj(q), qd))
        rate_sp = 2.0 * np.array(qe[1:]) * self._att_p
        # reference yaw rate about the world z axis, expressed in body axes
        w, x, y, z = q
        z_in_body = np.array([2 * (x * z - w * y), 2 * (y * z + w * x),
                              w * w - x * x - y * y + z * z])
        rate_sp += z_in_body * yaw_rate_ff
        return np.clip(rate_sp, -self._rate_max, self._rate_max)

    def _update_velocity_integral(self, e_vel: np.ndarray, acc_sp: np.ndarray, txy: np.ndarray,
                                  tz: float, tz_wanted: float, mix: MixerOutput) -> None:
        g = self.gains
        err = e_vel.copy()
        # PX4 tracking anti-windup: the acceleration the limits removed unwinds the integral
        if acc_sp[0] ** 2 + acc_sp[1] ** 2 > txy[0] ** 2 + txy[1] ** 2 and g.vel_p_xy > 0:
            err[:2] -= (2.0 / g.vel_p_xy) * (acc_sp[:2] - txy)
        if mix.roll_pitch_scale < 1.0:
            err[:2] = 0.0  # the tilt asked for was not delivered
        # vertical: stop integrating toward a thrust limit (ours or the mixer's)
        thrust_high = tz_wanted >= self._acc_max or mix.thrust_scale < 1.0
        thrust_low = tz_wanted <= self._acc_min
        if (thrust_high and err[2] > 0) or (thrust_low and err[2] < 0):
            err[2] = 0.0
        self.vel_integral = np.clip(self.vel_integral + self._vel_i * err * self.dt_s,
                                    -self._vel_i_lim, self._vel_i_lim)

    def _update_rate_integral(self, e_rate: np.ndarray, u: np.ndarray, mix: MixerOutput) -> None:
        err = e_rate.copy()
        # PX4: integrate less for large errors (less wind-up during manoeuvres)
        i_factor = np.maximum(0.0, 1.0 - (err / math.radians(400.0)) ** 2)
        # an axis the mixer cut back does not integrate toward asking for more
        cut = np.array([mix.roll_pitch_scale < 1.0, mix.roll_pitch_scale < 1.0,
                        mix.yaw_scale < 1.0])
        growing = np.sign(err) == np.sign(u[1:])
        err = np.where(cut & growing, 0.0, err)
        self.rate_integral = np.clip(
            self.rate_integral + i_factor * self._rate_i * err * self.dt_s,
            -self._rate_i_lim, self._rate_i_lim)


def build_pid(model: QuadModel, gains: PidGains, position: None, dt_s: float,
               name: str) -> Controller:
    return PidController(model, dt_s, gains, name=name)


ENTRY = ControllerKind({"default": PidGains()}, build_pid, position=False)
