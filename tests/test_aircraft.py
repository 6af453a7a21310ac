"""The vehicle, stated once: its parser, the mixer and hover command derived from it, and
the JSBSim aircraft against Table 1 (files, mass properties, motors, bad input)."""

import dataclasses
import math
from pathlib import Path

import fosmc_aircraft
import numpy as np
import pytest
from test_architecture import _copy_tree, lint_imports

from fosmc_link.control.mixer import Mixer
from fosmc_link.control.model import QuadModel, mixer_matrix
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
    for f in dataclasses.fields(QuadModel):
        assert getattr(sim, f.name) == getattr(belief, f.name), f.name
    assert sim.mass_kg == 0.53 and sim.inertia_kg_m2 == (0.00628,) * 3 and sim.arm_m == 0.232
    assert np.array_equal(np.array(sim.mixer_rows), mixer_matrix(belief))


def test_a_mismatched_belief_keeps_its_own_numbers():
    belief = QuadModel.default().replace(thrust_coeff_n_s2=3.3e-5, arm_m=0.25)
    m = mixer_matrix(belief)
    assert m[0, 0] == 3.3e-5 and m[1, 3] == 3.3e-5 * 0.25
    assert not np.array_equal(m, np.array(load_params().mixer_rows))


def test_the_shipped_file_is_parsed_once_per_process(monkeypatch):
    calls = []
    parse = fosmc_aircraft.parse_params

    def counting(path):
        calls.append(path)
        return parse(path)

    monkeypatch.setattr(fosmc_aircraft, "parse_params", counting)
    fosmc_aircraft._shipped.cache_clear()
    try:
        first = load_params()
        for _ in range(3):
            QuadModel.default()
            assert load_params() is first
        assert calls == [fosmc_aircraft.params_path()]
    finally:
        fosmc_aircraft._shipped.cache_clear()


def test_mixer_follows_the_rotor_layout():
    """Eq. 1 from the plus layout: thrust b, roll y*b*l, pitch -x*b*l, yaw +-d; exact zeros."""
    p = load_params()
    b, bl, d = p.thrust_coeff_n_s2, p.thrust_coeff_n_s2 * p.arm_m, p.yaw_coeff_n_m_s2
    assert p.mixer_rows == ((b, b, b, b), (0.0, -bl, 0.0, bl), (-bl, 0.0, bl, 0.0),
                            (-d, d, -d, d))
    assert all(math.copysign(1.0, v) == 1.0 for row in p.mixer_rows for v in row if v == 0.0)
    assert [r.number for r in fosmc_aircraft.ROTORS] == [1, 2, 3, 4]
    assert [(r.x_arm, r.y_arm) for r in fosmc_aircraft.ROTORS] == [(1, 0), (0, -1), (-1, 0),
                                                                   (0, 1)]


def _write_params(tmp_path: Path, edit) -> Path:  # noqa: ANN001 - a str -> str function
    path = tmp_path / "params.toml"
    path.write_text(edit(fosmc_aircraft.params_path().read_text()))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace("mass_kg = 0.53", "mass_kg = -0.53"),
     r"\[table1\] mass_kg: mass_kg must be a finite number > 0, got -0.53"),
    (lambda s: s.replace("time_constant_s = 0.0", "time_constant_s = -1.0"),
     r"\[motor\] time_constant_s: motor_time_constant_s must be a finite number >= 0"),
    (lambda s: s.replace("arm_m = 0.232", "arm = 0.232"),
     r"\[table1\] has unknown key\(s\) \['arm'\]"),
    (lambda s: s.replace("spring_n_m = 500.0\n", ""), r"\[ground\] spring_n_m is missing"),
    (lambda s: s.replace("inertia_kg_m2 = [0.00628, 0.00628, 0.00628]", "inertia_kg_m2 = 1"),
     r"\[table1\] inertia_kg_m2 must be a list of 3 numbers, got 1"),
    (lambda s: s.replace("0.00628, 0.00628]", "0.00628, 'x']"),
     r"\[table1\] inertia_kg_m2\[2\] must be a number, got 'x'"),
    (lambda s: s.replace("arm_m = 0.232", "arm_m = true"), r"\[table1\] arm_m must be a number"),
    (lambda s: s.replace("[motor]", "[motors]"), r"unknown table\(s\) \['motors'\]"),
    (lambda s: s + "\n[conventions]\ngyroscopic_sign = 2.0\n",
     r"\[conventions\] gyroscopic_sign: gyroscopic_sign must be \+1 or -1, got 2.0"),
    (lambda s: s.replace("mass_kg = 0.53", "mass_kg = = 0.53"), "not valid TOML"),
])
def test_a_bad_params_file_names_the_file_and_key(tmp_path, edit, message):
    path = _write_params(tmp_path, edit)
    with pytest.raises(AircraftError, match=message) as info:
        load_params(path)
    assert str(info.value).startswith(f"{path}: ")


def test_a_params_file_is_read_into_the_vehicle(tmp_path):
    assert load_params(_write_params(tmp_path, lambda s: s)) == load_params()
    flipped = load_params(_write_params(
        tmp_path, lambda s: s + "\n[conventions]\ngyroscopic_sign = -1\n"))
    assert flipped == load_params().with_overrides({"gyroscopic_sign": -1.0})
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "none.toml")):
        load_params(tmp_path / "none.toml")


def test_the_vehicle_package_imports_neither_process(tmp_path):
    pytest.importorskip("importlinter")
    _copy_tree(tmp_path)
    target = tmp_path / "fosmc_aircraft" / "params.py"
    target.write_text(target.read_text() + "\nimport sitl.plant  # noqa\n")
    proc = lint_imports(tmp_path)
    broken = [line for line in proc.stdout.splitlines() if line.endswith("BROKEN")]
    assert any(line.startswith("The vehicle, stated once") for line in broken), proc.stdout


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
    # the believed mixer, asked for m g, commands the simulator's hover on every motor
    cmd = Mixer(QuadModel.default())([p.hover_thrust_n, 0.0, 0.0, 0.0]).motor_cmd
    assert cmd.tolist() == pytest.approx([p.hover_command] * 4, rel=1e-12)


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
