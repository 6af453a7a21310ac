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

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fosmc_link.fosmc import AttitudeReference, FosmcGains, FosmcLaw
from fosmc_link.frames import VehicleState
from fosmc_link.mixer import Mixer
from fosmc_link.model import QuadModel, rotor_speed_sum
from fosmc_link.position_loop import PositionGains, PositionLoop
from fosmc_link.trajectories import FlatOutput


class NonFiniteStateError(ValueError):
    """The controller was given a state or reference containing NaN or inf."""


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One control step. U in the paper frame: U_1 (N), U_2..U_4 (N*m)."""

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


class Controller(Protocol):
    name: str
    dt_s: float

    def reset(self) -> None: ...

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput: ...


def check_finite(state: VehicleState, ref: FlatOutput) -> None:
    if not state.is_finite():
        raise NonFiniteStateError(f"non-finite vehicle state at t = {state.t_s}")
    if not (math.isfinite(float(ref.position_m.sum())) and math.isfinite(ref.yaw_rad)):
        raise NonFiniteStateError(f"non-finite reference at t = {state.t_s}")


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
        self._last_cmd = np.zeros(4)

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        check_finite(state, ref)
        att = self.position.update(
            state.position_m, state.velocity_m_s, ref.position_m, ref.velocity_m_s,
            ref.acceleration_m_s2, float(ref.acceleration_m_s2[2]),
            (ref.yaw_rad, ref.yaw_rate_rad_s, ref.yaw_accel_rad_s2),
        )
        law_ref = AttitudeReference(
            z_m=float(ref.position_m[2]), z_rate_m_s=float(ref.velocity_m_s[2]),
            z_accel_m_s2=float(ref.acceleration_m_s2[2]), euler_rad=att.euler_rad,
            euler_rate_rad_s=att.euler_rate_rad_s, euler_accel_rad_s2=att.euler_accel_rad_s2,
        )
        y = np.array([state.position_m[2], *state.euler_rad])
        y_rate = np.array([state.velocity_m_s[2], *state.euler_rate_rad_s])
        om = rotor_speed_sum(self.mixer.omega_from_cmd(self._last_cmd))
        out = self.law.update(y, y_rate, law_ref, om)
        mix = self.mixer(out.u)
        self._last_cmd = mix.motor_cmd
        return ControlOutput(
            t_s=state.t_s, motor_cmd=mix.motor_cmd, u_demand=out.u, u_achieved=mix.u_achieved,
            saturated=mix.saturated, s=out.s, fault_hat=out.fault_hat, dist_hat=out.dist_hat,
            attitude_ref_rad=att.euler_rad, tilt_limited=att.tilt_limited,
        )
