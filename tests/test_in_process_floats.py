"""The in-process flight on floats (fosmc_link.experiment.runner): the wire sample from the
plant's truth floats, a tick whose faults cannot change as one plant call, the controller's
step as 30 floats, and the recorder's rows. Real JSBSim, Example 2's disturbance and fault."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc_link.control.base import output_values
from fosmc_link.control.frames import state_values_from_truth, vehicle_state_from_values
from fosmc_link.control.model import QuadModel
from fosmc_link.control.pid import PidController
from fosmc_link.control.registry import build_controller
from fosmc_link.control.trajectories import make_trajectory
from fosmc_link.experiment.result import FlightRecorder
from fosmc_link.experiment.runner import controller_step
from fosmc_link.protocol.logs import SERIES
from sitl.config import SimConfig
from sitl.faults import Fault
from sitl.plant import InitialState
from sitl.vehicle import truth_fields

SINUSOID = {"kind": "sinusoid", "amplitude": 0.5, "omega_rad_s": 0.05 * math.pi}


def config(**kw) -> SimConfig:
    return SimConfig(duration_s=1.0, terrain_below_home_m=100.0, vehicle={"variant": "paper"},
                     initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)),
                     disturbance=SINUSOID, **kw)


def command(k: int) -> tuple[float, float, float, float]:
    return tuple(0.55 + 0.02 * math.sin(0.3 * k + i) for i in range(4))  # type: ignore[return-value]


def test_truth_sample_is_the_rounded_state():
    vehicle = config().build_vehicle()
    first = vehicle.truth_sample()
    try:
        for k in range(40):
            assert vehicle.truth_sample() == truth_fields(vehicle.state())
            vehicle.run_tick(command(k), 4)
        assert vehicle.truth_sample().position_ned_m != first.position_ned_m  # it moved
        assert vehicle.truth_sample().time_usec == 160_000
    finally:
        vehicle.close()


def test_a_tick_is_the_plant_stepped_with_the_disturbance_of_each_step():
    """run_tick's single plant call against the plant stepped by hand, the disturbance set
    at every physics step's time: the same state, bit for bit."""
    by_tick, by_step = config().build_vehicle(), config().build_vehicle()
    plant, values_at = by_step.plant, by_step.disturbance.sim_values
    try:
        for k in range(50):
            by_tick.run_tick(command(k), 4)
            for _ in range(4):
                plant.set_disturbance_floats(values_at(plant.t_s))
                plant.step(list(command(k)))
        assert by_tick.plant.truth() == plant.truth()
        assert by_tick.tick_values()[2] == by_tick.disturbance.paper_values(196 * plant.dt_s)
        assert any(by_tick.tick_values()[2])  # the disturbance acted
    finally:
        by_tick.close()
        by_step.close()


def test_a_static_fault_is_applied_over_the_whole_tick():
    vehicle = config(faults=(Fault("U1", "loss_of_effectiveness", 0.0, rho=0.7),)).build_vehicle()
    try:
        vehicle.run_tick((0.6, 0.6, 0.6, 0.6), 4)
        applied, fault_u, _, clipped, labels = vehicle.tick_values()
        assert applied == pytest.approx([0.6 * math.sqrt(0.7)] * 4, rel=1e-12)
        assert fault_u[0] < 0 and fault_u[1:] == pytest.approx([0, 0, 0], abs=1e-12)
        assert not clipped and labels == ("U1:loss_of_effectiveness(rho=0.7)",)
    finally:
        vehicle.close()


@pytest.mark.parametrize("kind", ["fosmc", "pid"])
def test_the_step_gives_the_records_values(kind):
    """controller_step's 30 floats (the float path for FOSMC, the record for PID) are
    output_values of a fresh controller's update on the same state."""
    model = QuadModel.default()
    make = (lambda: build_controller({"kind": "fosmc", "preset": "tuned"}, 250, model=model)) \
        if kind == "fosmc" else (lambda: PidController(model, 1 / 250))
    fast, reference = make(), make()
    fast.reset()
    reference.reset()
    step = controller_step(fast)
    trajectory = make_trajectory("hover", position_m=(0.1, -0.2, 2.3), yaw_rad=0.1)
    for k in range(20):
        values = state_values_from_truth(k * 4000, (0.01 * k, 0.0, -2.0), (0.0, 0.1, 0.0),
                                         (math.cos(0.01 * k), math.sin(0.01 * k), 0.0, 0.0),
                                         (0.01, -0.02, 0.03))
        out = step(values, trajectory.values(values[0]))
        assert len(out) == 30
        assert out == output_values(reference.update(vehicle_state_from_values(values),
                                                     trajectory.update(values[0])))


def test_rows_by_name_and_by_floats_give_the_same_result():
    width = sum(SERIES.values())
    rows = [tuple(float(k * width + i) for i in range(width)) for k in range(3)]
    by_floats, by_name = FlightRecorder(), FlightRecorder()
    for row in rows:
        by_floats.append_row(row)
        named, col = {}, 0
        for name, w in SERIES.items():
            named[name] = row[col] if w == 1 else np.array(row[col:col + w])
            col += w
        by_name.append(**named)
    a, b = by_floats.finish({}), by_name.finish({})
    for name, w in SERIES.items():
        assert a.data[name].shape == ((3, w) if w > 1 else (3,))
        assert np.array_equal(a.data[name], b.data[name])
    assert a.data["dist_true"][2].tolist() == list(rows[2][-7:-1])
    with pytest.raises(ValueError, match="s has 3 values, not 4"):
        by_name.append(**{**named, "s": np.zeros(3)})
    assert FlightRecorder().finish({}).data["u_demand"].shape == (0, 4)
