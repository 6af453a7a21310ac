"""Mission files: every shipped mission meets its own [expect]; bad files fail early."""

import subprocess
import sys

import pytest
from patience import patience_s

from fosmc_link.experiment.spec import (
    MissionError,
    load_mission,
    mission_from_dict,
    shipped_missions,
)

MISSIONS = sorted(shipped_missions())


def test_the_shipped_missions_are_there():
    assert {"paper-example-1", "paper-example-2", "hover-motor-loss", "bias-drift",
            "wind-turbulence", "comparison", "wind-hover", "wind-helix"} <= set(MISSIONS)


@pytest.mark.slow
@pytest.mark.parametrize("name", MISSIONS)
def test_every_shipped_mission_meets_its_expectations(name, fly):
    mission = load_mission(name)
    assert mission.expect, f"{name} has no [expect] block"
    result = fly(name)  # two processes over UDP
    assert result.passed, result.failures
    assert result.summary["transport"] == "mavlink-udp"


@pytest.mark.slow
def test_an_impossible_expectation_fails_the_mission(fly, tmp_path):
    result = fly("paper-example-1", duration_s=8.0,
                 expect={"metrics_from_s": 5.0, "rms_position_error_m": 1e-9})
    assert not result.passed
    assert "RMS position error" in result.failures[0] and "> expected 1e-09 m" in \
        result.failures[0]
    # and through the CLI: non-zero exit with a one-line reason
    path = tmp_path / "impossible.toml"
    path.write_text('name = "impossible"\nduration_s = 3.0\n[initial]\n'
                    'position_ned_m = [0.0, 0.0, -2.0]\n[trajectory]\nkind = "hover"\n'
                    'position_m = [0.0, 0.0, 2.0]\n[expect]\nmetrics_from_s = 0.0\n'
                    'max_position_error_m = 0.0\n')
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "run", str(path), "--out",
                           str(tmp_path / "run"), "--no-figures", "--quiet"],
                          capture_output=True, text=True, timeout=patience_s(120))
    assert proc.returncode == 1
    assert proc.stdout.strip().splitlines()[-1].startswith("FAILED: max position error")


BASE = {"name": "m", "duration_s": 5.0, "trajectory": {"kind": "hover"}}


@pytest.mark.parametrize("change, message", [
    ({"durration_s": 3.0}, "key 'durration_s' is unknown"),
    ({"duration_s": -1.0}, "key 'duration_s' must be > 0"),
    ({"duration_s": "long"}, "key 'duration_s' must be a finite number"),
    ({"faults": [{"target": "motor5", "kind": "off", "start_s": 1.0}]},
     "faults\\[0\\].*target"),
    ({"faults": [{"target": "motor1", "kind": "melt", "start_s": 1.0}]}, "faults\\[0\\].*kind"),
    ({"sim": {"physics_hz": 1000, "control_hz": 300}}, "multiple of control_hz"),
    ({"sim": {"mode": "fast"}}, "key 'sim.mode' must be one of"),
    ({"faults": [{"target": "U1", "kind": "loss_of_effectiveness", "start_s": 1.0,
                  "rho": 1.5}]}, "key 'faults\\[0\\].rho' must be in \\[0, 1\\]"),
    ({"faults": [{"target": "U1", "kind": "off", "start_s": 1.0, "rh0": 1}]},
     "key 'faults\\[0\\].rh0' is unknown"),
    ({"controller": {"kind": "pid", "position": {"kp": 1.0}}},
     "unknown key\\(s\\) \\['position'\\]"),
    ({"controller": {"kind": "lqr"}}, "controller.kind must be one of"),
    ({"controller": {"kind": "fosmc", "preset": "best"}}, "controller.preset must be one of"),
    ({"controller": {"kind": "fosmc", "gains": {"lamda": 1}}}, "unknown gain 'lamda'"),
    ({"controller": {"kind": "fosmc", "gains": {"fractional_method": "fast"}}},
     "controller.gains.fractional_method must be one of"),
    ({"trajectory": {"kind": "spiral"}}, "trajectory"),
    ({"vehicle": {"mass_kg": 0}}, "mass_kg must be a finite number > 0"),
    ({"disturbance": {"kind": "storm"}}, "disturbance.kind"),
    ({"expect": {"rms_error": 0.1}}, "expect.rms_error"),
    ({"initial": {"position_ned_m": [0.0, 0.0, 0.0]}}, "feet would start 0.050 m below the"),
    ({"vehicle": {"variant": "table1"}}, "key 'vehicle': variant must be one of"),
    ({"vehicle": {"variant": "paper", "rotor_drag_xy_n_s2_m": 1e-4}},
     "variant 'paper' is Table 1 alone and takes no \\['rotor_drag_xy_n_s2_m'\\]"),
    ({"disturbance": {"kind": "turbulence", "model": "tustin"}}, "disturbance.model"),
    ({"disturbance": {"kind": "turbulence", "model": "dryden", "severity": 3}},
     "key 'disturbance.severity' is unknown; a 'dryden' turbulence takes"),
    ({"disturbance": {"kind": "turbulence", "model": "jsbsim-dryden", "altitude_m": 3}},
     "key 'disturbance.altitude_m' is unknown"),
    ({"disturbance": {"kind": "turbulence", "altitude_m": 400.0}},
     "key 'disturbance.altitude_m' must be <= 304.8 m"),
    ({"disturbance": {"kind": "turbulence", "model": "jsbsim-tustin", "severity": 8}},
     "key 'disturbance.severity' must be <= 7"),
    ({"disturbance": {"kind": "wind", "severity": 8}}, "key 'disturbance.severity' is unknown"),
])
def test_bad_mission_names_the_file_and_key(change, message):
    with pytest.raises(MissionError, match=message) as info:
        mission_from_dict({**BASE, **change}, "missions/bad.toml")
    assert "missions/bad.toml" in str(info.value)


