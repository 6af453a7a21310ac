"""Numerical guards: defined behaviour for near-singular attitude, long saturation and NaN."""

import math

import numpy as np
import pytest

from fosmc_link.control.base import OUTPUT_VALUES, NonFiniteStateError, output_values
from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.law import preset
from fosmc_link.control.frames import (
    VehicleState,
    euler_from_quaternion,
    state_values,
    state_values_from_truth,
    vehicle_state_from_values,
)
from fosmc_link.control.model import QuadModel
from fosmc_link.control.trajectories import Hover
from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.spec import MissionError, mission_from_dict, prepare_mission
from fosmc_link.offboard import MAX_NONFINITE, Offboard, controller_row_values
from fosmc_link.protocol.ids import EXIT_NONFINITE, EXIT_OK
from fosmc_link.protocol.logs import CONTROLLER_COLUMNS
from fosmc_link.protocol.state import StateSample

MODEL = QuadModel.default()


def state(t=0.0, euler=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 2.0)):
    return VehicleState(t, np.array(pos, float), np.zeros(3), np.array(euler, float),
                        np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("euler", [(math.pi / 2, 0.0, 0.0), (0.0, math.pi / 2, 0.0),
                                   (math.pi, 0.0, 0.0), (1.5707, 1.5707, 3.0)])
def test_upside_down_or_on_edge_gives_finite_bounded_commands(euler):
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    out = ctl.update(state(euler=euler), Hover((0, 0, 2)).update(0.0))
    assert np.all(np.isfinite(out.u_demand)) and np.all(np.isfinite(out.motor_cmd))
    assert np.all((out.motor_cmd >= 0) & (out.motor_cmd <= 1))


@pytest.mark.slow
def test_motors_saturated_for_six_seconds_then_recovery():
    """U1 keeps 20 % from 2 s to 8 s: not enough to hover, so every motor sits at 1."""
    mission = prepare_mission("hover-motor-loss", duration_s=32.0,
                              world={"terrain_below_home_m": 200.0},
                              faults=[{"target": "U1", "kind": "loss_of_effectiveness",
                                       "start_s": 2.0, "end_s": 8.0, "rho": 0.2}],
                              # it falls 47 m and drifts 35 m off: a flyaway at 5.1 s by the
                              # default [loss]; this test is about the law's wind-up after it
                              expect={}, loss={"enabled": False})
    r = fly_in_process(mission)
    t = r.t_s
    during = (t > 3.0) & (t < 8.0)
    assert np.mean(r.motor_cmd[during] > 0.999) > 0.9  # flat out for the whole fault
    for name in ("u_demand", "motor_cmd", "fault_hat", "dist_hat", "s"):
        assert np.all(np.isfinite(r.data[name])), name
    limit_f, limit_d = preset("tuned").z.estimate_limit
    assert np.max(np.abs(r.fault_hat[:, 0])) <= limit_f + 1e-9  # no wind-up beyond the bound
    assert np.max(np.abs(r.dist_hat[:, 0])) <= limit_d + 1e-9
    fell = np.min(r.position_m[:, 2])
    assert fell < -5.0  # it really could not hold altitude
    late = t >= 29.0
    assert np.max(np.abs(r.position_m[late, 2] - 2.0)) <= 0.10  # back at 2 m


class FakeLink:
    """A VehicleLink that plays a script of states and records the answers."""

    def __init__(self, samples):
        self.samples = list(samples)
        self.sent = []
        self.finished = False
        self.interrupted = False

    def wait_for_vehicle(self, timeout_s):
        pass

    def receive_state(self, timeout_s):
        if not self.samples:
            self.finished = True
            return None
        return self.samples.pop(0)

    def send_motors(self, time_usec, motor_cmd, armed):
        self.sent.append((time_usec, np.array(motor_cmd), armed))

    def close(self):
        pass


def sample(k, nan=False):
    z = float("nan") if nan else -2.0
    return StateSample(k * 4000, (0.0, 0.0, z), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0))


def make_offboard(samples):
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    link = FakeLink(samples)
    return Offboard(ctl, Hover((0, 0, 2)), link), link


def test_a_few_nan_states_hold_the_last_command():
    off, link = make_offboard([sample(0), sample(1), sample(2, nan=True), sample(3, nan=True),
                               sample(4)])
    assert off.run() == EXIT_OK
    assert off.stats.nonfinite_states == 2
    held = [cmd for t, cmd, armed in link.sent if t in (8000, 12000)]
    np.testing.assert_array_equal(held[0], link.sent[1][1])  # the last good command
    np.testing.assert_array_equal(held[1], link.sent[1][1])
    assert all(armed for *_, armed in link.sent)


def test_a_run_of_nan_states_disarms_and_exits():
    off, link = make_offboard([sample(0)] + [sample(k, nan=True)
                                             for k in range(1, MAX_NONFINITE + 5)])
    assert off.run() == EXIT_NONFINITE
    assert off.stats.nonfinite_states == MAX_NONFINITE
    last_t, last_cmd, armed = link.sent[-1]
    assert not armed and np.all(last_cmd == 0)
    assert "non-finite" in off.stats.exit_reason


