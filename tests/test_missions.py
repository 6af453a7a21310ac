"""Mission files: every shipped mission meets its own [expect]; bad files fail early."""

import subprocess
import sys

import pytest

from fosmc_link.experiment.spec import (
    MissionError,
    load_mission,
    mission_from_dict,
    shipped_missions,
)

MISSIONS = sorted(shipped_missions())


def test_the_shipped_missions_are_there():
    assert {"paper-example-1", "paper-example-2", "hover-motor-loss", "bias-drift",
            "wind-turbulence", "comparison"} <= set(MISSIONS)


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
                          capture_output=True, text=True, timeout=120)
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
    ({"sim": {"mode": "fast"}}, "key 'mode' must be one of"),
    ({"controller": {"kind": "fosmc", "preset": "best"}}, "controller.preset must be one of"),
    ({"controller": {"kind": "fosmc", "gains": {"lamda": 1}}}, "unknown gain 'lamda'"),
    ({"controller": {"kind": "fosmc", "gains": {"fractional_method": "fast"}}},
     "controller.gains.fractional_method must be one of"),
    ({"trajectory": {"kind": "spiral"}}, "trajectory"),
    ({"vehicle": {"mass_kg": 0}}, "mass_kg must be a finite number > 0"),
    ({"disturbance": {"kind": "storm"}}, "disturbance.kind"),
    ({"expect": {"rms_error": 0.1}}, "expect.rms_error"),
    ({"initial": {"position_ned_m": [0.0, 0.0, 0.0]}}, "feet would start 0.050 m below the"),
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
                           str(tmp_path / "run")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert str(path) in proc.stderr and "target" in proc.stderr
    assert not (tmp_path / "run").exists()  # nothing was flown


def test_checking_a_mission_fits_no_kernel(monkeypatch):
    """The check builds the controller with full-memory operators: no SOE kernel at all, and
    so no scipy import, in the process that only checks (issue 7); flying it needs one."""
    from fosmc_link.control.fosmc import fractional, soe_fit
    from fosmc_link.control.registry import build_controller

    def no_kernel(*args):
        raise AssertionError("a mission check asked for an SOE kernel")

    monkeypatch.setattr(fractional, "soe_kernel", no_kernel)
    monkeypatch.setattr(soe_fit, "_fit_soe_kernel", no_kernel)
    mission = load_mission("paper-example-2")
    assert mission.controller["preset"] == "tuned"
    with pytest.raises(AssertionError, match="asked for an SOE kernel"):
        build_controller(mission.controller, mission.control_hz)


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
