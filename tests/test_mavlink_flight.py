"""Two processes over real UDP on 127.0.0.1: the bridge and the offboard controller."""

import json
import struct
import time

import numpy as np
import pytest
from mavlink_helpers import GroundStation, Processes, read_bridge_csv, wait_until_flying
from patience import patience_s
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.experiment.flight import fly_in_process, fly_mission
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import prepare_mission
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name", ["paper-example-1", "paper-example-2"])
def test_lockstep_over_udp_equals_the_in_process_runner(name, tmp_path):
    mission = prepare_mission(name)
    over_udp = fly_mission(mission, tmp_path / "udp", figures=False)
    local = fly_in_process(mission)
    assert len(over_udp.flight.t_s) == len(local.t_s) == 10000
    diff = np.max(np.abs(over_udp.flight.position_m - local.position_m))
    assert diff <= 1e-9
    np.testing.assert_array_equal(over_udp.flight.fault_true, local.fault_true)
    assert over_udp.passed, over_udp.failures


def test_two_lockstep_runs_give_identical_logs(tmp_path):
    mission = prepare_mission("paper-example-2", duration_s=12.0)
    a = fly_mission(mission, tmp_path / "a", figures=False)
    b = fly_mission(mission, tmp_path / "b", figures=False)
    for name in ("bridge.csv", "controller.csv", "timeseries.csv"):
        assert (a.out_dir / name).read_bytes() == (b.out_dir / name).read_bytes(), name


def test_the_merged_timeseries_holds_each_logs_own_numbers(tmp_path):
    """timeseries.csv of a MAVLink flight takes each column from the log that owns it, bit
    for bit: read here with the csv module and float(), not the package's reader."""
    r = fly_mission(prepare_mission("paper-example-2", duration_s=2.0), tmp_path, figures=False)
    assert r.flight.meta["controller_process"]["spin_wait_s"] == 0.002  # lockstep polls

    def columns(name: str) -> dict[str, np.ndarray]:
        rows = read_bridge_csv(tmp_path / name)  # csv.DictReader
        return {k: np.array([float(row[k]) for row in rows]) for k in rows[0]
                if k not in ("active_faults", "event")}

    series, ctl, bridge = (columns(n) for n in ("timeseries.csv", "controller.csv",
                                                "bridge.csv"))
    assert len(series["t_s"]) == len(ctl["t_s"]) == len(bridge["t_s"]) == 500
    for k, v in series.items():
        owner = bridge if k.startswith(("motor_cmd_applied", "fault_true", "dist_true",
                                        "fault_clipped")) else ctl
        np.testing.assert_array_equal(v.view(np.int64), owner[k].view(np.int64), err_msg=k)
    np.testing.assert_array_equal(r.flight.position_m[:, 2], series["position_m[2]"])
    formatted = FlightResult(data={k: np.array(v) for k, v in r.flight.data.items()},
                             meta={}, active_faults=r.flight.active_faults)
    formatted.write_csv(tmp_path / "formatted.csv")
    assert (tmp_path / "formatted.csv").read_bytes() == (tmp_path / "timeseries.csv").read_bytes()


def test_a_realtime_flight_does_not_poll(tmp_path):
    """In real time a state comes every 4 ms of the wall clock: the controller blocks in
    select instead of polling for 2 ms of each tick (half a core)."""
    mission = prepare_mission("paper-example-2").with_changes(
        {"duration_s": 1.0, "sim.mode": "realtime"})
    r = fly_mission(mission, tmp_path, figures=False)
    ctl = r.flight.meta["controller_process"]
    assert ctl["spin_wait_s"] == 0.0
    assert ctl["ticks"] == 250 and ctl["exit"] == "flight complete"
    assert r.flight.meta["wall_time_s"] >= 1.0  # it flew on the wall clock


