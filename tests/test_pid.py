"""fosmc_link.control.pid: the PX4-style cascaded PID baseline, flown on the JSBSim plant in process
(physics 1 kHz, control 250 Hz) and checked on bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc_link.control.base import NonFiniteStateError
from fosmc_link.control.frames import VehicleState, euler_from_quaternion, vehicle_state_from_truth
from fosmc_link.control.model import QuadModel
from fosmc_link.control.pid import PidController, PidGains
from fosmc_link.control.trajectories import make_trajectory
from fosmc_link.experiment.runner import fly
from sitl.config import SimConfig
from sitl.faults import Fault
from sitl.plant import InitialState
from sitl.vehicle import truth_fields

MODEL = QuadModel.default()
DT = 1.0 / 250
AT_2M = InitialState(position_ned_m=(0.0, 0.0, -2.0))


def sim(duration_s: float, initial: InitialState = AT_2M, **kw) -> SimConfig:
    # ground 100 m below the origin, as in the paper's flights (which start at z = 0), and
    # the paper's vehicle (Table 1 alone), whose README figures these bounds quote
    return SimConfig(duration_s=duration_s, initial=initial, terrain_below_home_m=100.0,
                     vehicle={"variant": "paper"}, **kw)


def fly_to(position_m, yaw_rad: float = 0.0, duration_s: float = 4.0):
    """Hover at 2 m, then hold `position_m` / `yaw_rad` (paper frame); the final NED truth."""
    cfg = sim(duration_s)
    traj = make_trajectory("hover", position_m=position_m, yaw_rad=yaw_rad)
    ctl = PidController(MODEL, DT)
    vehicle = cfg.build_vehicle()
    try:
        for _ in range(cfg.n_ticks):
            truth = truth_fields(vehicle.state())
            state = vehicle_state_from_truth(truth.time_usec, truth.position_ned_m,
                                             truth.velocity_ned_m_s, truth.quaternion_wxyz,
                                             truth.body_rate_frd_rad_s)
            vehicle.advance(ctl.update(state, traj.update(state.t_s)).motor_cmd,
                            cfg.steps_per_tick)
        return truth_fields(vehicle.state())
    finally:
        vehicle.close()


def state_at_hover(**changes) -> VehicleState:
    values = dict(t_s=0.0, position_m=np.array([0.0, 0.0, 2.0]), velocity_m_s=np.zeros(3),
                  euler_rad=np.zeros(3), euler_rate_rad_s=np.zeros(3),
                  body_rate_rad_s=np.zeros(3))
    values.update(changes)
    return VehicleState(**values)


# -- flights ---------------------------------------------------------------------------

@pytest.mark.slow
def test_hover_at_2m_holds_within_1cm():
    r = fly(sim(10.0), PidController(MODEL, DT), make_trajectory("hover", position_m=(0, 0, 2)))
    assert r.max_position_error_m() < 0.01
    assert r.saturation_fraction() == 0.0
    assert np.max(np.abs(r.euler_rad)) < 0.01


@pytest.mark.slow
def test_north_step_moves_north():
    truth = fly_to((1.0, 0.0, 2.0))
    n, e, d = truth.position_ned_m
    assert n == pytest.approx(1.0, abs=0.05)
    assert abs(e) < 0.02 and d == pytest.approx(-2.0, abs=0.02)


@pytest.mark.slow
def test_paper_y_step_moves_west():
    truth = fly_to((0.0, 1.0, 2.0))
    n, e, d = truth.position_ned_m
    assert e == pytest.approx(-1.0, abs=0.05)  # paper +y is west: NED east decreases
    assert abs(n) < 0.02 and d == pytest.approx(-2.0, abs=0.02)


@pytest.mark.slow
def test_yaw_step_turns_counter_clockwise_seen_from_above():
    truth = fly_to((0.0, 0.0, 2.0), yaw_rad=0.3)
    yaw_ned = euler_from_quaternion(np.asarray(truth.quaternion_wxyz))[2]
    assert yaw_ned == pytest.approx(-0.3, abs=0.01)  # paper psi +0.3 = NED yaw -0.3
    assert np.linalg.norm(np.asarray(truth.position_ned_m) - [0, 0, -2]) < 0.01


@pytest.mark.slow
def test_paper_helix_example1():
    # measured with the default gains: RMS 3-D error over [5, 40] s = 0.36 mm (1 m initial
    # error, start at rest); max after 10 s 0.07 mm; the mixer never saturates
    r = fly(sim(40.0, InitialState()), PidController(MODEL, DT), make_trajectory("paper_helix"))
    assert r.position_error_m[0] == pytest.approx(1.0, abs=1e-6)
    assert r.rms_position_error_m(5.0, 40.0) < 0.36e-3 * 1.5
    assert r.max_position_error_m(10.0) < 1e-3


@pytest.mark.slow
def test_paper_example2_stays_bounded():
    # measured: RMS over [5, 40] s = 10.2 mm, max after 10 s = 38.6 mm (the sag when U_1
    # loses 30 % at t = 10 s), no saturation
    cfg = sim(40.0, InitialState(), faults=(Fault("U1", "loss_of_effectiveness", 10.0, rho=0.7),),
              disturbance={"kind": "sinusoid"})
    r = fly(cfg, PidController(MODEL, DT), make_trajectory("paper_helix"))
    assert r.rms_position_error_m(5.0, 40.0) < 0.0102 * 1.5
    assert r.max_position_error_m(10.0) < 0.06
    assert np.max(np.abs(r.position_m[-250:] - r.ref_position_m[-250:])) < 0.04


# -- interface and input checks ----------------------------------------------------------

def test_at_hover_it_asks_for_the_weight_and_no_moments():
    ctl = PidController(MODEL, DT)
    out = ctl.update(state_at_hover(), make_trajectory("hover", position_m=(0, 0, 2)).update(0))
    assert out.u_demand[0] == pytest.approx(MODEL.hover_thrust_n, rel=1e-9)
    np.testing.assert_allclose(out.u_demand[1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(out.attitude_ref_rad, 0.0, atol=1e-12)
    assert not out.saturated and not out.tilt_limited
    for v in (out.s, out.fault_hat, out.dist_hat):
        np.testing.assert_array_equal(v, np.zeros(4))


def test_tilt_limit_and_attitude_setpoint_direction():
    ctl = PidController(MODEL, DT)
    far_north = make_trajectory("hover", position_m=(50.0, 0.0, 2.0)).update(0)
    out = ctl.update(state_at_hover(), far_north)
    assert out.tilt_limited
    assert out.attitude_ref_rad[1] == pytest.approx(math.radians(35.0), abs=1e-9)  # pitch fwd
    assert out.attitude_ref_rad[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("field", ["position_m", "velocity_m_s", "euler_rad", "body_rate_rad_s"])
def test_nan_state_raises_before_any_change(field):
    ctl = PidController(MODEL, DT)
    ref = make_trajectory("hover", position_m=(1, 0, 2)).update(0)
    ctl.update(state_at_hover(), ref)
    before = (ctl.vel_integral.copy(), ctl.rate_integral.copy())
    bad = np.zeros(3)
    bad[1] = np.nan
    with pytest.raises(NonFiniteStateError):
        ctl.update(state_at_hover(t_s=DT, **{field: bad}), ref)
    np.testing.assert_array_equal(ctl.vel_integral, before[0])
    np.testing.assert_array_equal(ctl.rate_integral, before[1])


def test_reset_clears_the_integrators():
    ctl = PidController(MODEL, DT)
    ref = make_trajectory("hover", position_m=(0.3, 0.2, 2.5)).update(0)
    for k in range(10):
        ctl.update(state_at_hover(t_s=k * DT), ref)
    assert np.any(ctl.vel_integral != 0)
    ctl.reset()
    np.testing.assert_array_equal(ctl.vel_integral, 0.0)
    np.testing.assert_array_equal(ctl.rate_integral, 0.0)


def test_no_windup_while_the_mixer_saturates():
    """A yaw demand far beyond the motors: the yaw-rate integral must not grow."""
    ctl = PidController(MODEL, DT)
    ref = make_trajectory("hover", position_m=(0, 0, 2), yaw_rad=3.0).update(0)
    spinning = state_at_hover(body_rate_rad_s=np.array([0.0, 0.0, -3.0]))
    saturated = 0
    for k in range(200):
        out = ctl.update(state_at_hover(t_s=k * DT, body_rate_rad_s=spinning.body_rate_rad_s),
                         ref)
        saturated += out.saturated
    assert saturated == 200
    assert ctl.rate_integral[2] == 0.0


@pytest.mark.parametrize("name,value", [("pos_p_xy", -1.0), ("vel_i_z", math.nan),
                                        ("rate_d_rp", math.inf), ("att_p_yaw", -0.1),
                                        ("vel_p_xy", True), ("max_tilt_rad", 2.0),
                                        ("thrust_max", 1.5), ("rate_d_cutoff_hz", 0.0)])
def test_bad_gains_raise_naming_the_gain(name, value):
    with pytest.raises(ValueError, match=name):
        PidGains(**{name: value})


def test_bad_dt_raises():
    with pytest.raises(ValueError, match="dt_s"):
        PidController(MODEL, 0.0)
