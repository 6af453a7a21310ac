"""In-process closed loop (no MAVLink): a controller flies the JSBSim vehicle.

This module composes both sides, so it is, with the mission layer, one of the
places that import `sitl`. The loop is the bridge's lockstep loop without the
sockets: at each control tick the controller gets the float32 ground truth that
the bridge would send, its command is rounded to float32 as HIL_ACTUATOR_CONTROLS
carries it, and the vehicle holds that command for physics_hz / control_hz
physics steps with faults and disturbances applied at every step
(`sitl.vehicle.SimulatedVehicle.advance`). So a lockstep flight over UDP and this
one agree to the last bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from fosmc_link.control.base import Controller, ControlOutput
from fosmc_link.control.frames import (
    VehicleState,
    state_values_from_truth,
    vehicle_state_from_values,
)
from fosmc_link.control.trajectories import FlatOutput, Trajectory
from fosmc_link.experiment.result import FlightRecorder, FlightResult
from fosmc_link.protocol.loss import LossMonitor, envelope_loss
from fosmc_link.protocol.state import float32_command
from sitl.config import SimConfig
from sitl.vehicle import TickRecord, truth_fields


def fly(sim: SimConfig, controller: Controller, trajectory: Trajectory,
        progress: Callable[[float], None] | None = None,
        meta: dict | None = None, loss: LossMonitor | None = None) -> FlightResult:
    """Fly `sim` with `controller` along `trajectory`; one result row per control tick.
    The flight ends where the controller process would end it: at a state beyond the
    link's envelope (before its tick), or at the tick where `loss` finds the vehicle lost
    (after its row); meta["vehicle_lost"] is then the loss record."""
    if sim.duration_s is None:
        raise ValueError("an in-process flight needs a duration_s")
    if abs(controller.dt_s - 1.0 / sim.control_hz) > 1e-12:
        raise ValueError(f"controller dt {controller.dt_s} s does not match control_hz "
                         f"{sim.control_hz}")
    vehicle = sim.build_vehicle()
    recorder = FlightRecorder()
    controller.reset()
    n_ticks = sim.n_ticks or 0
    lost = None
    if loss is not None:
        loss.reset()
    wall0 = time.perf_counter()
    try:
        for k in range(n_ticks):
            truth = truth_fields(vehicle.state())
            # where the MAVLink controller would refuse the state and end the flight
            lost = envelope_loss(*truth)
            if lost is not None:
                break
            values = state_values_from_truth(truth.time_usec, truth.position_ned_m,
                                             truth.velocity_ned_m_s, truth.quaternion_wxyz,
                                             truth.body_rate_frd_rad_s)
            state = vehicle_state_from_values(values)
            ref = trajectory.update(state.t_s)
            out = controller.update(state, ref)
            tick = vehicle.advance(np.array(float32_command(out.motor_cmd.tolist())),
                                   sim.steps_per_tick)
            record_tick(recorder, state, ref, out, tick)
            if loss is not None:  # where the controller process would give the flight up
                lost = loss.update(values[0], values[1:4], values[4:7], values[7:10],
                                   ref.position_m.tolist())
                if lost is not None:
                    break
            if progress is not None and k % 250 == 0:
                progress(k / n_ticks)
    finally:
        vehicle.close()
    wall = time.perf_counter() - wall0
    times = recorder.rows["t_s"]
    flown_s = (times[-1] if times else 0.0) if lost is not None else sim.duration_s
    info = {"controller": controller.name, "duration_s": sim.duration_s,
            "physics_hz": sim.physics_hz, "control_hz": sim.control_hz, "wall_time_s": wall,
            "real_time_factor": flown_s / wall, "transport": "in-process",
            "fault_onsets_s": sorted({f.start_s for f in sim.faults})}
    if lost is not None:
        info["vehicle_lost"] = lost
    describe = getattr(controller, "estimate_description", None)
    if describe is not None:  # which estimates adapt, their bounds: for the figures
        info["estimates"] = describe()
    return recorder.finish({**info, **(meta or {})})


def record_tick(recorder: FlightRecorder, state: VehicleState, ref: FlatOutput,
                out: ControlOutput, tick: TickRecord) -> None:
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
