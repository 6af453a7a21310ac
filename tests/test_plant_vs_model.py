"""JSBSim against Eq. 9-10: same initial state, same rotor speeds, open loop, dt = 1 ms.

The paper's model runs in its z-up frame; JSBSim in NED/FRD. Comparing them checks
the aircraft file, the unit conversions and every sign of docs/frames.md at once. The
plant flies the "paper" variant (Table 1 alone, no [aero]), which is what Eq. 9-10 state.
"""

import math

import numpy as np
import pytest

from fosmc_link.control.frames import VehicleState, euler_frd_to_paper, frd_to_paper_body
from fosmc_link.control.mixer import Mixer, hover_command
from fosmc_link.control.model import QuadModel, rk4_step
from sitl.aircraft import load_params
from sitl.plant import InitialState, JsbsimQuad

DT = 0.001
MODEL = QuadModel.default()
PAPER = load_params().with_overrides({"variant": "paper"})
OMEGA_HOVER = hover_command(MODEL) * MODEL.omega_max_rad_s


def omega_for(u: np.ndarray) -> np.ndarray:
    """Rotor speeds that realise U exactly (test inputs are chosen feasible)."""
    omega_sq = Mixer(MODEL).omega_sq(u)
    assert np.all(omega_sq > 0)
    return np.sqrt(omega_sq)


def fly_both(initial: InitialState, omega: np.ndarray, duration_s: float,
             wind_ned_m_s=(0.0, 0.0, 0.0)):
    """Return (times, jsbsim states, model states); states as paper-frame 12-vectors."""
    cmd = tuple((omega / MODEL.omega_max_rad_s).tolist())
    initial = InitialState(**{**{f: getattr(initial, f) for f in initial.__slots__},
                              "motor_cmd": cmd})
    n = round(duration_s / DT)
    with JsbsimQuad(PAPER, initial=initial) as plant:
        plant.set_wind(np.array(wind_ned_m_s))
        s0 = plant.state()
        vs = VehicleState.from_ned(0.0, s0.position_ned_m, s0.velocity_ned_m_s,
                                   s0.euler_frd_rad, s0.body_rate_frd_rad_s)
        x = np.concatenate([vs.position_m, vs.euler_rad, vs.velocity_m_s, vs.euler_rate_rad_s])
        wind_paper = np.array(wind_ned_m_s) * np.array([1, -1, -1])
        sim, mod, rates = [], [], []
        for _ in range(n):
            plant.step()
            x = rk4_step(MODEL, x, omega, DT, wind_m_s=wind_paper)
            s = plant.state()
            v = VehicleState.from_ned(s.t_s, s.position_ned_m, s.velocity_ned_m_s,
                                      s.euler_frd_rad, s.body_rate_frd_rad_s)
            sim.append(np.concatenate([v.position_m, v.euler_rad, v.velocity_m_s,
                                       v.euler_rate_rad_s]))
            rates.append(frd_to_paper_body(s.body_rate_frd_rad_s))
            mod.append(x.copy())
    t = DT * np.arange(1, n + 1)
    return t, np.array(sim), np.array(mod), np.array(rates)


def test_hover_holds_altitude_in_jsbsim_and_in_the_model():
    t, sim, mod, _ = fly_both(InitialState(position_ned_m=(0, 0, -2)),
                              np.full(4, OMEGA_HOVER), 10.0)
    assert abs(sim[-1, 2] - 2.0) <= 1e-3
    assert abs(mod[-1, 2] - 2.0) <= 1e-3
    assert np.max(np.abs(sim[:, :2])) < 1e-6  # no sideways drift either


@pytest.mark.parametrize("axis, torque_n_m", [(1, 2e-4), (1, -2e-4), (2, 2e-4), (2, -2e-4),
                                              (3, 1e-4), (3, -1e-4)])
def test_pure_torque_gives_angular_acceleration_u_over_i(axis, torque_n_m):
    """A rotor-speed difference with thrust held at hover: the rate ramps at U/I."""
    u = np.array([MODEL.hover_thrust_n, 0.0, 0.0, 0.0])
    u[axis] = torque_n_m
    t, sim, mod, rates = fly_both(InitialState(position_ned_m=(0, 0, -10)), omega_for(u), 2.0)
    expected = torque_n_m / MODEL.inertia_kg_m2[axis - 1]
    k = axis - 1
    # body-rate slope over the first 0.2 s (drag K*w|w| is below 1e-7 of U there)
    window = t <= 0.2
    slope_sim = np.polyfit(t[window], rates[window, k], 1)[0]
    slope_model = np.polyfit(t[window], mod[window, 9 + k], 1)[0]
    assert slope_sim == pytest.approx(expected, rel=1e-3)
    assert slope_model == pytest.approx(expected, rel=1e-3)
    # and the two agree on the attitude over the whole 2 s
    np.testing.assert_allclose(sim[:, 3 + k], mod[:, 3 + k], rtol=0,
                               atol=1e-3 * np.max(np.abs(mod[:, 3 + k])))


