"""The [aero] vehicle: rotor drag that wind acts through, turbulence that acts in hover, and
the paper variant that keeps Table 1's physics exactly."""

import hashlib
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fosmc_link.experiment.spec import mission_from_dict
from sitl.aircraft import aircraft_xml, load_params
from sitl.plant import InitialState, JsbsimQuad
from sitl.turbulence import TurbulenceSettings
from sitl.vehicle import SimulatedVehicle

AERO = load_params()
PAPER = AERO.with_overrides({"variant": "paper"})
#: sha256 of aircraft/fosmc_quad/fosmc_quad.xml as rendered before [aero] existed
PRE_AERO_XML_SHA256 = "f847b2b25480ca3649ba701c599906265834796994aaf056830416928c4e06ba"
DT = 0.001


def test_the_paper_variant_renders_the_pre_aero_aircraft_byte_for_byte():
    paper = aircraft_xml(PAPER)
    assert hashlib.sha256(paper.encode()).hexdigest() == PRE_AERO_XML_SHA256
    assert "aero-fps" not in paper and "rotor-omega-total" not in paper
    aero = aircraft_xml(AERO)
    assert aero.count("velocities/u-aero-fps") == 1 and aero.count("w-aero-fps") == 1
    assert AERO.has_aero and not PAPER.has_aero
    assert AERO.rotor_drag_xy_n_s2_m == 1.19e-4 and AERO.rotor_drag_z_n_s2_m == 2.32e-4
    assert AERO.parasitic_drag_area_m2 == 0.0  # documented default: off


def _decay_rate(params, velocity_ned_m_s, axis: int) -> float:
    """Open loop at the hover command from `velocity_ned_m_s` in still air: the measured
    d(ln v)/dt over 1 s along `axis` (NED)."""
    initial = InitialState(position_ned_m=(0.0, 0.0, -50.0), velocity_ned_m_s=velocity_ned_m_s)
    with JsbsimQuad(params, dt_s=DT, initial=initial) as plant:
        v0 = plant.state().velocity_ned_m_s[axis]
        for _ in range(1000):
            plant.step()
        v1 = plant.state().velocity_ned_m_s[axis]
    return -math.log(v1 / v0) / 1.0


def test_rotor_drag_decelerates_at_its_closed_form_rate():
    """At hover rotor speed a vehicle coasting at 10 m/s loses speed at
    (k sum Omega + K_d) / m: k_xy in the rotor plane, k_z along the rotor axis."""
    omega_sum = 4 * AERO.hover_command * AERO.omega_max_rad_s
    m = AERO.mass_kg
    horizontal = (AERO.rotor_drag_xy_n_s2_m * omega_sum + AERO.drag_coeff_n_s_m[0]) / m
    assert _decay_rate(AERO, (10.0, 0.0, 0.0), 0) == pytest.approx(horizontal, rel=0.01)
    vertical = (AERO.rotor_drag_z_n_s2_m * omega_sum + AERO.drag_coeff_n_s_m[2]) / m
    # climbing at 2 m/s (vertical drag also slows the climb; gravity is balanced)
    assert _decay_rate(AERO, (0.0, 0.0, -2.0), 2) == pytest.approx(vertical, rel=0.02)
    paper = AERO.drag_coeff_n_s_m[0] / m
    assert _decay_rate(PAPER, (10.0, 0.0, 0.0), 0) == pytest.approx(paper, rel=0.01)
    assert horizontal > 100 * paper


def test_parasitic_drag_when_asked():
    """C_d A = 0.01 m^2 alone: dv/dt = -(1/2 rho C_d A v^2 + K v) / m at the start."""
    body = AERO.with_overrides({"rotor_drag_xy_n_s2_m": 0.0, "rotor_drag_z_n_s2_m": 0.0,
                                "parasitic_drag_area_m2": 0.01})
    initial = InitialState(position_ned_m=(0.0, 0.0, -50.0), velocity_ned_m_s=(10.0, 0, 0))
    with JsbsimQuad(body, dt_s=DT, initial=initial) as plant:
        rho = plant.property("atmosphere/rho-slugs_ft3") * 14.593902937206364 / 0.3048**3
        for _ in range(20):
            plant.step()
        v = plant.state().velocity_ned_m_s[0]
    expected = (0.5 * rho * 0.01 * 100.0 + body.drag_coeff_n_s_m[0] * 10.0) / body.mass_kg
    # 20 steps of drag (run_ic evaluates the initial state's forces, which act in step 1)
    assert (10.0 - v) / (20 * DT) == pytest.approx(expected, rel=0.01)