def test_bad_file_fails_before_any_process_starts(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\nduration_s = 5.0\n[trajectory]\nkind = "hover"\n'
                    '[[faults]]\ntarget = "U9"\nkind = "off"\nstart_s = 1.0\n')
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "run", str(path), "--out",
                           str(tmp_path / "run")], capture_output=True, text=True,
                          timeout=patience_s(60))
    assert proc.returncode == 2
    assert str(path) in proc.stderr and "target" in proc.stderr
    assert not (tmp_path / "run").exists()  # nothing was flown


def test_checking_a_mission_builds_nothing_and_parses_the_vehicle_once(monkeypatch):
    """The parent's one check builds no controller, no SimConfig and no vehicle; it asks
    for the vehicle twice (the simulated vehicle, the controller's belief), and the shipped
    params.toml behind both is parsed once."""
    import fosmc_aircraft

    from fosmc_link.control.fosmc.controller import FosmcController
    from fosmc_link.control.pd import PdController
    from fosmc_link.control.pid import PidController
    from sitl.config import SimConfig

    def built(*args, **kwargs):
        raise AssertionError("a mission check built a controller or a simulator")

    for cls in (FosmcController, PidController, PdController):
        monkeypatch.setattr(cls, "__init__", built)
    monkeypatch.setattr(SimConfig, "from_dict", built)
    monkeypatch.setattr(SimConfig, "build_vehicle", built)
    asks, parses = [], []
    load_vehicle, parse_params = fosmc_aircraft.load_vehicle, fosmc_aircraft.parse_params
    monkeypatch.setattr(fosmc_aircraft, "load_vehicle", lambda *a: asks.append(a) or
                        load_vehicle(*a))
    monkeypatch.setattr(fosmc_aircraft, "parse_params", lambda *a: parses.append(a) or
                        parse_params(*a))
    for name in MISSIONS:
        for controller in ({"kind": "fosmc", "preset": "tuned"}, {"kind": "smc"},
                           {"kind": "pid"}, {"kind": "pd"}):
            asks.clear()
            parses.clear()
            fosmc_aircraft._shipped.cache_clear()
            data = {**mission_from_dict_source(name), "controller": controller}
            mission = mission_from_dict(data, name)
            assert mission.controller.kind == controller["kind"]
            assert len(asks) == 2
            assert len(parses) == 1


def mission_from_dict_source(name):
    import tomllib

    return tomllib.loads(shipped_missions()[name].read_text())


def test_missing_file_lists_the_shipped_missions(tmp_path):
    with pytest.raises(MissionError, match="paper-example-2"):
        load_mission(tmp_path / "nope.toml")


def test_a_helix_flown_past_its_duration_gets_a_note():
    """Past its D the paper's helix turns ever faster; a mission that flies on is told so,
    with the reference's acceleration at its end, and still loads."""
    from fosmc_link.experiment.spec import mission_notes, prepare_mission

    assert mission_notes(prepare_mission("paper-example-2")) == []  # 40 s: the paper's
    long = prepare_mission("paper-example-2", duration_s=600.0)
    (note,) = mission_notes(long)
    assert "600 s" in note and "turns ever faster" in note
    assert "4.8 m/s^2" in note  # r (pi (2 - 2t/D) / D)^2 at t = 600 s, D = 40 s: 4.84
    matched = prepare_mission("paper-example-2", duration_s=600.0,
                              trajectory={"kind": "paper_helix", "duration_s": 600.0})
    assert mission_notes(matched) == []
    assert mission_notes(prepare_mission("hover-motor-loss", duration_s=600.0)) == []


@pytest.mark.parametrize("change, key", [
    ({"trajectory": {"kind": "hover", "position_m": [0.0, 0.0, "2"]}}, "trajectory.position_m"),
    ({"initial": {"position_ned_m": [0.0, 0.0, "-2"]}}, "initial.position_ned_m"),
    ({"disturbance": {"kind": "wind", "wind_ned_m_s": ["1", 0.0, 0.0]}},
     "disturbance.wind_ned_m_s"),
    ({"disturbance": {"kind": "constant", "force_ned_n": [0.1, "0", 0]}},
     "disturbance.force_ned_n"),
    ({"vehicle": {"inertia_kg_m2": [0.01, "0.01", 0.02]}}, "vehicle.inertia_kg_m2"),
    ({"controller": {"gains": {"estimate_limit": ["1", 2.0]}}},
     "controller.gains.estimate_limit"),
    ({"controller": {"model": {"inertia_kg_m2": [0.01, 0.01, True]}}},
     "controller.model.inertia_kg_m2"),
    ({"trajectory": {"kind": "waypoints", "points_m": [[0, 0, 2], [1, "0", 2]]}},
     "trajectory.points_m"),
])
def test_every_vector_field_refuses_strings(change, key):
    """One rule for every vector of a mission: a list of finite numbers, no strings or
    booleans (a string used to pass in a trajectory and fail in [initial])."""
    with pytest.raises(MissionError, match=f"key '{key}' must be a list of") as info:
        mission_from_dict({**BASE, **change}, "missions/bad.toml")
    assert "missions/bad.toml" in str(info.value)