def test_tlog_replays_the_whole_flight(tmp_path):
    r = fly_mission(prepare_mission("paper-example-2", duration_s=4.0), tmp_path, figures=False)
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    counts: dict[str, int] = {}
    last_t = -1.0
    first_fault_cmd = None
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        counts[kind] = counts.get(kind, 0) + 1
        assert m._timestamp >= last_t
        last_t = m._timestamp
        if kind == "HIL_ACTUATOR_CONTROLS" and first_fault_cmd is None:
            first_fault_cmd = m.controls[:4]
    ticks = len(r.flight.t_s)
    assert ticks == 1000
    assert counts["HIL_ACTUATOR_CONTROLS"] == ticks
    assert counts["HIL_STATE_QUATERNION"] == ticks
    assert counts["ODOMETRY"] == ticks  # the state datagram, one per tick
    assert counts["HIL_GPS"] == pytest.approx(40, abs=1)  # 10 Hz for 4 s
    # the tlog's controls are the commands the controller logged
    assert first_fault_cmd == pytest.approx(r.flight.motor_cmd[0].tolist(), abs=1e-7)


# -- real time -------------------------------------------------------------------
HOVER_CONTROLLER = {"controller": {"kind": "fosmc", "preset": "tuned"},
                    "trajectory": {"kind": "hover", "position_m": [0, 0, 2]},
                    "control_hz": 250}


def test_realtime_hover_holds_and_failsafe_fires_when_the_controller_dies(tmp_path):
    sim = {"mode": "realtime", "duration_s": 26.0, "command_timeout_s": 0.5,
           "initial": {"position_ned_m": [0, 0, -2]}}
    procs = Processes(tmp_path, sim, HOVER_CONTROLLER)
    gcs = GroundStation(procs.gcs_target, procs.gcs_port)
    try:
        gcs.wait_for("HEARTBEAT", 10.0)
        gcs.pump(21.0)
        beats_before = len(gcs.seen.get("HEARTBEAT", []))
        procs.controller.kill()
        killed_at = time.monotonic()
        text = gcs.wait_for("STATUSTEXT", 3.0, lambda m: "failsafe" in str(m.text))
        assert text is not None
        gcs.pump(2.0)
        assert len(gcs.seen["HEARTBEAT"]) >= beats_before + 2  # telemetry goes on
        assert procs.bridge.wait(patience_s(15)) == 0
    finally:
        procs.close()
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    t = np.array([float(r["t_s"]) for r in rows])
    down = np.array([float(r["position_ned_m[2]"]) for r in rows])
    north = np.array([float(r["position_ned_m[0]"]) for r in rows])
    failsafe = np.array([float(r["failsafe"]) for r in rows])
    armed = np.array([float(r["armed"]) for r in rows])
    start = np.argmax(armed > 0)
    hover = (t >= t[start] + 1.0) & (t <= t[start] + 21.0) & (failsafe == 0)
    assert np.sum(hover) > 4000  # 20 s of hover at 250 Hz
    assert np.max(np.abs(down[hover] + 2.0)) <= 0.02
    assert np.max(np.abs(north[hover])) <= 0.02
    # the failsafe fired, logged with its reason, within the timeout (+ a tick)
    event = [r["event"] for r in rows if "failsafe" in r["event"]]
    assert event and "no actuator command" in event[0]
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["bridge"]["failsafes"] == 1
    fired = next(e for e in summary["events"] if "failsafe:" in e)
    silent = float(fired.split("for ")[1].split(" s")[0])
    assert 0.5 <= silent <= 0.5 + 0.1
    del killed_at


