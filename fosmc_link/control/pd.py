"""PD attitude baseline: the simplest controller the project flies.

The cascade:

1. altitude PD with the reference acceleration fed forward -> z acceleration wanted;
2. the shared `PositionLoop` (x, y PID with drag compensation, Eq. 9 inverted, the
   attitude command filter) -> the attitude reference and its two derivatives;
3. U_1 = m (g + z'') / (cos(phi) cos(theta)) (N);
4. PD on the Euler angles with the reference's acceleration fed forward, times the
   believed inertia -> U_2..U_4 (N*m); no gyroscopic or Coriolis terms, no adaptation;
5. the project's `Mixer`.

Frames and units: the paper's frame (world x north, y west, z up; body x forward, y left,
z up; Euler angles ZYX), SI units, angles in rad. Pure: numbers in, numbers out.

A new controller is this file (its `ENTRY` last) plus one line of
`fosmc_link.control.registry.CONTROLLERS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fosmc_link.control.base import (
    ControllerKind,
    ControlOutput,
    check_finite,
    require_finite_nonnegative,
)
from fosmc_link.control.frames import VehicleState
from fosmc_link.control.mixer import Mixer
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import PositionGains, PositionLoop
from fosmc_link.control.trajectories import FlatOutput


@dataclass(frozen=True, slots=True)
class PdGains:
    """Gains of the altitude and attitude PD loops. All finite and >= 0."""

    kp_z: float = 16.0  # 1/s^2: z acceleration per metre of altitude error
    kd_z: float = 8.0  # 1/s: z acceleration per m/s of vertical velocity error
    kp_att: float = 400.0  # 1/s^2: angular acceleration per rad of roll / pitch error
    kd_att: float = 40.0  # 1/s: angular acceleration per rad/s of roll / pitch rate error
    kp_yaw: float = 25.0  # 1/s^2: angular acceleration per rad of yaw error
    kd_yaw: float = 10.0  # 1/s: angular acceleration per rad/s of yaw rate error
    max_tilt_cos: float = 0.5  # floor on cos(phi) cos(theta) in U_1's tilt compensation

    def __post_init__(self) -> None:
        require_finite_nonnegative(self, "PD gain")
        if not 0 < self.max_tilt_cos <= 1:
            raise ValueError(f"PD gain max_tilt_cos must be in (0, 1], got {self.max_tilt_cos}")


class PdController:
    """Position loop -> attitude reference -> PD on attitude with the model's inertia ->
    mixer, on the `Controller` interface."""

    def __init__(self, model: QuadModel, dt_s: float, gains: PdGains = PdGains(),
                 position_gains: PositionGains = PositionGains(), name: str = "pd") -> None:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.name = name
        self.model = model
        self.gains = gains
        self.dt_s = float(dt_s)
        self.position = PositionLoop(model, position_gains, self.dt_s)
        self.mixer = Mixer(model)
        self.reset()

    def reset(self) -> None:
        self.position.reset()

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput:
        check_finite(state, ref)
        g, m = self.gains, self.model
        pos, vel = state.position_m.tolist(), state.velocity_m_s.tolist()
        r_pos, r_vel = ref.position_m.tolist(), ref.velocity_m_s.tolist()
        r_acc = ref.acceleration_m_s2.tolist()
        az = r_acc[2] + g.kp_z * (r_pos[2] - pos[2]) + g.kd_z * (r_vel[2] - vel[2])
        att = self.position.update(pos, vel, r_pos, r_vel, r_acc, az,
                                   (float(ref.yaw_rad), float(ref.yaw_rate_rad_s),
                                    float(ref.yaw_accel_rad_s2)))
        euler, rates = state.euler_rad.tolist(), state.euler_rate_rad_s.tolist()
        tilt = max(math.cos(euler[0]) * math.cos(euler[1]), g.max_tilt_cos)
        u1 = m.mass_kg * (m.gravity_m_s2 + az) / tilt
        kp = (g.kp_att, g.kp_att, g.kp_yaw)
        kd = (g.kd_att, g.kd_att, g.kd_yaw)
        moments = []
        for i in range(3):
            err = att.euler_rad[i] - euler[i]
            if i == 2:  # yaw: the short way round
                err = math.remainder(err, 2.0 * math.pi)
            acc = (att.euler_accel_rad_s2[i] + kp[i] * err
                   + kd[i] * (att.euler_rate_rad_s[i] - rates[i]))
            moments.append(m.inertia_kg_m2[i] * acc)
        cmd, _, achieved, saturated, _ = self.mixer.allocate(u1, *moments)
        zeros = np.zeros(4)
        return ControlOutput(
            t_s=state.t_s, motor_cmd=np.array(cmd), u_demand=np.array([u1, *moments]),
            u_achieved=np.array(achieved), saturated=saturated, s=zeros,
            fault_hat=zeros.copy(), dist_hat=zeros.copy(),
            attitude_ref_rad=np.array(att.euler_rad), tilt_limited=att.tilt_limited)


# -- what the registry's entry needs (fosmc_link.control.registry.ControllerKind) -------
PRESETS: dict[str, PdGains] = {"default": PdGains()}


def build_pd(model: QuadModel, gains: PdGains, position: PositionGains, dt_s: float,
             name: str) -> PdController:
    return PdController(model, dt_s, gains, position, name=name)


ENTRY = ControllerKind(PRESETS, build_pd)
