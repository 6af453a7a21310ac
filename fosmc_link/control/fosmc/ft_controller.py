"""The fault-tolerant FOSMC controller of the preset `fosmc:ft`.

The paper's law (law.py, the tuned gains) stays at its core; around it:

- each rotor's effectiveness eta_i, estimated from the state and the commands sent
  (ft_effectiveness.py), never from the injected fault;
- an allocation that knows eta and saturates by priority, thrust, roll-pitch, yaw
  (ft_allocation.py), and tells the loops what it gave: the law's estimates of a channel
  not given what it asked are held (anti-windup), and so is the x-y integral while the
  tilt or the allocation is limited;
- the roll and pitch references computed for the measured yaw, not the reference's, so
  a yaw error never turns the tilt the wrong way; and the x-y integral acting within
  `integral_zone_m` (0.3 m), so a fault leaves no offset;
- the yaw surrender (ft_gains.YawSurrender): when the weakest rotor cannot hold yaw, the
  FOSMC roll, pitch and yaw channels hand over to the thrust-axis control of
  ft_attitude.py, the vehicle spins (relaxed hover) and the z law and position loop go on.
  When yaw can be held again, the law's attitude channels start afresh, and the heading
  found returns to the reference's at `yaw_return_rate_rad_s`. While yaw is given up only
  the rotor found failed is read (the others' reads are ill-conditioned by the spin), until
  it reads healthy again.
"""

from __future__ import annotations

import math
from dataclasses import replace

from fosmc_link.control.base import ControlOutput, output_from_values, require_finite
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.ft_allocation import FtAllocator
from fosmc_link.control.fosmc.ft_attitude import ThrustAxisControl
from fosmc_link.control.fosmc.ft_effectiveness import EffectivenessEstimator
from fosmc_link.control.fosmc.ft_gains import FtGains, YawSurrender
from fosmc_link.control.fosmc.law import FosmcLaw, wrap_angle
from fosmc_link.control.frames import VehicleState, all_finite, state_values
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import PositionGains, PositionLoop
from fosmc_link.control.trajectories import FlatOutput, flat_values

_ATTITUDE_CHANNELS = (1, 2, 3)


