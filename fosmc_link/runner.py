"""In-process closed loop (no MAVLink): a controller flies the JSBSim vehicle.

This module composes both sides, so it is the one place besides the mission
layer that imports `sitl`. The loop is the bridge's lockstep loop without the
sockets: at each control tick the controller gets the float32 ground truth that
the bridge would send, and the vehicle holds its command for
physics_hz / control_hz physics steps with faults and disturbances applied at
every step (`sitl.vehicle.SimulatedVehicle.advance`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from fosmc_link.controller import Controller
from fosmc_link.frames import vehicle_state_from_truth
from fosmc_link.result import FlightRecorder, FlightResult
from fosmc_link.trajectories import Trajectory
from sitl.aircraft import AircraftParams
from sitl.disturbances import Disturbance
from sitl.faults import Fault
from sitl.plant import InitialState
from sitl.vehicle import SimulatedVehicle, truth_fields


@dataclass(frozen=True)
class FlightConfig:
    duration_s: float
    trajectory: Trajectory
    physics_hz: int = 1000
    control_hz: int = 250
    faults: Sequence[Fault] = ()
    disturbance: Disturbance | None = None
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: tuple[str, float, int] = ("none", 0.0, 0)
    seed: int = 0
    initial: InitialState = InitialState()
    vehicle: AircraftParams | None = None
    #: the ground lies this far below the local origin (the paper's flights start at z = 0)
    terrain_below_home_m: float = 100.0
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s!r}")
        if self.physics_hz <= 0 or self.control_hz <= 0:
            raise ValueError("physics_hz and control_hz must be > 0")
        if self.physics_hz % self.control_hz:
            raise ValueError(
                f"physics_hz ({self.physics_hz}) must be a multiple of control_hz "
                f"({self.control_hz})")

    @property
    def steps_per_tick(self) -> int:
        return self.physics_hz // self.control_hz

    @property
    def n_ticks(self) -> int:
        return round(self.duration_s * self.control_hz)


def make_vehicle(config: FlightConfig) -> SimulatedVehicle:
    return SimulatedVehicle(
        config.vehicle, physics_dt_s=1.0 / config.physics_hz, faults=config.faults,
        disturbance=config.disturbance, wind_ned_m_s=config.wind_ned_m_s,
        turbulence=config.turbulence, seed=config.seed, initial=config.initial,
        terrain_below_home_m=config.terrain_below_home_m,
    )


def fly(config: FlightConfig, controller: Controller,
        progress: Callable[[float], None] | None = None) -> FlightResult:
    """Fly `config` with `controller` and return the record (one row per control tick)."""
    if abs(controller.dt_s - 1.0 / config.control_hz) > 1e-12:
        raise ValueError(f"controller dt {controller.dt_s} s does not match control_hz "
                         f"{config.control_hz}")
    vehicle = make_vehicle(config)
    recorder = FlightRecorder()
    controller.reset()
    wall0 = time.perf_counter()
    try:
        for k in range(config.n_ticks):
            truth = truth_fields(vehicle.state())
            state = vehicle_state_from_truth(truth.time_usec, truth.position_ned_m,
                                             truth.velocity_ned_m_s, truth.quaternion_wxyz,
                                             truth.body_rate_frd_rad_s)
            ref = config.trajectory.update(state.t_s)
            out = controller.update(state, ref)
            tick = vehicle.advance(out.motor_cmd, config.steps_per_tick)
            record_tick(recorder, state, ref, out, tick)
            if progress is not None and k % 250 == 0:
                progress(state.t_s / config.duration_s)
    finally:
        vehicle.close()
    wall = time.perf_counter() - wall0
    meta = {"controller": controller.name, "duration_s": config.duration_s,
            "physics_hz": config.physics_hz, "control_hz": config.control_hz,
            "wall_time_s": wall, "real_time_factor": config.duration_s / wall,
            "transport": "in-process", **config.meta}
    return recorder.finish(meta)


def record_tick(recorder: FlightRecorder, state, ref, out, tick) -> None:
    """One row: the state the controller saw, its output, and what the vehicle did with it."""
    recorder.append(
        t_s=state.t_s, position_m=state.position_m, velocity_m_s=state.velocity_m_s,
        euler_rad=state.euler_rad, ref_position_m=ref.position_m, ref_yaw_rad=ref.yaw_rad,
        attitude_ref_rad=out.attitude_ref_rad, u_demand=out.u_demand,
        u_achieved=out.u_achieved, motor_cmd=out.motor_cmd,
        motor_cmd_applied=tick.fault.motor_cmd, saturated=float(out.saturated),
        tilt_limited=float(out.tilt_limited), s=out.s, fault_hat=out.fault_hat,
        dist_hat=out.dist_hat, fault_true=tick.fault.fault_u,
        dist_true=tick.disturbance_paper_accel, fault_clipped=float(tick.fault.clipped),
    )
    recorder.active_faults.append(";".join(tick.fault.active))
