"""Flight controllers on one interface: state and reference in, motor commands out.

`FosmcController` composes the position loop, the FOSMC law (any preset: paper,
tuned, their beta = 0 variants, classic eta*sign(s) SMC) and the mixer. The PX4-style
cascaded PID lives in `fosmc_link.pid` on the same interface. All pure: the caller
owns the clock, the transport and the log.

Bad input: a state with a NaN or an infinity raises `NonFiniteStateError` before
any internal state changes, so the caller decides (the offboard process holds
the last command and counts it; the in-process runner stops the flight).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from fosmc_link.fosmc import FosmcGains, FosmcLaw
from fosmc_link.frames import VehicleState, all_finite, read_only_vector, state_values
from fosmc_link.mixer import Mixer
from fosmc_link.model import QuadModel, rotor_speed_sum
from fosmc_link.position_loop import PositionGains, PositionLoop
from fosmc_link.trajectories import FlatOutput


class NonFiniteStateError(ValueError):
    """The controller was given a state or reference containing NaN or inf."""


class ControlOutput(NamedTuple):
    """One control step. U in the paper frame: U_1 (N), U_2..U_4 (N*m). Arrays may be
    read-only. A NamedTuple: immutable, and a third of a frozen dataclass's construction
    cost (one per control tick)."""

    t_s: float
    motor_cmd: np.ndarray  # u_1..u_4 in [0, 1]
    u_demand: np.ndarray  # what the law asked for
    u_achieved: np.ndarray  # what the mixer could give
    saturated: bool
    s: np.ndarray  # sliding variables z, phi, theta, psi (zeros for PID)
    fault_hat: np.ndarray
    dist_hat: np.ndarray
    attitude_ref_rad: np.ndarray  # phi_r, theta_r, psi_r given to the inner loop
    tilt_limited: bool


def output_values(out: ControlOutput) -> tuple:
    """`out` as one flat tuple in field order, each array spread into its floats: t_s,
    motor_cmd (4), u_demand (4), u_achieved (4), saturated, s (4), fault_hat (4), dist_hat
    (4), attitude_ref_rad (3), tilt_limited (30 values; OUTPUT_VALUES names the places)."""
    return (float(out.t_s), *out.motor_cmd.tolist(), *out.u_demand.tolist(),
            *out.u_achieved.tolist(), bool(out.saturated), *out.s.tolist(),
            *out.fault_hat.tolist(), *out.dist_hat.tolist(), *out.attitude_ref_rad.tolist(),
            bool(out.tilt_limited))


#: where each ControlOutput field sits in `output_values`
OUTPUT_VALUES = {"t_s": 0, "motor_cmd": slice(1, 5), "u_demand": slice(5, 9),
                 "u_achieved": slice(9, 13), "saturated": 13, "s": slice(14, 18),
                 "fault_hat": slice(18, 22), "dist_hat": slice(22, 26),
                 "attitude_ref_rad": slice(26, 29), "tilt_limited": 29}


def output_from_values(v: tuple) -> ControlOutput:
    """The ControlOutput of `output_values`' 30 values (its inverse, OUTPUT_VALUES' layout):
    the seven arrays are read-only views of one bytes-backed buffer, a third of the cost
    of seven arrays (issue 7)."""
    a = read_only_vector(*v[1:13], *v[14:29])  # all but the two flags, in order
    return ControlOutput(
        t_s=v[0], motor_cmd=a[0:4], u_demand=a[4:8], u_achieved=a[8:12],
        saturated=v[13], s=a[12:16], fault_hat=a[16:20], dist_hat=a[20:24],
        attitude_ref_rad=a[24:27], tilt_limited=v[29],
    )


class Controller(Protocol):
    """What the runner and the offboard process drive. A controller may also offer
    `command_values(values, ref)` (the motor commands as 4 floats, after the same step
    `update` takes, on the state's 16 floats of `frames.state_values`) and
    `last_output_values()` (that step's ControlOutput as `output_values` gives it): the
    offboard process then sends the motors first and logs from floats, never building
    the records (FosmcController does)."""

    name: str
    dt_s: float

    def reset(self) -> None: ...

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput: ...


def check_finite(state: VehicleState, ref: FlatOutput) -> None:
    """NonFiniteStateError unless `state` and `ref` are finite."""
    require_finite(state.t_s, state.is_finite(), ref.position_m.tolist(), float(ref.yaw_rad))


def require_finite(t_s: float, state_finite: bool, ref_position_m: list[float],
                   ref_yaw_rad: float) -> None:
    """`check_finite` for a caller that has tested the state and listed the reference."""
    if not state_finite:
        raise NonFiniteStateError(f"non-finite vehicle state at t = {t_s}")
    if not all_finite(ref_yaw_rad, *ref_position_m):
        raise NonFiniteStateError(f"non-finite reference at t = {t_s}")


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

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        self.command(state, ref)
        return self.last_output()

    def command(self, state: VehicleState, ref: FlatOutput) -> list[float]:
        """`update` up to the motor commands (u_1..u_4 as floats): the offboard process sends
        them first and asks `last_output` for the step's full record afterwards (issue 7)."""
        return self.command_values(state_values(state), ref)

    def command_values(self, state: tuple[float, ...], ref: FlatOutput) -> list[float]:
        """`command` on the state's 16 floats in VehicleState's field order (`state_values`,
        `state_values_from_truth`): the offboard process builds the VehicleState record
        after the send (issue 7)."""
        # floats from here on (issue 7: numpy on 4-vectors cost more than the arithmetic)
        (t_s, x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi,
         p, q, r) = state
        pos, vel = [x, y, z], [vx, vy, vz]
        r_pos, r_vel = ref.position_m.tolist(), ref.velocity_m_s.tolist()
        r_yaw = float(ref.yaw_rad)
        # VehicleState.is_finite's test on the floats the step reads anyway
        require_finite(t_s, all_finite(t_s, x, y, z, vx, vy, vz, phi, theta, psi, p, q, r),
                       r_pos, r_yaw)
        r_acc = ref.acceleration_m_s2.tolist()
        att = self.position.update(pos, vel, r_pos, r_vel, r_acc, r_acc[2],
                                   (r_yaw, float(ref.yaw_rate_rad_s),
                                    float(ref.yaw_accel_rad_s2)))
        u, s, _, _ = self.law.step(
            [pos[2], phi, theta, psi], [vel[2], dphi, dtheta, dpsi],
            (r_pos[2], *att.euler_rad), (r_vel[2], *att.euler_rate_rad_s),
            (r_acc[2], *att.euler_accel_rad_s2), self._rotor_speed_sum)
        cmd, _, achieved, saturated, _ = self.mixer.allocate(*u)
        self._rotor_speed_sum = rotor_speed_sum(self.mixer.omega_from_cmd(cmd))
        self._last = (t_s, cmd, u, achieved, saturated, s, att)
        return cmd

    def last_output_values(self) -> tuple:
        """The last `command`'s ControlOutput as `output_values` flattens it, without the
        record: what the offboard process logs (issue 7)."""
        t_s, cmd, u, achieved, saturated, s, att = self._last
        law = self.law
        return (t_s, *cmd, *u, *achieved, saturated, *s, *law.fault_hat_values,
                *law.dist_hat_values, *att.euler_rad, att.tilt_limited)

    def last_output(self) -> ControlOutput:
        """The ControlOutput of the last `command` (the same record `update` returns)."""
        return output_from_values(self.last_output_values())
