"""The FOSMC flight controller: position loop + adaptive FOSMC law (Eq. 37-40) + mixer,
on the `Controller` interface of control.base (any preset: paper, tuned, their
beta = 0 variants, classic eta*sign(s) SMC).

`command_values` on floats is the implementation; `last_output_values` gives the rest of
its step as floats. `update` (the Controller protocol) builds the records from them.
"""

from __future__ import annotations

from fosmc_link.control.base import ControlOutput, output_from_values, require_finite
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.law import FosmcGains, FosmcLaw
from fosmc_link.control.frames import VehicleState, all_finite, state_values
from fosmc_link.control.mixer import Mixer
from fosmc_link.control.model import QuadModel, rotor_speed_sum
from fosmc_link.control.position_loop import PositionGains, PositionLoop
from fosmc_link.control.trajectories import FlatOutput, flat_values


class FosmcController:
    """Position loop + adaptive FOSMC (Eq. 37-40) + mixer."""

    def __init__(self, model: QuadModel, gains: FosmcGains, dt_s: float,
                 position_gains: PositionGains = PositionGains(), name: str = "fosmc") -> None:
        self.name = name
        self.model = model
        self.gains = gains
        self.dt_s = dt_s
        self.law = FosmcLaw(model, gains, dt_s)
        self.position = PositionLoop(model, position_gains, dt_s)
        self.mixer = Mixer(model)
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.position.reset()
        self._rotor_speed_sum = 0.0  # Omega of the last command (gyroscopic terms)

    def estimate_description(self) -> dict:
        """Which of f_hat, d_hat adapt and their projection bounds (fosmc.estimates)."""
        return describe_estimates(self.gains, self.model)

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
        # floats from here on: numpy on 4-vectors costs more than the arithmetic
        (t_s, x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi,
         p, q, r) = state
        pos, vel = [x, y, z], [vx, vy, vz]
        r_pos, r_vel, r_acc = ref[0:3], ref[3:6], ref[6:9]
        r_yaw = ref[15]
        # VehicleState.is_finite's test on the floats the step reads anyway
        require_finite(t_s, all_finite(t_s, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r),
                       r_pos, r_yaw)
        att = self.position.update(pos, vel, r_pos, r_vel, r_acc, r_acc[2], ref[15:18])
        u, s, _, _ = self.law.step(
            [pos[2], phi, theta, psi], [vel[2], dphi, dtheta, dpsi],
            (r_pos[2], *att.euler_rad), (r_vel[2], *att.euler_rate_rad_s),
            (r_acc[2], *att.euler_accel_rad_s2), self._rotor_speed_sum)
        cmd, _, achieved, saturated, _ = self.mixer.allocate(*u)
        self._rotor_speed_sum = rotor_speed_sum(self.mixer.omega_from_cmd(cmd))
        self._last = (t_s, cmd, u, achieved, saturated, s, att)
        return cmd

    def last_output_values(self) -> tuple:
        """The last step's ControlOutput as `base.output_values` flattens it (30 values),
        without the record: what the offboard process logs."""
        t_s, cmd, u, achieved, saturated, s, att = self._last
        law = self.law
        return (t_s, *cmd, *u, *achieved, saturated, *s, *law.fault_hat_values,
                *law.dist_hat_values, *att.euler_rad, att.tilt_limited)