def test_with_changes_by_dotted_path():
    m = load_mission("paper-example-2")
    changed = m.with_changes({"faults[0].rho": 0.3, "vehicle.mass_kg": 0.6,
                              "controller": {"kind": "pid"}, "sim.link.delay_s": 0.01,
                              "trajectory.duration_s": 30.0})
    assert changed.faults[0].rho == 0.3 and m.faults[0].rho == 0.7  # a new mission
    assert changed.aircraft.mass_kg == 0.6
    assert changed.vehicle == {"variant": "paper", "mass_kg": 0.6} and not changed.aircraft.has_aero
    assert changed.label() == ("pid", "default") and changed.controller.position is None
    assert changed.sim.link.delay_s == 0.01
    assert changed.trajectory.params == {"duration_s": 30.0}
    assert changed.sim_config(sim_port=0, gcs_port=0, gcs_target=None)["faults"][0]["rho"] \
        == 0.3
    # a gain's own dotted key stays whole
    tuned = m.with_changes({"controller.gains.phi.lam": 4.0})
    assert tuned.controller.gains == {"phi.lam": 4.0}
    assert tuned.settings.gains.phi.lam == 4.0 and tuned.settings.gains.theta.lam == 5.0
    # the same errors as a bad file, naming the path
    with pytest.raises(MissionError, match="key 'faults\\[0\\].rho' must be in"):
        m.with_changes({"faults[0].rho": 1.5})
    with pytest.raises(MissionError, match="'faults' has 1 entry, no \\[3\\]"):
        m.with_changes({"faults[3].rho": 0.5})
    with pytest.raises(MissionError, match="key 'sim.physic_hz' is unknown"):
        m.with_changes({"sim.physic_hz": 500})
    with pytest.raises(MissionError, match="key 'wrold.terrain_below_home_m' is unknown"):
        m.with_changes({"wrold.terrain_below_home_m": 5.0})
    with pytest.raises(MissionError, match="no 'expect' to index|'expect' has 0 entries"):
        m.with_changes({"expect[0]": 1.0})


@pytest.mark.parametrize("name", MISSIONS)
def test_to_dict_round_trips_with_defaults_filled(name):
    import json

    m = load_mission(name)
    d = json.loads(json.dumps(m.to_dict()))
    assert mission_from_dict(d, m.source) == m
    assert d["sim"]["physics_hz"] == 1000 and d["sim"]["link"]["loss_pct"] == 0.0
    assert d["controller"]["preset"] == "tuned" and "home_latitude_deg" in d["world"]
    assert set(d["faults"][0]) == {"target", "kind", "start_s", "end_s", "rho", "bias",
                                   "rate", "stuck_value"} if d["faults"] else True


def test_the_processes_get_the_resolved_spec():
    """sim.json and controller.json hold the checked spec, every default written out: the
    bridge's SimConfig is the one the spec describes."""
    from sitl.config import SimConfig
    from sitl.turbulence import TurbulenceSettings

    m = load_mission("wind-turbulence")
    sim = SimConfig.from_dict(m.sim_config(sim_port=0, gcs_port=0, gcs_target=None))
    assert sim.turbulence == TurbulenceSettings("dryden", 3.0, 3, 2.0)  # altitude: the start's
    assert sim.wind_ned_m_s == (2.1, 2.1, 0.0)
    assert sim.initial.position_ned_m == (0.0, 0.0, -2.0) and not sim.initial.on_ground
    ground = mission_from_dict(BASE, "m.toml")  # the origin, nothing said: on the ground
    assert ground.sim_config(sim_port=0, gcs_port=0, gcs_target=None)["initial"][
        "on_ground"] is True
    cfg = m.controller_config()
    assert cfg["controller"] == {"kind": "fosmc", "preset": "tuned", "gains": {},
                                 "position": {}, "model": {}}
    assert cfg["control_hz"] == 250 and cfg["peer_timeout_s"] == 10.0


def test_cli_version_and_missions(capsys):
    from importlib.metadata import version

    from fosmc_link.cli import main

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"fosmc-link {version('fosmc-link')}"
    assert main(["missions"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == MISSIONS
    by_name = {line.split()[0]: line.split(None, 1)[1] for line in lines}
    assert by_name["hover-motor-loss"] == ("Hover at 2 m; the front motor loses 50 % of its "
                                           "effectiveness at t = 10 s.")
