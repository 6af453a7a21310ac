"""The JSBSim aircraft against Table 1: files, mass properties, motors, bad input."""

import math

import fosmc_aircraft
import numpy as np
import pytest

from fosmc_link.control.model import QuadModel
from sitl.aircraft import (
    SLUG_FT2_KG_M2,
    SLUG_KG,
    AircraftError,
    aircraft_xml,
    load_params,
)
from sitl.plant import InitialState, JsbsimQuad, PlantInputError


def test_committed_xml_is_the_rendering_of_params():
    committed = (fosmc_aircraft.ROOT / "fosmc_quad" / "fosmc_quad.xml").read_text()
    assert committed == aircraft_xml(load_params()), (
        "aircraft/fosmc_quad/fosmc_quad.xml is stale: run `python -m sitl.aircraft --write`"
    )


def test_simulator_and_controller_agree_on_table1_by_default():
    sim, belief = load_params(), QuadModel.default()
    for name in ("mass_kg", "gravity_m_s2", "inertia_kg_m2", "arm_m", "thrust_coeff_n_s2",
                 "yaw_coeff_n_m_s2", "rotor_inertia_kg_m2", "drag_coeff_n_s_m",
                 "rot_drag_coeff_n_m_s2", "omega_max_rad_s", "gyroscopic_sign"):
        assert getattr(sim, name) == getattr(belief, name), name
    assert sim.mass_kg == 0.53 and sim.inertia_kg_m2 == (0.00628,) * 3 and sim.arm_m == 0.232


def test_mass_properties_read_back_from_jsbsim():
    with JsbsimQuad() as plant:
        mass = plant.property("inertia/mass-slugs") * SLUG_KG
        inertia = [plant.property(f"inertia/i{a}{a}-slugs_ft2") * SLUG_FT2_KG_M2 for a in "xyz"]
    assert mass == pytest.approx(0.53, rel=1e-6)
    for value in inertia:
        assert value == pytest.approx(0.00628, rel=1e-6)


def test_thrust_to_weight_and_hover_command():
    p = load_params()
    assert 4 * p.thrust_coeff_n_s2 * p.omega_max_rad_s**2 / p.hover_thrust_n == pytest.approx(
        3.85, abs=0.01)
    assert p.hover_command == pytest.approx(0.5095, abs=1e-3)


def test_motor_map_command_to_omega_to_thrust():
    p = load_params()
    with JsbsimQuad(initial=InitialState(position_ned_m=(0, 0, -5))) as plant:
        plant.step([0.25, 0.5, 0.75, 1.0])
        omega = plant.state().rotor_omega_rad_s
        np.testing.assert_allclose(omega, np.array([0.25, 0.5, 0.75, 1.0]) * 400.0, rtol=1e-12)
        thrust_n = -plant.property("forces/fbz-external-lbs") * 4.4482216152605
        expected = p.thrust_coeff_n_s2 * np.sum((omega) ** 2)
        assert thrust_n == pytest.approx(expected, rel=1e-9)


def test_motor_saturation_is_clamped_and_counted():
    with JsbsimQuad(initial=InitialState(position_ned_m=(0, 0, -5))) as plant:
        plant.step([1.5, -0.2, 0.5, 0.5])
        plant.step([1.0, 0.0, 0.5, 0.5])
        omega = plant.state().rotor_omega_rad_s
        assert omega[0] == pytest.approx(400.0) and omega[1] == 0.0
        assert plant.counters.clamped_commands == 1


@pytest.mark.parametrize("bad", [[math.nan, 0.5, 0.5, 0.5], [0.5, math.inf, 0.5, 0.5],
                                 [0.5, 0.5, 0.5], "abcd"])
def test_non_finite_or_malformed_command_is_rejected_before_use(bad):
    with JsbsimQuad(initial=InitialState(position_ned_m=(0, 0, -5))) as plant:
        plant.step([0.6] * 4)
        with pytest.raises(PlantInputError):
            plant.step(bad)
        assert plant.motor_cmd.tolist() == [0.6] * 4  # the last good command is kept


def test_motor_lag_first_order():
    p = load_params().with_overrides({"motor_time_constant_s": 0.05})
    with JsbsimQuad(p, initial=InitialState(position_ned_m=(0, 0, -50),
                                            motor_cmd=(0.5,) * 4)) as plant:
        omega0 = plant.state().rotor_omega_rad_s[0]
        plant.step([1.0] * 4)
        for _ in range(49):  # 50 steps of 1 ms = one time constant
            plant.step()
        omega = plant.state().rotor_omega_rad_s[0]
    assert omega0 == pytest.approx(200.0, rel=1e-12)  # starts in equilibrium with its command
    # exact zero-order-hold lag: after one time constant, 1 - 1/e of the step
    assert (omega - 200.0) / 200.0 == pytest.approx(1 - math.exp(-1.0), rel=1e-9)


def test_overrides_render_a_different_vehicle():
    p = load_params().with_overrides({"mass_kg": 0.6})
    with JsbsimQuad(p) as plant:
        assert plant.property("inertia/mass-slugs") * SLUG_KG == pytest.approx(0.6, rel=1e-6)
        assert "fosmc-jsbsim-" in str(plant.aircraft_file)
        # loaded, the rendered files are gone (a killed process leaves nothing behind),
        # and the plant still flies and resets
        assert not plant.aircraft_file.parents[2].exists()
        plant.step([0.6] * 4)
        plant.reset()
        assert plant.state().t_s == 0.0


def test_bad_overrides_name_the_key():
    with pytest.raises(AircraftError, match="unknown vehicle parameter.*'mass'"):
        load_params().with_overrides({"mass": 1.0})
    with pytest.raises(AircraftError, match="mass_kg must be a finite number > 0"):
        load_params().with_overrides({"mass_kg": -1.0})


def test_missing_aircraft_names_the_path(monkeypatch, tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope" / "params.toml")):
        monkeypatch.setattr(fosmc_aircraft, "ROOT", tmp_path)
        fosmc_aircraft.params_path("nope")


def test_missing_xml_names_the_path(monkeypatch, tmp_path):
    params = load_params()
    (tmp_path / "fosmc_quad").mkdir()
    (tmp_path / "fosmc_quad" / "params.toml").write_bytes(fosmc_aircraft.params_path().read_bytes())
    monkeypatch.setattr(fosmc_aircraft, "ROOT", tmp_path)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "fosmc_quad" / "fosmc_quad.xml")):
        JsbsimQuad(params)


def test_sits_on_the_ground_without_bouncing_and_takes_off():
    with JsbsimQuad(initial=InitialState(on_ground=True)) as plant:
        downs = []
        for _ in range(3000):
            plant.step()
            downs.append(plant.state().position_ned_m[2])
        s = plant.state()
        assert abs(downs[-1] - downs[500]) < 1e-4  # settled and still
        assert max(downs) - min(downs) < 2e-3  # no bounce
        assert np.max(np.abs(s.euler_frd_rad[:2])) < 1e-4  # not tipped
        for _ in range(1000):
            plant.step([0.6] * 4)
        assert plant.state().position_ned_m[2] < -1.0  # climbed more than 1 m