def test_ground_station_sees_the_vehicle_and_injects_failures(tmp_path):
    sim = {"mode": "realtime", "speed_factor": 1.0, "duration_s": 14.0,
           "initial": {"position_ned_m": [0, 0, -2]}}
    procs = Processes(tmp_path, sim, HOVER_CONTROLLER)
    gcs = GroundStation(procs.gcs_target, procs.gcs_port)
    mav = gcs.ep.mav
    try:
        hb = gcs.wait_for("HEARTBEAT", 10.0)
        assert hb.type == mavlink2.MAV_TYPE_QUADROTOR and hb.get_srcComponent() == 1
        gcs.send(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                      0, 0, 0))
        gcs.wait_for("ATTITUDE", 5.0)
        gp = gcs.wait_for("GLOBAL_POSITION_INT", 5.0)
        assert abs(gp.lat * 1e-7 - 47.397742) < 1e-4 and gp.relative_alt > 1500
        gcs.pump(3.0)  # settle in hover
        # 1. INJECT_FAILURE is refused while SYS_FAILURE_EN = 0
        gcs.send(mav.command_long_encode(1, 1, 420, 0, 101, 5, 1, 0, 0, 0, 0))
        ack = gcs.wait_for("COMMAND_ACK", 3.0, lambda m: m.command == 420)
        assert ack.result == mavlink2.MAV_RESULT_DENIED
        gcs.send(mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", 1.0,
                                      mavlink2.MAV_PARAM_TYPE_REAL32))
        pv = gcs.wait_for("PARAM_VALUE", 3.0, lambda m: m.param_id.startswith("SYS_FAILURE"))
        assert pv.param_type == mavlink2.MAV_PARAM_TYPE_INT32  # PX4's bytewise encoding
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 1
        # 2. SLOW on motor 1 -> loss of effectiveness rho = FLT_INJ_RHO (0.5)
        gcs.send(mav.command_long_encode(1, 1, 420, 0, 101, 5, 1, 0, 0, 0, 0))
        ack = gcs.wait_for("COMMAND_ACK", 3.0, lambda m: m.command == 420)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        gcs.pump(2.0)
        # 3. PARAM_SET injects a loss on motor 3 as well
        gcs.send(mav.param_set_encode(1, 1, b"FLT_M3_RHO", 0.6, mavlink2.MAV_PARAM_TYPE_REAL32))
        pv = gcs.wait_for("PARAM_VALUE", 3.0, lambda m: m.param_id.startswith("FLT_M3_RHO"))
        assert pv.param_value == pytest.approx(0.6)
        out = gcs.wait_for("ACTUATOR_OUTPUT_STATUS", 3.0)
        assert out.active == 0b1111
        gcs.pump(1.0)
        assert procs.bridge.wait(patience_s(20)) == 0
    finally:
        procs.close()
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    t = np.array([float(r["t_s"]) for r in rows])
    cmd_in = np.array([[float(r[f"motor_cmd_in[{i}]"]) for i in range(4)] for r in rows])
    applied = np.array([[float(r[f"motor_cmd_applied[{i}]"]) for i in range(4)] for r in rows])
    faults = [r["active_faults"] for r in rows]
    late = [i for i, f in enumerate(faults) if "motor1" in f and "motor3" in f]
    assert late, "both injected faults reached the bridge's fault injector"
    k = late[-1]
    assert applied[k, 0] == pytest.approx(np.sqrt(0.5) * cmd_in[k, 0], rel=1e-6)
    assert applied[k, 2] == pytest.approx(np.sqrt(0.6) * cmd_in[k, 2], rel=1e-6)
    # the controller answered the thrust loss: motors 1 and 3 now get more than the others
    assert cmd_in[k, 0] > cmd_in[k, 1] and cmd_in[k, 2] > cmd_in[k, 3]
    # and the ground station saw the outputs after the faults in ACTUATOR_OUTPUT_STATUS
    last = gcs.seen["ACTUATOR_OUTPUT_STATUS"][-1][1]
    row = int(np.argmin(np.abs(t - last.time_usec * 1e-6)))
    assert last.actuator[0] == pytest.approx(applied[row, 0], abs=1e-6)
    assert last.actuator[0] == pytest.approx(np.sqrt(0.5) * cmd_in[row, 0], abs=1e-6)
    assert last.actuator[1] == pytest.approx(cmd_in[row, 1], abs=1e-6)
    # the vehicle's motion shows the fault: a dip in altitude after the injection
    onset = next(i for i, f in enumerate(faults) if "motor1" in f)
    down = np.array([float(r["position_ned_m[2]"]) for r in rows])
    assert np.max(down[onset:onset + 500]) > down[onset - 1] + 1e-3


