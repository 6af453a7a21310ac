"""The in-process flight on floats (fosmc_link.experiment.runner): the wire sample from the
plant's truth floats, a tick whose faults cannot change as one plant call, the controller's
step as 30 floats, and the recorder's rows. Real JSBSim, Example 2's disturbance and fault."""

from __future__ import annotations

import math
import struct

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


def _complex_phasors(th0, th1, th2, th3, th4):
    """The derivatives of exp(i theta) in complex arithmetic (the oracle of the float path)."""
    e = complex(math.cos(th0), math.sin(th0))
    a = th1 * th1
    return (e, e * complex(0.0, th1), e * complex(-a, th2),
            e * complex(-3.0 * th1 * th2, th3 - a * th1),
            e * complex(a * a - 3.0 * th2 * th2 - 4.0 * th1 * th3, th4 - 6.0 * a * th2))


def test_the_phasor_floats_are_complex_arithmetic_bit_for_bit():
    """_phasor_derivatives writes each complex product out on floats: the same doubles
    (signs of zero included) as complex numbers give, over ramps, turns and zero rates."""
    from fosmc_link.control.trajectories.base import _phasor_derivatives, _ramped_phase

    pack = struct.Struct("10d").pack
    cases = [_ramped_phase(0.01 * k, 2.0 * math.pi / 7.0, 3.0) for k in range(600)]
    cases += [(0.3 * k, 0.0, 0.0, 0.0, 0.0) for k in range(-20, 20)]
    cases += [(k * 0.7, -0.2 * k, 0.05 * k, -0.01 * k, 0.002 * k) for k in range(-30, 30)]
    for th in cases:
        oracle = [x for e in _complex_phasors(*th) for x in (e.real, e.imag)]
        assert pack(*_phasor_derivatives(*th)) == pack(*oracle)


@pytest.mark.parametrize("traj", [
    make_trajectory("paper_helix"), make_trajectory("circle", ramp_s=2.0),
    make_trajectory("figure8"), make_trajectory("hover", position_m=(1.0, -2.0, 3.0)),
    make_trajectory("waypoints", points_m=[(0, 0, 1), (2, 1, 3), (2, 1, 3.5)], speed_m_s=1.0,
                    hold_s=0.5, yaw_rad=[0.0, 0.4, -0.2])], ids=lambda t: type(t).__name__)
def test_a_trajectorys_values_are_its_records_floats(traj):
    """values(t) is the 18 floats update(t)'s FlatOutput holds, in FLAT_VALUES' order, and
    the controller's step on them is its step on the record."""
    from fosmc_link.control.trajectories import FLAT_VALUES, flat_values

    assert sum(FLAT_VALUES[1::2]) == 18
    for t in [-1.0, 0.0, 0.37, 2.9, 3.1, 11.0, 39.99, 45.0]:
        v = traj.values(t)
        assert len(v) == 18 and all(type(x) is float for x in v)
        assert v == flat_values(traj.update(t))
    with pytest.raises(ValueError, match="t_s must be a finite time"):
        traj.values(math.nan)


def test_the_wire_values_are_the_truth_samples_numbers():
    """wire_values (one flat tuple) against truth_sample and the record path of the state:
    the same floats, the same envelope verdict, the same 16 controller floats."""
    from fosmc_link.control.frames import state_values_from_wire
    from fosmc_link.protocol.envelope import plausible, plausible_values

    vehicle = config().build_vehicle()
    try:
        for k in range(30):
            w, sample = vehicle.wire_values(), vehicle.truth_sample()
            assert w == (sample.time_usec, *sample.position_ned_m, *sample.velocity_ned_m_s,
                         *sample.quaternion_wxyz, *sample.body_rate_frd_rad_s)
            assert plausible_values(*w[1:]) is plausible(*sample[1:]) is True
            assert state_values_from_wire(*w) == state_values_from_truth(*sample)
            vehicle.run_tick(command(k), 4)
    finally:
        vehicle.close()
    bad = list(w[1:])
    for i, value in ((0, 2e6), (4, math.nan), (12, -101.0), (6, 0.5)):
        assert not plausible_values(*bad[:i], value, *bad[i + 1:])


def test_a_ticks_disturbance_in_one_call_is_each_steps():
    """sim_steps (one call per tick) gives sim_values at each step's time, bit for bit, for
    every kind, before and after a start."""
    from sitl.aircraft import load_params
    from sitl.disturbances import make_disturbance

    params = load_params()
    for spec in (SINUSOID, {**SINUSOID, "start_s": 0.5, "phase_rad": 0.3},
                 {"kind": "constant", "force_ned_n": [1.0, 0.0, -2.0], "start_s": 0.2},
                 {"kind": "none"}):
        kind = spec["kind"]
        d = make_disturbance(kind, params, **{k: v for k, v in spec.items() if k != "kind"})
        for first in (0, 498, 499, 1000, 39_996):
            assert d.sim_steps(first, 4, 0.001) == [d.sim_values((first + k) * 0.001)
                                                   for k in range(4)]


@pytest.mark.parametrize("enabled", [True, False])
def test_the_loop_runs_without_the_cyclic_collector_and_restores_it(enabled):
    """The collector is paused while the ticks run (the progress callback sees it off) and
    left as it was found afterwards, also when the loop fails."""
    import gc

    from fosmc_link.experiment.runner import fly

    seen: list[bool] = []
    model = QuadModel.default()
    was = gc.isenabled()
    try:
        (gc.enable if enabled else gc.disable)()
        fly(config(), PidController(model, 1.0 / 250), make_trajectory("hover"),
            progress=lambda _: seen.append(gc.isenabled()))
        assert seen and not any(seen)
        assert gc.isenabled() is enabled

        def fail(_: float) -> None:
            raise RuntimeError("stop")
        with pytest.raises(RuntimeError):
            fly(config(), PidController(model, 1.0 / 250), make_trajectory("hover"),
                progress=fail)
        assert gc.isenabled() is enabled
    finally:
        (gc.enable if was else gc.disable)()
