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

from fosmc_link.control.fosmc.ft_allocation import FtAllocator
from fosmc_link.control.fosmc.ft_attitude import ThrustAxisControl
from fosmc_link.control.fosmc.ft_effectiveness import EffectivenessEstimator
from fosmc_link.control.fosmc.ft_gains import FtGains, YawSurrender
from fosmc_link.control.fosmc.law import wrap_angle
from fosmc_link.control.fosmc.shell import FosmcShell, check
from fosmc_link.control.model import QuadModel, thrust_moments
from fosmc_link.control.position_loop import PositionGains

_ATTITUDE_CHANNELS = (1, 2, 3)


class FtController(FosmcShell):
    """Position loop + FOSMC + effectiveness-aware allocation + yaw surrender."""

    def __init__(self, model: QuadModel, gains: FtGains, dt_s: float,
                 position_gains: PositionGains = PositionGains(), name: str = "fosmc:ft") -> None:
        self.effectiveness = EffectivenessEstimator(model, dt_s, gains.effectiveness_filter_s,
                                                    moment_gate_n_m=gains.estimate_moment_gate_n_m)
        self.allocator = FtAllocator(model)
        self.thrust_axis = ThrustAxisControl(model, dt_s, gains.attitude_gain_1_s,
                                             gains.rate_time_constant_s)
        self.surrender = YawSurrender(gains, dt_s)
        self._yaw_step_rad = gains.yaw_return_rate_rad_s * dt_s
        self._spin_gain = model.inertia_kg_m2[2] * gains.spin_damping_1_s
        self._g = model.gravity_m_s2
        self._rotor_terms = (model.rotor_thrust_max_n, model.arm_m, model.kappa_m)
        # b and omega_max^2 multiplied one after the other, not as rotor_thrust_max_n: the
        # product grouped otherwise rounds differently for some shares (1.0, 0.25)
        self._bias_n_m = (gains.opposite_share * model.arm_m * model.thrust_coeff_n_s2
                          * model.omega_sq_max)
        super().__init__(model, gains, gains.law, dt_s,
                         replace(position_gains, integral_zone_m=gains.integral_zone_m), name)

    def reset(self) -> None:
        super().reset()
        self.effectiveness.reset()
        self.surrender.reset()
        self._cmd: list[float] | None = None
        self._moment_n_m = 0.0
        self._yaw_offset_rad = 0.0
        self._integrate = True

    @property
    def eta(self) -> list[float]:
        """The rotors' estimated effectiveness (1 = healthy, 0 = dead): a copy."""
        return list(self.effectiveness.eta)

    @property
    def yaw_surrendered(self) -> bool:
        return self.surrender.surrendered

    def _restart_attitude_law(self) -> None:
        """The law afresh (its fractional memory and estimates at zero, as a new one's) but
        for the z channel's estimates: what the attitude channels learnt while spinning is
        no use."""
        law = self.law
        fault, dist = law.fault_hat_values, law.dist_hat_values  # reset leaves these lists
        law.reset()
        law.hold_estimates(fault, dist, (0,))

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
        """FosmcShell.command_values: the effectiveness estimate and the yaw surrender before
        the law, the thrust-axis control while yaw is given up, the allocation after it."""
        t_s = check(state, ref)
        (_, _, _, _, _, _, _, phi, theta, psi, _, _, _, p, q, r) = state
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
        law = self.law
        fault_before, dist_before = law.fault_hat_values, law.dist_hat_values
        att, u, s = self.track(state, ref, yaw_ref, om, yaw_measured_rad=psi,
                               integrate=self._integrate)
        if surrendered:
            ax, ay = att.accel_wanted_m_s2
            az = ref[8] + self._g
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
        return self.keep(t_s, cmd, u, achieved, saturated, s, att)

    def logged_fault_hat(self, cmd: list[float]) -> tuple[float, float, float, float]:
        """The law's f_hat plus `implied_fault`: the allocation, not f_hat_1, takes a loss
        first, and the log shows the fault as the whole controller sees it."""
        f = self.law.fault_hat_values
        i1, i2, i3, i4 = self.implied_fault(cmd)
        return f[0] + i1, f[1] + i2, f[2] + i3, f[3] + i4

    def implied_fault(self, cmd: list[float]) -> list[float]:
        """The f_1..f_4 (N, N*m) the effectiveness estimate implies for the commands `cmd`:
        M (x_eta - x_healthy), what the rotors give against what healthy ones would."""
        xm, arm, kap = self._rotor_terms
        e = self.effectiveness.eta
        return thrust_moments(*[(ei - 1.0) * xm * c * c for ei, c in zip(e, cmd, strict=True)],
                              arm, kap)