def test_bad_datagrams_are_dropped_counted_and_never_reach_the_plant(tmp_path):
    """A lockstep flight bombarded with junk flies exactly as the clean in-process one."""
    import random

    # the bombardment starts once the flight has (the controller's log has its first
    # block on disk) and lasts until the bridge exits: about a second at 35x real time
    mission = prepare_mission("paper-example-2", duration_s=40.0)
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    sim.pop("sim_bind"), sim.pop("gcs_bind"), sim.pop("gcs_target")
    procs = Processes(tmp_path, sim, mission.controller_config())
    rogue = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)  # the right ids
    stranger = MavlinkEndpoint(("127.0.0.1", 0), system_id=42, component_id=1)
    rng = random.Random(3)
    sent = {"random": 0, "truncated": 0, "nan": 0, "range": 0, "stranger": 0, "unknown": 0,
            "wrong_target": 0}
    sim_addr, gcs_addr = ("127.0.0.1", procs.sim_port), ("127.0.0.1", procs.gcs_port)
    good = rogue.pack(rogue.mav.hil_actuator_controls_encode(0, [0.5] * 16, 128, 1))
    try:
        wait_until_flying(tmp_path / "controller.csv")
        while procs.bridge.poll() is None:
            rogue.sock.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280))),
                              sim_addr)
            rogue.sock.sendto(good[: rng.randint(1, len(good) - 1)], sim_addr)
            rogue.send([rogue.mav.hil_actuator_controls_encode(
                0, [float("nan")] + [0.5] * 15, 128, 1)], sim_addr)
            rogue.send([rogue.mav.hil_actuator_controls_encode(0, [1.5] * 16, 128, 1)], sim_addr)
            stranger.send([stranger.mav.hil_actuator_controls_encode(0, [1.0] * 16, 128, 1)],
                          sim_addr)
            rogue.send([rogue.mav.system_time_encode(0, 0)], sim_addr)
            stranger.send([stranger.mav.command_long_encode(7, 1, 420, 0, 101, 1, 1, 0, 0, 0,
                                                            0)], gcs_addr)
            for k in sent:
                sent[k] += 1
            time.sleep(0.002)
        assert procs.bridge.wait(patience_s(30)) == 0
        assert procs.controller.wait(patience_s(30)) == 0
    finally:
        procs.close()
    summary = json.loads((tmp_path / "bridge.json").read_text())
    b, link = summary["bridge"], summary["sim_link"]
    # the last batches may arrive after the bridge stopped reading: so >= 75 % of what was
    # sent must be counted (in practice about 90 %)
    assert sent["random"] > 100
    assert b["rejected_controls"] >= 0.75 * (sent["nan"] + sent["range"])
    assert b["wrong_system"] >= 0.75 * (sent["stranger"] * 2)  # HIL from 42, COMMAND to 7
    assert b["unknown_messages"] >= 0.75 * sent["unknown"]
    assert link["bad_data"] >= 0.75 * sent["truncated"]
    assert summary["plant_clamped_commands"] == 0
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    pos = np.array([[float(r[f"position_ned_m[{i}]"]) for i in range(3)] for r in rows])
    clean = fly_in_process(mission)
    assert len(pos) == len(clean.t_s) == 10000
    paper = pos * np.array([1, -1, -1])
    # float64 log against the float32 truth the in-process flight keeps: float32 rounding
    np.testing.assert_allclose(paper, clean.position_m, rtol=1e-7, atol=1e-9)
