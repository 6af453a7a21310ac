"""Eq. 1 and its saturated inverse."""

import numpy as np
import pytest

from fosmc_link.control.mixer import Mixer, hover_command
from fosmc_link.control.model import (
    QuadModel,
    mixer_matrix,
    rotor_thrusts,
    thrust_moments,
    yaw_pair_sum_n,
)

MODEL = QuadModel.default()
MIX = Mixer(MODEL)


def test_inverse_times_matrix_is_identity():
    np.testing.assert_allclose(MIX.inverse @ mixer_matrix(MODEL), np.eye(4), atol=1e-9)


def test_u_to_omega_sq_to_u_round_trips_when_feasible():
    rng = np.random.default_rng(1)
    for _ in range(200):
        u = np.array([rng.uniform(2, 12), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                      rng.uniform(-2e-3, 2e-3)])
        out = MIX(u)
        if not out.saturated:
            np.testing.assert_allclose(out.u_achieved, u, rtol=1e-9, atol=1e-12)


def test_signs_match_the_rotor_layout():
    """+U_phi speeds the left rotor (4), +U_theta the rear (3), +U_psi rotors 2 and 4."""
    base = np.array([MODEL.hover_thrust_n, 0, 0, 0])
    hover = MIX(base).motor_cmd
    rolled = MIX(base + [0, 0.02, 0, 0]).motor_cmd
    pitched = MIX(base + [0, 0, 0.02, 0]).motor_cmd
    assert rolled[3] > hover[3] > rolled[1]
    assert pitched[2] > hover[2] > pitched[0]
    yawed = MIX(base + [0, 0, 0, 1e-3]).motor_cmd
    assert yawed[1] > hover[1] and yawed[3] > hover[3] and yawed[0] < hover[0]


def test_hover_command():
    assert MIX(np.array([MODEL.hover_thrust_n, 0, 0, 0])).motor_cmd == pytest.approx(
        [hover_command(MODEL)] * 4, rel=1e-12)


def test_saturation_never_negative_and_gives_up_yaw_first():
    rng = np.random.default_rng(2)
    for _ in range(2000):
        u = np.array([rng.uniform(-5, 30), rng.uniform(-3, 3), rng.uniform(-3, 3),
                      rng.uniform(-0.5, 0.5)])
        out = MIX(u)
        assert np.all(out.omega_sq_rad2_s2 >= 0.0)
        assert np.all(out.motor_cmd <= 1.0 + 1e-12)
        assert out.yaw_scale <= 1.0 and out.roll_pitch_scale <= 1.0
        if out.roll_pitch_scale < 1.0:
            assert out.yaw_scale == 0.0  # yaw goes before roll and pitch do
    # a yaw demand that would drive two motors negative is dropped, thrust and roll kept
    u = np.array([MODEL.hover_thrust_n, 0.01, 0.0, 0.2])
    out = MIX(u)
    assert out.saturated and out.yaw_scale < 1.0
    assert out.u_achieved[0] == pytest.approx(u[0], rel=1e-9)
    assert out.u_achieved[1] == pytest.approx(u[1], rel=1e-9)


def test_thrust_beyond_the_motors_is_clipped_and_reported():
    out = MIX(np.array([100.0, 0, 0, 0]))
    assert out.saturated and out.thrust_scale < 1
    assert out.motor_cmd == pytest.approx([1.0] * 4)


def test_bad_input():
    with pytest.raises(ValueError, match="4 finite"):
        MIX(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="4 finite"):
        MIX(np.zeros(3))


def test_eq1_on_rotor_thrusts_is_the_mixer_matrix_and_inverts():
    """The fault-tolerant layers' form of Eq. 1, on thrusts x_i = b Omega_i^2: M with b
    taken into the x_i, and `rotor_thrusts` (from the pair sum S13) its inverse."""
    b, arm, kappa = MODEL.thrust_coeff_n_s2, MODEL.arm_m, MODEL.kappa_m
    assert MODEL.rotor_thrust_max_n == b * MODEL.omega_max_rad_s**2
    assert kappa == MODEL.yaw_coeff_n_m_s2 / b
    rng = np.random.default_rng(7)
    for _ in range(200):
        x = rng.uniform(0.0, MODEL.rotor_thrust_max_n, 4)
        u = thrust_moments(*x.tolist(), arm, kappa)
        np.testing.assert_allclose(u, mixer_matrix(MODEL) @ (x / b), rtol=1e-12, atol=1e-15)
        s13 = yaw_pair_sum_n(u[0], u[3], kappa)
        assert s13 == pytest.approx(x[0] + x[2], rel=1e-12)
        np.testing.assert_allclose(rotor_thrusts(u[0], s13, u[1] / arm, u[2] / arm), x,
                                   rtol=1e-9, atol=1e-12)
