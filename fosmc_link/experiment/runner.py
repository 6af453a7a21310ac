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

import gc
import time
from collections.abc import Callable

from fosmc_link.control.base import Controller, output_values
from fosmc_link.control.frames import state_values_from_wire, vehicle_state_from_values
from fosmc_link.control.trajectories import Trajectory, flat_output
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.tick_rows import TICK_ROW, series
from fosmc_link.protocol.envelope import plausible_values
from fosmc_link.protocol.loss import LossMonitor, envelope_loss
from fosmc_link.protocol.state import float32_command
from sitl.config import SimConfig


def fly(sim: SimConfig, controller: Controller, trajectory: Trajectory,
        progress: Callable[[float], None] | None = None,
        meta: dict | None = None, loss: LossMonitor | None = None) -> FlightResult:
    """Fly `sim` with `controller` along `trajectory`; one result row per control tick.
    The flight ends where the controller process would end it: at a state beyond the
    link's envelope (before its tick), or at the tick where `loss` finds the vehicle lost
    (after its row); meta["vehicle_lost"] is then the loss record.

    Floats all the way, as the two processes pass them: the state as the wire carries it,
    the reference's floats (`Trajectory.values`), the controller's float path where it has
    one (`command_values`, `last_output_values`; a record through `update` otherwise), the
    tick's values from the vehicle, and all of those packed whole into one row of doubles
    per kept tick (`experiment.tick_rows`)."""
    if sim.duration_s is None:
        raise ValueError("an in-process flight needs a duration_s")
    if abs(controller.dt_s - 1.0 / sim.control_hz) > 1e-12:
        raise ValueError(f"controller dt {controller.dt_s} s does not match control_hz "
                         f"{sim.control_hz}")
    vehicle = sim.build_vehicle()
    controller.reset()
    step = controller_step(controller)
    n_ticks = sim.n_ticks or 0
    steps_per_tick = sim.steps_per_tick
    # one packed row of the tick's floats per kept tick (experiment.tick_rows), and its labels
    rows, labels = bytearray(), []
    keep, pack = rows.extend, TICK_ROW.pack
    every = sim.log_every_n_ticks  # the rows keep tick k when k % every == 0, as the logs do
    lost = None
    if loss is not None:
        loss.reset()
    wire, reference, run_tick = vehicle.wire_values, trajectory.values, vehicle.run_tick
    tick_values = vehicle.tick_values
    # The loop makes no reference cycles (reference counting frees all it drops), yet its
    # allocations would start the cyclic collector, which walks the whole heap: paused
    # while the ticks run (benchmarks/bench_in_process.py), as it was found afterwards.
    collecting = gc.isenabled()
    gc.disable()
    wall0 = time.perf_counter()
    try:
        for k in range(n_ticks):
            w = wire()
            t_usec, n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r = w
            # where the MAVLink controller would refuse the state and end the flight
            if not plausible_values(n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r):
                lost = envelope_loss(t_usec, w[1:4], w[4:7], w[7:11], w[11:14])
                break
            values = state_values_from_wire(t_usec, n, e, d, vn, ve, vd, qw, qx, qy, qz,
                                            p, q, r)
            ref = reference(values[0])
            out = step(values, ref)
            run_tick(float32_command(out[1:5]), steps_per_tick)
            applied, fault_u, dist, clipped, active = tick_values()
            if every == 1 or k % every == 0:  # TICK_PIECES' order
                keep(pack(*values, *ref, *out, *applied, *fault_u, *dist, clipped))
                labels.append(";".join(active))
            if loss is not None:  # where the controller process would give the flight up
                lost = loss.update(values[0], values[1:4], values[4:7], values[7:10], ref[0:3])
                if lost is not None:
                    break
            if progress is not None and k % 250 == 0:
                progress(k / n_ticks)
    finally:
        wall = time.perf_counter() - wall0
        if collecting:
            gc.enable()
        vehicle.close()
    data = series(rows)
    t_s = data["t_s"]
    flown_s = (float(t_s[-1]) if len(t_s) else 0.0) if lost is not None else sim.duration_s
    info = {"controller": controller.name, "duration_s": sim.duration_s,
            "physics_hz": sim.physics_hz, "control_hz": sim.control_hz, "wall_time_s": wall,
            "real_time_factor": flown_s / wall, "transport": "in-process",
            "fault_onsets_s": sorted({f.start_s for f in sim.faults})}
    if lost is not None:
        info["vehicle_lost"] = lost
    describe = getattr(controller, "estimate_description", None)
    if describe is not None:  # which estimates adapt, their bounds: for the figures
        info["estimates"] = describe()
    return FlightResult(data=data, meta={**info, **(meta or {})}, active_faults=labels)


def controller_step(controller: Controller) -> Callable[[tuple, tuple], tuple]:
    """The controller's step from the state's 16 floats and the reference's 18 to its
    output's 30 floats (`control.base.output_values`): its float path when it has one, else
    the records."""
    command = getattr(controller, "command_values", None)
    last = getattr(controller, "last_output_values", None)
    if command is not None and last is not None:
        def step(values: tuple, ref: tuple) -> tuple:
            command(values, ref)
            return last()
        return step
    return lambda values, ref: output_values(
        controller.update(vehicle_state_from_values(values), flat_output(ref)))