class FtController:
    """Position loop + FOSMC + effectiveness-aware allocation + yaw surrender."""

    def __init__(self, model: QuadModel, gains: FtGains, dt_s: float,
                 position_gains: PositionGains = PositionGains(), name: str = "fosmc:ft") -> None:
        self.name = name
        self.model = model
        self.gains = gains
        self.dt_s = dt_s
        self.law = FosmcLaw(model, gains.law, dt_s)
        self.position = PositionLoop(
            model, replace(position_gains, integral_zone_m=gains.integral_zone_m), dt_s)
        self.effectiveness = EffectivenessEstimator(model, dt_s, gains.effectiveness_filter_s,
                                                    moment_gate_n_m=gains.estimate_moment_gate_n_m)
        self.allocator = FtAllocator(model)
        self.thrust_axis = ThrustAxisControl(model, dt_s, gains.attitude_gain_1_s,
                                             gains.rate_time_constant_s)
        self.surrender = YawSurrender(gains, dt_s)
        self._yaw_step_rad = gains.yaw_return_rate_rad_s * dt_s
        self._spin_gain = model.inertia_kg_m2[2] * gains.spin_damping_1_s
        self._g = model.gravity_m_s2
        self._rotor_terms = (model.thrust_coeff_n_s2 * model.omega_sq_max, model.arm_m,
                             model.yaw_coeff_n_m_s2 / model.thrust_coeff_n_s2)
        self._bias_n_m = (gains.opposite_share * model.arm_m * model.thrust_coeff_n_s2
                          * model.omega_sq_max)
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.position.reset()
        self.effectiveness.reset()
        self.surrender.reset()
        self._cmd: list[float] | None = None
        self._moment_n_m = 0.0
        self._yaw_offset_rad = 0.0
        self._integrate = True

    def estimate_description(self) -> dict:
        """Which of f_hat, d_hat adapt and their projection bounds (fosmc.estimates)."""
        return describe_estimates(self.gains.law, self.model)

    @property
    def eta(self) -> list[float]:
        """The rotors' estimated effectiveness (1 = healthy, 0 = dead): a copy."""
        return list(self.effectiveness.eta)

    @property
    def yaw_surrendered(self) -> bool:
        return self.surrender.surrendered

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        """The Controller protocol's step: the record of `command_values`."""
        self.command_values(state_values(state), flat_values(ref))
        return output_from_values(self.last_output_values())

    def _restart_attitude_law(self) -> None:
        """A fresh law (its fractional memory and estimates at zero) that keeps the z
        channel's estimates: what the attitude channels learnt while spinning is no use."""
        fault, dist = self.law.fault_hat_values, self.law.dist_hat_values
        self.law = FosmcLaw(self.model, self.gains.law, self.dt_s)
        self.law.hold_estimates(fault, dist, (0,))

    def _returning_yaw(self, ref: tuple[float, ...]) -> tuple[float, float, float]:
        """The yaw reference (rad, rad/s, rad/s^2) while the heading found when yaw was held
        again returns to the reference's at `yaw_return_rate_rad_s`: a fresh yaw law asked
        to turn up to pi at once saturates the yaw-only rotor pairs, and their thrusts read
        as a rotor dead, which gave yaw up again."""
        off, step = self._yaw_offset_rad, self._yaw_step_rad
        if abs(off) <= step:
            self._yaw_offset_rad = 0.0
            return ref[15], ref[16], ref[17]
        rate = -self.gains.yaw_return_rate_rad_s if off > 0.0 else self.gains.yaw_return_rate_rad_s
        off = off - step if off > 0.0 else off + step
        self._yaw_offset_rad = off
        return ref[15] + off, ref[16] + rate, ref[17]

    def _opposite_bias(self, j: int, u2: float, u3: float) -> tuple[float, float]:
        """The moments with rotor j's opposite kept at `opposite_share` of its thrust:
        that rotor can only push, so a zero moment would leave it at its bound."""
        bias = self._bias_n_m
        if j == 0:
            return u2, u3 + bias
        if j == 2:
            return u2, u3 - bias
        return (u2 + bias, u3) if j == 1 else (u2 - bias, u3)

    def command_values(self, state: tuple[float, ...], ref: tuple[float, ...]) -> list[float]:
        """The step on floats, as FosmcController.command_values: motor commands u_1..u_4."""
        (t_s, x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi,
         p, q, r) = state
        pos, vel = [x, y, z], [vx, vy, vz]
        r_pos, r_vel, r_acc = ref[0:3], ref[3:6], ref[6:9]
        require_finite(t_s, all_finite(t_s, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r),
                       r_pos, ref[15])
        eff = self.effectiveness
        eta = eff.update(state, self._cmd, self._moment_n_m)
        om = eff.rotor_speed_sum(self._cmd) if self._cmd is not None else 0.0
        weakest = min(eta)
        surrendered = self.surrender.update(weakest, r)
        if self.surrender.changed:
            # while spinning, the rotors' thrusts are ill-read (the yaw moment, scaled by
            # 1 / kappa, splits rotor 1 + 3 from 2 + 4): only the rotor found failed is
            # watched, for a return to normal; the others keep what they were read at
            eff.isolated = eta.index(weakest) if surrendered else None
            if not surrendered:
                self._restart_attitude_law()
                self._yaw_offset_rad = wrap_angle(psi - ref[15])
        elif surrendered and eff.isolated is not None and eta[eff.isolated] > self.gains.resume_eta:
            # the rotor found failed reads healthy again (it came back, or it was a misread
            # in a saturated transient): every rotor is read again, so that the others'
            # values held since are corrected before yaw is held again
            eff.isolated = None
        yaw_ref = ref[15:18] if self._yaw_offset_rad == 0.0 or surrendered \
            else self._returning_yaw(ref)
        att = self.position.update(pos, vel, r_pos, r_vel, r_acc, r_acc[2], yaw_ref,
                                   yaw_measured_rad=psi, integrate=self._integrate)
        law = self.law
        fault_before, dist_before = law.fault_hat_values, law.dist_hat_values
        u, s, _, _ = law.step(
            [z, phi, theta, psi], [vz, dphi, dtheta, dpsi],
            (r_pos[2], *att.euler_rad), (r_vel[2], *att.euler_rate_rad_s),
            (r_acc[2], *att.euler_accel_rad_s2), om)
        if surrendered:
            ax, ay = att.accel_wanted_m_s2
            az = r_acc[2] + self._g
            az = 0.2 * self._g if az < 0.2 * self._g else az
            norm = math.sqrt(ax * ax + ay * ay + az * az)
            u2, u3 = self.thrust_axis.moments((ax / norm, ay / norm, az / norm),
                                                 phi, theta, psi, p, q, r, om)
            j = eff.isolated if eff.isolated is not None else eta.index(weakest)
            if eta[j] < self.gains.resume_eta:
                # the bias only while the rotor is weak: its yaw torque keeps a spin going,
                # which would keep a rotor that came back (or a misread) from resuming
                u2, u3 = self._opposite_bias(j, u2, u3)
            u = [u[0], u2, u3, -self._spin_gain * r]
        cmd, _, achieved, saturated, (t_scale, rp_scale, yaw_met) = \
            self.allocator.allocate(u[0], u[1], u[2], u[3], eta)
        held = ((0,) if t_scale < 1.0 else ()) + (
            _ATTITUDE_CHANNELS if surrendered or rp_scale < 1.0
            else () if yaw_met else (3,))
        if held:
            law.hold_estimates(fault_before, dist_before, held)
        self._integrate = not (att.tilt_limited or t_scale < 1.0 or rp_scale < 1.0)
        self._cmd = cmd
        self._moment_n_m = abs(achieved[1]) + abs(achieved[2])
        self._last = (t_s, cmd, u, achieved, saturated, s, att)
        return cmd

    def last_output_values(self) -> tuple:
        """The last step's ControlOutput as `base.output_values` flattens it (30 values)."""
        t_s, cmd, u, achieved, saturated, s, att = self._last
        law = self.law
        f = law.fault_hat_values
        i1, i2, i3, i4 = self.implied_fault(cmd)
        return (t_s, *cmd, *u, *achieved, saturated, *s, f[0] + i1, f[1] + i2, f[2] + i3,
                f[3] + i4, *law.dist_hat_values, *att.euler_rad, att.tilt_limited)

    def implied_fault(self, cmd: list[float]) -> tuple[float, float, float, float]:
        """The f_1..f_4 (N, N*m) the effectiveness estimate implies for the commands `cmd`:
        M (x_eta - x_healthy), what the rotors give against what healthy ones would. The
        log's f_hat is the law's plus this: the allocation, not f_hat_1, takes a loss first."""
        xm, arm, kap = self._rotor_terms
        e = self.effectiveness.eta
        d1, d2, d3, d4 = [(ei - 1.0) * xm * c * c for ei, c in zip(e, cmd, strict=True)]
        return d1 + d2 + d3 + d4, arm * (d4 - d2), arm * (d3 - d1), kap * (d2 + d4 - d1 - d3)