def test_nan_in_a_state_raises_before_the_controller_moves():
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    with pytest.raises(NonFiniteStateError):
        ctl.update(state(pos=(0.0, math.inf, 2.0)), Hover((0, 0, 2)).update(0.0))


@pytest.mark.parametrize("change", [{"duration_s": float("nan")},
                                    {"faults": [{"target": "U1", "kind": "bias",
                                                 "start_s": 1.0, "bias": float("nan")}]},
                                    {"controller": {"kind": "fosmc",
                                                    "gains": {"lam": float("nan")}}},
                                    {"vehicle": {"mass_kg": float("inf")}}])
def test_nan_in_a_mission_is_refused(change):
    base = {"name": "m", "duration_s": 5.0, "trajectory": {"kind": "hover"}}
    with pytest.raises(MissionError):
        mission_from_dict({**base, **change}, "missions/nan.toml")


def test_a_non_finite_state_on_the_float_path_raises():
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    hover = Hover((0.3, -0.2, 2.0))
    with pytest.raises(NonFiniteStateError):
        ctl.command_values((1.0, 0.0, 0.0, math.inf) + (0.0,) * 12, hover.values(0.0))
    with pytest.raises(NonFiniteStateError):
        ctl.update(VehicleState.from_ned(1.0, (0, 0, math.nan), (0, 0, 0), (0, 0, 0),
                                         (0, 0, 0)), hover.update(0.0))


def test_the_logged_floats_are_the_records():
    """The offboard process logs from floats (last_output_values, controller_row_values)
    without building VehicleState or ControlOutput: the same values, types and order as
    the records give, for a tuned FOSMC that saturates and tilt-limits at times."""
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    ref = Hover((2.0, -1.5, 3.0)).update(0.0)  # far enough to saturate the mixer
    rng = np.random.default_rng(11)
    seen = set()
    for k in range(60):
        s = VehicleState.from_ned(k * 0.004, rng.normal(0, 0.3, 3) + (0, 0, -2),
                                  rng.normal(0, 0.3, 3), rng.normal(0, 0.2, 3),
                                  rng.normal(0, 0.5, 3))
        rec = ctl.update(s, ref)
        values = ctl.last_output_values()
        assert values == output_values(rec)
        assert [type(v) for v in values] == [type(v) for v in output_values(rec)]
        for name, where in OUTPUT_VALUES.items():
            got = values[where]
            want = getattr(rec, name)
            assert (list(got) == want.tolist()) if isinstance(where, slice) else got == want
        row = controller_row_values(state_values(s), ref.position_m.tolist(),
                                    float(ref.yaw_rad), values)
        # the path of a controller without the float path (PID, SMC): its record, flattened
        assert row == controller_row_values(state_values(s), ref.position_m.tolist(),
                                            float(ref.yaw_rad), output_values(rec))
        # and the columns are what CONTROLLER_COLUMNS names, taken from the records by name
        named = {"ref_position_m": ref.position_m, "ref_yaw_rad": ref.yaw_rad}
        want = []
        for name, width in CONTROLLER_COLUMNS.items():
            v = named[name] if name in named else getattr(s if hasattr(s, name) else rec, name)
            got = np.atleast_1d(np.asarray(v, dtype=float)).tolist()
            assert len(got) == width, name
            want += got
        assert list(row) == want
        assert all(type(v) is float for v in row)  # %r of an int or a bool would differ
        seen.add((rec.saturated, rec.tilt_limited))
    assert (True, True) in seen or {(True, False), (False, True)} <= seen


def test_state_floats_are_the_vehicle_state():
    """The offboard process steps the controller on state_values_from_truth's 16 floats and
    builds the VehicleState after the send: floats in VehicleState's field order, the
    record's inverse, in the paper frame (y, z, pitch and yaw flipped)."""
    rng = np.random.default_rng(5)
    for k in range(50):
        q = rng.normal(0, 0.1, 4) + (1, 0, 0, 0)
        q /= np.linalg.norm(q)
        pos, vel, rates = rng.normal(0, 0.1, 3) + (0, 0, -2), rng.normal(0, 0.1, 3), \
            rng.normal(0, 0.1, 3)
        values = state_values_from_truth(4000 * k, pos.tolist(), vel.tolist(), q.tolist(),
                                         rates.tolist())
        assert len(values) == 16 and all(type(v) is float for v in values)
        state = vehicle_state_from_values(values)
        assert state.t_s == pytest.approx(k * 0.004)
        np.testing.assert_array_equal(state.position_m, pos * (1, -1, -1))
        np.testing.assert_array_equal(state.velocity_m_s, vel * (1, -1, -1))
        np.testing.assert_array_equal(state.body_rate_rad_s, rates * (1, -1, -1))
        np.testing.assert_allclose(state.euler_rad, euler_from_quaternion(q) * (1, -1, -1),
                                   rtol=1e-12, atol=1e-15)
        assert state_values(state) == values
    # a yaw of 30 degrees in NED (toward east) is -30 degrees in the paper's frame
    yaw = math.radians(30.0)
    values = state_values_from_truth(0, (0, 0, 0), (0, 0, 0),
                                     (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), (0, 0, 0))
    assert values[7:10] == pytest.approx((0.0, 0.0, -yaw))