def force_balance_tilt_rad(p, wind_m_s: float) -> float:
    """The steady tilt of a vehicle held still in a horizontal wind: thrust T = 4 b Omega^2
    tilted by a balances weight, rotor drag -k sum(Omega) v_air on the body axes (k_xy in
    plane, k_z along the rotor axis; v_air = -wind) and Table 1's drag K wind."""
    m, g, b = p.mass_kg, p.gravity_m_s2, p.thrust_coeff_n_s2
    kd, kz, k_table1 = p.rotor_drag_xy_n_s2_m, p.rotor_drag_z_n_s2_m, p.drag_coeff_n_s_m[1]

    def thrust_n(a: float) -> float:  # the vertical balance, solved for T by iteration
        t = m * g
        for _ in range(60):
            s = 4 * math.sqrt(t / (4 * b))
            t = (m * g + s * wind_m_s * math.sin(a) * math.cos(a) * (kz - kd)) / math.cos(a)
        return t

    def horizontal(a: float) -> float:
        t = thrust_n(a)
        s = 4 * math.sqrt(t / (4 * b))
        drag = s * wind_m_s * (kd * math.cos(a) ** 2 + kz * math.sin(a) ** 2)
        return drag + k_table1 * wind_m_s - t * math.sin(a)

    return brentq(horizontal, 0.0, 1.0)


HOVER = {"name": "aero-hover", "duration_s": 20.0, "seed": 1,
         "initial": {"position_ned_m": [0.0, 0.0, -2.0]},
         "controller": {"kind": "fosmc", "preset": "tuned"},
         "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 2.0]}}


def _hover(fly, **changes):
    return fly(mission_from_dict({**HOVER, **changes}, "aero-hover"), transport="in-process")


@pytest.mark.slow
def test_a_5_m_s_wind_tilts_the_hover_by_the_force_balance_angle(fly):
    r = _hover(fly, disturbance={"kind": "wind", "wind_ned_m_s": [0.0, 5.0, 0.0]})
    f = r.flight
    late = f.t_s >= 15.0
    assert np.max(np.abs(f.velocity_m_s[late])) < 1e-3  # held still: a steady balance
    roll, pitch = f.euler_rad[late, 0], f.euler_rad[late, 1]
    tilt = float(np.mean(np.arccos(np.cos(roll) * np.cos(pitch))))
    expected = force_balance_tilt_rad(AERO, 5.0)
    assert math.degrees(expected) > 5.0  # Table 1 alone would tilt it by 0.03 degrees
    assert tilt == pytest.approx(expected, rel=0.05)
    # it leans into the wind: thrust toward the west, a negative roll in the paper frame
    # (x north, y west, z up), and no pitch
    assert np.mean(roll) < 0 and abs(np.mean(pitch)) < 1e-3 * abs(np.mean(roll))


@pytest.mark.slow
def test_dryden_moves_a_hover_and_is_seeded(fly):
    """The Dryden turbulence at a 5 m/s mean wind moves a hover by millimetres to
    centimetres (JSBSim's own moved it by 3e-8 m); the same seed flies the same series,
    another seed another."""
    def turbulence(seed):
        return _hover(fly, seed=seed, disturbance={
            "kind": "turbulence", "model": "dryden", "wind_ned_m_s": [0.0, 5.0, 0.0]})

    windless = _hover(fly).summary["rms_position_error_m"]
    mean_only = _hover(fly, disturbance={"kind": "wind", "wind_ned_m_s": [0.0, 5.0, 0.0]})
    first, again, other = turbulence(1), turbulence(1), turbulence(2)
    rms = first.summary["rms_position_error_m"]
    assert abs(rms - windless) >= 1e-3
    assert abs(rms - mean_only.summary["rms_position_error_m"]) >= 1e-3
    assert np.array_equal(first.flight.position_m, again.flight.position_m)
    assert not np.array_equal(first.flight.position_m, other.flight.position_m)
    # about its own mean, the turbulent hover wanders; the steady one does not
    late = first.flight.t_s >= 5.0
    wander = first.flight.position_m[late] - first.flight.position_m[late].mean(axis=0)
    assert np.sqrt(np.mean(np.sum(wander**2, axis=1))) >= 1e-3


def test_gusts_reach_jsbsim_on_every_path():
    """The bridge's path (prepare_tick, then a tick in one plant call) and the step-by-step
    path add the same gust before each physics step: the same state, bit for bit, and the
    air's velocity is the mean wind plus the gust."""
    settings = TurbulenceSettings("dryden", 5.0, 3, 2.0)

    def vehicle():
        return SimulatedVehicle(AERO, wind_ned_m_s=(0.0, 5.0, 0.0), turbulence=settings,
                                seed=4, initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)))

    fast, slow = vehicle(), vehicle()
    cmd = [AERO.hover_command] * 4
    for _ in range(100):
        fast.prepare_tick(4)
        fast.run_tick(cmd, 4)
        slow.run_tick(cmd, 4)
    assert fast.plant.state_values() == slow.plant.state_values()
    gusts = vehicle().plant._gusts.take(400)  # the series both consumed, the last in force
    mean_plus_gust = np.array([0.0, 5.0, 0.0]) + gusts[-1]
    state = fast.plant.state()
    np.testing.assert_allclose(state.velocity_ned_m_s - state.air_velocity_ned_m_s,
                               mean_plus_gust, rtol=0, atol=1e-12)
    assert np.linalg.norm(gusts[-1]) > 0.01
    still = SimulatedVehicle(AERO, initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)))
    assert still.plant._gusts is None  # no turbulence: the windless loop, untouched
