"""Closed-loop tracking on the JSBSim plant (physics 1 kHz, control 250 Hz), in process.

These are the controller's tracking goals; each flight takes a few seconds.
"""

import numpy as np
import pytest

from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.spec import prepare_mission

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def example1():
    return fly_in_process(prepare_mission("paper-example-1"))


@pytest.fixture(scope="module")
def example2():
    return fly_in_process(prepare_mission("paper-example-2"))


def test_example1_helix_rms_below_1cm(example1):
    rms = example1.rms_position_error_m(5.0, 40.0)
    assert rms <= 0.01
    assert example1.position_error_m[0] == pytest.approx(1.0, abs=1e-6)  # the paper's start


def test_example2_faults_and_disturbances(example2):
    assert example2.rms_position_error_m(5.0) <= 0.02
    assert example2.max_position_error_m(10.0) <= 0.10
    # f_hat_1 reaches 10 % of the injected f_1 (= -0.3 U_1) within 3 s of the onset
    t = example2.t_s
    w = (t >= 10.0) & (t <= 13.0)
    f, f_hat = example2.fault_true[w, 0], example2.fault_hat[w, 0]
    assert np.all(f[t[w] > 10.01] < -1.5)  # the fault is real: about 30 % of the thrust
    assert np.any(np.abs(f_hat - f) <= 0.1 * np.abs(f))


@pytest.mark.parametrize("motor", [1, 2, 3, 4])
def test_hover_with_half_a_motor(motor):
    mission = prepare_mission("hover-motor-loss", faults=[
        {"target": f"motor{motor}", "kind": "loss_of_effectiveness", "start_s": 10.0,
         "rho": 0.5}])
    r = fly_in_process(mission)
    t = r.t_s
    dz = np.abs(r.position_m[:, 2] - r.ref_position_m[:, 2])
    after = t >= 10.0
    assert np.max(dz[after]) <= 0.10
    late = t >= 13.0
    assert np.max(dz[late]) <= 0.02
    # the lost thrust really reaches the plant: the motor's applied command drops
    k = np.argmax(t >= 10.5)
    assert r.motor_cmd_applied[k, motor - 1] == pytest.approx(
        np.sqrt(0.5) * r.motor_cmd[k, motor - 1], rel=1e-6)


def test_takes_off_from_the_ground_when_the_origin_is_on_it():
    from fosmc_link.experiment.spec import mission_from_dict

    r = fly_in_process(mission_from_dict({"name": "takeoff", "duration_s": 6.0, "trajectory": {
        "kind": "hover", "position_m": [0, 0, 2]}}))
    assert 0.04 < r.position_m[0, 2] < 0.05  # resting on its feet, CG 5 cm up
    assert abs(r.position_m[-1, 2] - 2.0) < 0.01 and np.max(np.abs(r.euler_rad[-1])) < 1e-3


def test_paper_preset_does_not_track_as_the_notes_say():
    """Shi et al.'s printed gains: lambda = 0.002 leaves s at s(0) (docs/controller.md)."""
    r = fly_in_process(prepare_mission("paper-example-1",
                                       controller={"kind": "fosmc", "preset": "paper"}))
    rms = r.rms_position_error_m(5.0)
    assert rms > 0.1  # measured 0.45 m: the error freezes at s(0)/(c+k)
    err = r.position_m - r.ref_position_m
    # x and z errors stay put instead of decaying (no proportional term in U_eq)
    assert abs(err[-1, 0]) > 0.1 and abs(err[-1, 0] - err[int(20 * 250), 0]) < 0.01


def test_fosmc_chatters_less_than_smc(example1, example2):
    smc1 = fly_in_process(prepare_mission("paper-example-1", controller={"kind": "smc"}))
    smc2 = fly_in_process(prepare_mission("paper-example-2", controller={"kind": "smc"}))
    for fo, sm in ((example1, smc1), (example2, smc2)):
        c_fo, c_sm = fo.chattering_index(5.0), sm.chattering_index(5.0)
        for ch in ("U1", "U2", "U3", "U4"):
            assert c_fo[ch] < 0.01 * c_sm[ch], ch
    # under faults and disturbance FOSMC also tracks better
    assert example2.rms_position_error_m(5.0) < smc2.rms_position_error_m(5.0)
    # on Example 1 both are inside 1 mm; once recovered from the paper's 1 m initial error,
    # FOSMC's linear reaching term holds s near 0, where eta*sign(s) alone leaves a
    # chattering residual (measured 13 um against 0.65 mm RMS over [10, 40] s)
    assert example1.rms_position_error_m(5.0) < 1e-3 and smc1.rms_position_error_m(5.0) < 1e-3
    assert example1.rms_position_error_m(10.0) < 0.1 * smc1.rms_position_error_m(10.0)


def test_the_pd_baseline_tracks_hover_and_helix():
    """The PD attitude baseline (control/pd.py), flown from a mission's [controller]: a
    hover held to a micrometre, the paper's helix to a few millimetres (no disturbance)."""
    hover = fly_in_process(prepare_mission("hover-motor-loss", faults=[], duration_s=10.0,
                                           controller={"kind": "pd"}))
    assert hover.meta["controller"] == "pd"
    assert hover.max_position_error_m(3.0) < 1e-5  # measured 2.4e-7 m
    helix = fly_in_process(prepare_mission("paper-example-1", duration_s=20.0,
                                           controller={"kind": "pd"}))
    assert helix.rms_position_error_m(3.0) < 0.01  # measured 2.8 mm
    assert helix.max_position_error_m(3.0) < 0.03  # measured 11 mm


def test_compare_flies_the_pd_baseline(tmp_path):
    import json

    from fosmc_link.cli import main

    path = tmp_path / "short.toml"
    path.write_text('name = "short"\nduration_s = 3.0\n[initial]\n'
                    'position_ned_m = [0.0, 0.0, -2.0]\n[trajectory]\nkind = "hover"\n'
                    'position_m = [0.0, 0.0, 2.0]\n')
    code = main(["compare", str(path), "--controllers", "fosmc:tuned,pd", "--in-process",
                 "--no-figures", "--quiet", "--out", str(tmp_path / "cmp")])
    assert code == 0
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert [r["controller"] for r in rows] == ["fosmc:tuned", "pd"]
    assert all(r["max_position_error_m"] < 0.01 and r["flown_s"] > 2.9 for r in rows)
    summary = json.loads((tmp_path / "cmp" / "pd" / "summary.json").read_text())
    assert (summary["controller"], summary["preset"]) == ("pd", "default")
