"""The fault-tolerant preset fosmc:ft: its effectiveness estimate, its allocator, its yaw
surrender switch, its gains' checks, and end-to-end flights with a dead motor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc_link.control.fosmc.ft_allocation import DEAD_ETA, FtAllocator
from fosmc_link.control.fosmc.ft_effectiveness import EffectivenessEstimator
from fosmc_link.control.fosmc.ft_gains import FT, FtGains, YawSurrender
from fosmc_link.control.model import QuadModel, rk4_step
from fosmc_link.control.registry import build_controller

MODEL = QuadModel.default()
DT = 1.0 / 250.0
XM = MODEL.thrust_coeff_n_s2 * MODEL.omega_sq_max  # one healthy rotor's thrust, N


def _state(t_s: float, x: np.ndarray) -> tuple[float, ...]:
    """The 16 floats the controller reads from a paper-model state (body rates taken as
    the Euler rates: the paper's Eq. 10 does so)."""
    px, py, pz, phi, th, psi, vx, vy, vz, dphi, dth, dpsi = (float(v) for v in x)
    return (t_s, px, py, pz, vx, vy, vz, phi, th, psi, dphi, dth, dpsi, dphi, dth, dpsi)


@pytest.mark.parametrize("rotor", [0, 1, 2, 3])
@pytest.mark.parametrize("rho", [0.7, 0.4])
def test_effectiveness_estimate_reads_a_known_rho_from_state_and_commands(rotor, rho):
    """The model (Eq. 9-10) with one rotor at `rho` of its thrust, commanded by the allocator
    told the truth, so that the vehicle hovers: starting from eta = 1 the estimate reads rho
    on that rotor and 1 on the others."""
    eta_true = [1.0] * 4
    eta_true[rotor] = rho
    cmd, _, _, _, _ = FtAllocator(MODEL).allocate(MODEL.hover_thrust_n, 0.0, 0.0, 0.0, eta_true)
    omega = np.array([math.sqrt(e) * c * MODEL.omega_max_rad_s
                      for e, c in zip(eta_true, cmd, strict=True)])
    est = EffectivenessEstimator(MODEL, DT, FT.effectiveness_filter_s)
    x = np.zeros(12)
    x[2] = 2.0
    est.update(_state(0.0, x), None)
    for k in range(1, 76):  # 0.3 s: ten filter time constants
        for _ in range(4):  # the plant at 1 kHz, the command held over the control step
            x = rk4_step(MODEL, x, omega, DT / 4)
        eta = est.update(_state(k * DT, x), cmd)
    assert eta[rotor] == pytest.approx(rho, abs=0.02)
    assert [e for i, e in enumerate(eta) if i != rotor] == pytest.approx([1.0] * 3, abs=0.02)


def test_effectiveness_estimate_watches_only_the_isolated_rotor():
    est = EffectivenessEstimator(MODEL, DT, FT.effectiveness_filter_s)
    est.isolated = 2
    x = np.zeros(12)
    cmd = [0.8, 0.8, 0.8, 0.8]  # w = 0.64 each, 2.5 times the hover's
    est.update(_state(0.0, x), None)
    for k in range(1, 76):  # held still: only the weight is lifted
        eta = est.update(_state(k * DT, x), cmd)
    hover_w = MODEL.hover_thrust_n / (4 * XM)
    assert eta[2] == pytest.approx(hover_w / 0.64, abs=0.02)
    assert [eta[0], eta[1], eta[3]] == [1.0, 1.0, 1.0]


def test_allocator_gives_the_demand_when_the_rotors_can():
    alloc = FtAllocator(MODEL)
    eta = [0.4, 1.0, 1.0, 1.0]
    u = (MODEL.hover_thrust_n, 0.02, -0.03, 0.005)
    cmd, x, achieved, saturated, (t_scale, k, yaw_met) = alloc.allocate(*u, eta)
    assert not saturated and t_scale == 1.0 and k == 1.0 and yaw_met
    assert achieved == pytest.approx(list(u), rel=1e-9, abs=1e-12)
    # the weak rotor is asked for more so that it gives what the law wanted
    assert cmd[0] == pytest.approx(math.sqrt(x[0] / (0.4 * XM)), rel=1e-12)


def test_allocator_saturates_yaw_first_then_roll_pitch_then_thrust():
    """Over random demands and effectiveness: every rotor within [0, eta x_max]; thrust
    met whenever roll-pitch is; roll-pitch scaled only with yaw not met; thrust clipped
    only when even zero moments could not carry it."""
    alloc = FtAllocator(MODEL)
    rng = np.random.default_rng(3)
    for _ in range(3000):
        eta = list(rng.uniform(0.0, 1.2, 4))
        u = (rng.uniform(-1, 4 * XM), rng.uniform(-1, 1), rng.uniform(-1, 1),
             rng.uniform(-0.1, 0.1))
        cmd, x, achieved, saturated, (t_scale, k, yaw_met) = alloc.allocate(*u, eta)
        bound = [0.0 if e < DEAD_ETA else e * XM for e in eta]
        assert all(-1e-12 <= xi <= b + 1e-9 for xi, b in zip(x, bound, strict=True))
        assert all(0.0 <= c <= 1.0 for c in cmd)
        if t_scale == 1.0:
            assert achieved[0] == pytest.approx(u[0], rel=1e-9, abs=1e-9)
        if k < 1.0:
            assert not yaw_met and saturated
        if not saturated:
            assert achieved == pytest.approx(list(u), rel=1e-9, abs=1e-9)
    # a yaw demand a weak rotor cannot carry is dropped; thrust and roll-pitch are kept
    u = (MODEL.hover_thrust_n, 0.01, 0.01, 0.3)
    _, _, achieved, saturated, (t_scale, k, yaw_met) = alloc.allocate(*u, [0.3, 1, 1, 1])
    assert saturated and not yaw_met and t_scale == 1.0 and k == 1.0
    assert achieved[:3] == pytest.approx(list(u[:3]), rel=1e-9)
    # a dead rotor: its bound is zero, and a probe command keeps it watched
    cmd, x, _, _, _ = alloc.allocate(MODEL.hover_thrust_n, 0.0, 0.0, 0.0, [0.0, 1, 1, 1])
    assert x[0] == 0.0 and cmd[0] > 0.0


def test_yaw_surrender_has_a_delay_and_hysteresis():
    g = FtGains()
    sw = YawSurrender(g, DT)
    n_enter = round(g.surrender_delay_s / DT)
    n_resume = round(g.resume_delay_s / DT)
    low = 0.5 * g.surrender_eta
    for _ in range(n_enter - 1):  # a misread shorter than the delay changes nothing
        assert not sw.update(low, 0.0)
    assert not sw.update(1.0, 0.0)
    for _ in range(n_enter - 1):
        assert not sw.update(low, 0.0)
    assert sw.update(low, 0.0) and sw.changed and sw.switches == 1
    between = 0.5 * (g.surrender_eta + g.resume_eta)  # within the hysteresis band: stays
    for _ in range(3 * n_resume):
        assert sw.update(between, 0.0)
    for _ in range(3 * n_resume):  # healthy rotors, but still spinning: stays
        assert sw.update(1.0, 0.5 * (g.resume_spin_rad_s + g.surrender_spin_rad_s))
    for _ in range(n_resume - 1):
        assert sw.update(1.0, 0.0)
    assert not sw.update(1.0, 0.0) and sw.changed and sw.switches == 2
    # a spin alone (yaw already lost) also gives yaw up
    for _ in range(n_enter):
        surrendered = sw.update(1.0, 2 * g.surrender_spin_rad_s)
    assert surrendered and sw.switches == 3


@pytest.mark.parametrize("overrides, message", [
    ({"ft.surrender_eta": 0.5}, "surrender_eta must be below ft.resume_eta"),
    ({"ft.surrender_delay_s": 0.0}, "surrender_delay_s must be > 0"),
    ({"ft.attitude_gain_1_s": -1.0}, "finite number >= 0"),
    ({"ft.nonsense": 1.0}, "unknown gain 'ft.nonsense'"),
])
def test_bad_ft_gains_are_one_clear_error(overrides, message):
    with pytest.raises(Exception, match=message):
        build_controller({"kind": "fosmc", "preset": "ft", "gains": overrides}, 250)


def test_the_preset_builds_and_the_default_is_unchanged():
    c = build_controller({"kind": "fosmc", "preset": "ft"}, 250)
    assert c.name == "fosmc:ft" and c.eta == [1.0] * 4 and not c.yaw_surrendered
    assert build_controller({"kind": "fosmc"}, 250).name == "fosmc:tuned"


@pytest.mark.slow
@pytest.mark.parametrize("target", ["motor1", "motor3"])
def test_a_dead_motor_in_hover_over_mavlink_is_survived_spinning_and_back_on_station(fly, target):
    r = fly("hover-motor-loss", transport="mavlink", duration_s=10.0,
            controller={"kind": "fosmc", "preset": "ft"},
            changes={"faults[0].rho": 0.0, "faults[0].start_s": 3.0,
                     "faults[0].target": target})
    s = r.summary
    assert s["vehicle_lost"] is None, r.failures
    assert s["spin"]["max_yaw_rate_rad_s"] > 6.0  # yaw given up: relaxed hover
    assert s["max_position_error_after_fault_m"] < 0.3
    assert s["max_position_error_settled_m"] < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("target", ["motor1", "motor3"])
def test_a_dead_motor_on_the_helix_is_not_lost(fly, target):
    """Example 2 with a dead motor for its U_1 loss. Without the moment gate on the
    effectiveness estimate the error grows to metres, and motor 3 is lost without
    watching only the failed rotor while spinning."""
    r = fly("paper-example-2", transport="in-process", duration_s=30.0,
            controller={"kind": "fosmc", "preset": "ft"},
            changes={"faults[0].target": target, "faults[0].rho": 0.0,
                     "faults[0].start_s": 12.0})
    assert r.summary["vehicle_lost"] is None, r.failures
    assert r.summary["max_position_error_after_fault_m"] < 0.3
    assert r.summary["max_position_error_settled_m"] < 0.05


@pytest.mark.slow
def test_yaw_is_held_again_once_a_dead_motor_comes_back(fly):
    """The rotor believed dead is still commanded a little (the probe), so its estimate
    sees it return; without the probe it would stay believed dead and the vehicle spin.
    The heading found then returns to the reference's at a bounded rate."""
    r = fly("hover-motor-loss", transport="in-process", duration_s=20.0,
            controller={"kind": "fosmc", "preset": "ft"},
            changes={"faults[0].rho": 0.0, "faults[0].start_s": 4.0, "faults[0].end_s": 8.0})
    assert r.summary["vehicle_lost"] is None, r.failures
    assert r.summary["spin"]["max_yaw_rate_rad_s"] > 6.0
    f = r.flight
    late = f.t_s > 10.0  # yaw held again at 9.88 s
    # the heading returns to the reference's at the return rate, no faster
    assert np.abs(np.diff(np.unwrap(f.euler_rad[late, 2]))).max() / np.diff(f.t_s).min() \
        < 1.5 * FT.yaw_return_rate_rad_s
    end = f.t_s > 15.0
    assert np.abs(np.unwrap(f.euler_rad[end, 2])).max() < 0.05  # back on the reference's
    assert f.position_error_m[end].max() < 0.01


@pytest.mark.slow
def test_a_yaw_given_up_in_a_saturated_start_is_held_again(fly):
    """The fast helix from 1 m off: the saturated start misreads a rotor as dead and yaw is
    given up; once that rotor reads healthy every rotor is read again and the spin decays,
    so yaw is held again (without it the others' misreads, held, kept a 1.7 rad/s spin)."""
    r = fly("hover-motor-loss", transport="in-process", duration_s=10.0,
            controller={"kind": "fosmc", "preset": "ft"},
            changes={"trajectory": {"kind": "paper_helix", "radius_m": 1.0,
                                    "climb_rate_m_s": 0.2, "duration_s": 10.0},
                     "initial.position_ned_m": [0.0, 0.0, 0.0], "faults[0].rho": 1.0,
                     "world.terrain_below_home_m": 100.0})
    assert r.summary["vehicle_lost"] is None, r.failures
    f = r.flight
    late = f.t_s > 9.0  # the heading is back on the reference's (0) and held there
    assert np.abs(np.unwrap(f.euler_rad[late, 2])).max() < 0.05
    assert f.position_error_m[late].max() < 0.1


@pytest.mark.slow
def test_a_misread_start_does_not_cycle_between_yaw_given_up_and_held(fly):
    """Example 2 on a vehicle with half the believed inertia, integer order: the start gives
    yaw up on a misread; turning the heading back at once when yaw was held again gave it
    up again, over and over, until the vehicle was lost at 21.7 s."""
    r = fly("paper-example-2", transport="in-process",
            controller={"kind": "fosmc", "preset": "ft-beta0"},
            changes={"vehicle.inertia_kg_m2": [0.00314, 0.00314, 0.00314]})
    assert r.summary["vehicle_lost"] is None, r.failures
    assert r.summary["rms_position_error_m"] < 0.02
