"""What the two FOSMC controllers share: the position loop and the adaptive FOSMC law
(Eq. 37-40) on the state's floats, the state check, the Controller protocol's `update`
as the record of the float path, and the 30 values of a step's output.

A controller on this shell (controller.py: the plain mixer; ft_controller.py: the
fault-tolerant allocation) writes `command_values`: `check` first, then what it does
before the law, `track` (position loop + law), its allocation, and `keep` for the record.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fosmc_link.control.base import ControlOutput, output_from_values, require_finite
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.law import FosmcGains, FosmcLaw
from fosmc_link.control.frames import VehicleState, all_finite, state_values
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import AttitudeCommand, PositionGains, PositionLoop
from fosmc_link.control.trajectories import FlatOutput, flat_values


def check(state: tuple[float, ...], ref: tuple[float, ...]) -> float:
    """NonFiniteStateError unless the state's 16 floats (`frames.state_values`' order) and
    the reference's position and yaw are finite (VehicleState.is_finite's test on the floats
    the step reads anyway); returns the state's t_s."""
    (t_s, x, y, z, vx, vy, vz, phi, theta, psi, _, _, _, p, q, r) = state
    require_finite(t_s, all_finite(t_s, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r),
                   ref[0:3], ref[15])
    return t_s


class FosmcShell:
    """Position loop + adaptive FOSMC law; a subclass adds its allocation in
    `command_values` and builds its own parts before calling this constructor (which
    resets them all)."""

    def __init__(self, model: QuadModel, gains: Any, law_gains: FosmcGains, dt_s: float,
                 position_gains: PositionGains, name: str) -> None:
        self.name = name
        self.model = model
        self.gains = gains  # the preset's gains (a FosmcGains, or one with a law inside)
        self.dt_s = dt_s
        self.law = FosmcLaw(model, law_gains, dt_s)
        self.position = PositionLoop(model, position_gains, dt_s)
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.position.reset()

    def estimate_description(self) -> dict:
        """Which of f_hat, d_hat adapt and their projection bounds (fosmc.estimates)."""
        return describe_estimates(self.law.gains, self.model)

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        """The Controller protocol's step: the record of `command_values` on the state's and
        the reference's floats."""
        self.command_values(state_values(state), flat_values(ref))
        return output_from_values(self.last_output_values())

    def command_values(self, state: tuple[float, ...], ref: tuple[float, ...]) -> list[float]:
        """The step, up to the motor commands u_1..u_4 (floats in [0, 1]), on the state's 16
        floats in VehicleState's field order (`frames.state_values`,
        `frames.state_values_from_truth`) and the reference's 18 (`Trajectory.values`): the
        offboard process sends them first and asks `last_output_values` for the rest of the
        step afterwards, never building a record."""
        raise NotImplementedError

    def track(self, state: tuple[float, ...], ref: tuple[float, ...],
              yaw_ref: tuple[float, float, float], rotor_speed_sum_rad_s: float, *,
              yaw_measured_rad: float | None = None,
              integrate: bool = True) -> tuple[AttitudeCommand, list[float], list[float]]:
        """The position loop (PositionLoop.update: the tilt for `yaw_measured_rad` if given,
        the x-y integral held unless `integrate`), then the law's step towards its attitude
        and the yaw reference `yaw_ref` (rad, rad/s, rad/s^2) with the gyroscopic Omega
        `rotor_speed_sum_rad_s`: (attitude command, U demanded, s)."""
        # floats from here on: numpy on 4-vectors costs more than the arithmetic
        (_, x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi, _, _, _) = state
        r_pos, r_vel, r_acc = ref[0:3], ref[3:6], ref[6:9]
        att = self.position.update([x, y, z], [vx, vy, vz], r_pos, r_vel, r_acc, r_acc[2],
                                   yaw_ref, yaw_measured_rad=yaw_measured_rad,
                                   integrate=integrate)
        u, s, _, _ = self.law.step(
            [z, phi, theta, psi], [vz, dphi, dtheta, dpsi],
            (r_pos[2], *att.euler_rad), (r_vel[2], *att.euler_rate_rad_s),
            (r_acc[2], *att.euler_accel_rad_s2), rotor_speed_sum_rad_s)
        return att, u, s

    def keep(self, t_s: float, cmd: list[float], u: list[float], achieved: list[float],
             saturated: bool, s: list[float], att: AttitudeCommand) -> list[float]:
        """Hold the step's floats for `last_output_values`; returns `cmd`."""
        self._last = (t_s, cmd, u, achieved, saturated, s, att)
        return cmd

    def logged_fault_hat(self, cmd: list[float]) -> Sequence[float]:
        """f_hat_1..f_hat_4 (N, N*m) as the log gives them for the commands `cmd`: the law's."""
        return self.law.fault_hat_values

    def last_output_values(self) -> tuple:
        """The last step's ControlOutput as `base.output_values` flattens it (30 values),
        without the record: what the offboard process logs."""
        t_s, cmd, u, achieved, saturated, s, att = self._last
        return (t_s, *cmd, *u, *achieved, saturated, *s, *self.logged_fault_hat(cmd),
                *self.law.dist_hat_values, *att.euler_rad, att.tilt_limited)