def test_translational_drag_at_10_m_s():
    initial = InitialState(position_ned_m=(0, 0, -10), velocity_ned_m_s=(10.0, 0.0, 0.0))
    t, sim, mod, _ = fly_both(initial, np.full(4, OMEGA_HOVER), 2.0)
    loss_sim, loss_model = 10.0 - sim[-1, 6], 10.0 - mod[-1, 6]
    expected = 10.0 * (1 - math.exp(-MODEL.drag_coeff_n_s_m[0] / MODEL.mass_kg * 2.0))
    assert loss_model == pytest.approx(expected, rel=1e-3)
    assert loss_sim == pytest.approx(loss_model, rel=0.01)


def test_drag_acts_on_air_relative_velocity():
    """Still air moving at 10 m/s east pushes a still vehicle east, as in the model."""
    t, sim, mod, _ = fly_both(InitialState(position_ned_m=(0, 0, -10)),
                              np.full(4, OMEGA_HOVER), 2.0, wind_ned_m_s=(0.0, 10.0, 0.0))
    gain_sim, gain_model = -sim[-1, 7], -mod[-1, 7]  # paper y is west: east is negative y
    assert gain_model > 0.02
    assert gain_sim == pytest.approx(gain_model, rel=0.01)


def test_vertical_drag():
    initial = InitialState(position_ned_m=(0, 0, -10), velocity_ned_m_s=(0.0, 0.0, -5.0))
    t, sim, mod, _ = fly_both(initial, np.full(4, OMEGA_HOVER), 2.0)
    loss_sim, loss_model = 5.0 - sim[-1, 8], 5.0 - mod[-1, 8]
    assert loss_model == pytest.approx(5.0 * MODEL.drag_coeff_n_s_m[2] / MODEL.mass_kg * 2.0,
                                       rel=0.01)
    assert loss_sim == pytest.approx(loss_model, rel=0.01)


def test_gyroscopic_coupling_sign_and_size():
    """Roll rate with unbalanced spin (Omega != 0) accelerates pitch: I_r*Omega*phidot/I_y."""
    u = np.array([MODEL.hover_thrust_n, 0.0, 0.0, 2e-3])  # yaw demand unbalances the spins
    omega = omega_for(u)
    om = -omega[0] + omega[1] - omega[2] + omega[3]
    assert om > 1.0
    p0 = 0.5
    initial = InitialState(position_ned_m=(0, 0, -10), body_rate_frd_rad_s=(p0, 0.0, 0.0))
    t, sim, mod, rates = fly_both(initial, omega, 0.05)
    expected_qdot_paper = MODEL.rotor_inertia_kg_m2 * om * p0 / MODEL.inertia_kg_m2[1]
    window = t <= 0.02
    slope_sim = np.polyfit(t[window], rates[window, 1], 1)[0]
    slope_model = np.polyfit(t[window], mod[window, 10], 1)[0]
    assert np.sign(slope_sim) == np.sign(expected_qdot_paper) == np.sign(slope_model)
    assert slope_sim == pytest.approx(expected_qdot_paper, rel=0.01)
    assert slope_model == pytest.approx(expected_qdot_paper, rel=0.01)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_rotational_drag(axis):
    """A spinning vehicle with balanced rotors slows as -K w|w| / I, in both models."""
    rate = np.zeros(3)
    rate[axis] = 3.0
    frd = rate * np.array([1, -1, -1])  # the same paper-frame spin, given in FRD
    initial = InitialState(position_ned_m=(0, 0, -10), body_rate_frd_rad_s=tuple(frd))
    t, sim, mod, rates = fly_both(initial, np.full(4, OMEGA_HOVER), 0.05)
    expected = -MODEL.rot_drag_coeff_n_m_s2[axis] * 9.0 / MODEL.inertia_kg_m2[axis]
    window = t <= 0.02
    slope_sim = np.polyfit(t[window], rates[window, axis], 1)[0]
    assert slope_sim == pytest.approx(expected, rel=0.01)
    slope_model = np.polyfit(t[window], mod[window, 9 + axis], 1)[0]
    if axis == 0:  # the model's Euler-rate form adds nothing for a pure roll
        assert slope_model == pytest.approx(expected, rel=0.01)


def test_frames_roundtrip_euler_and_rates():
    e = np.array([0.1, -0.2, 0.3])
    assert np.allclose(euler_frd_to_paper(e), [0.1, 0.2, -0.3])
    assert np.allclose(frd_to_paper_body(e), [0.1, 0.2, -0.3])
