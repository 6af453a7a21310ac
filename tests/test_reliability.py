"""Link impairments, dead peers, and process lifecycles, with real processes on 127.0.0.1."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mavlink_helpers import Processes, read_bridge_csv
from patience import patience_s

pytestmark = pytest.mark.slow

HOVER = {"controller": {"kind": "fosmc", "preset": "tuned"},
         "trajectory": {"kind": "hover", "position_m": [0, 0, 20]}, "control_hz": 250}
HOVER_SIM = {"mode": "realtime", "initial": {"position_ned_m": [0, 0, -20]}}


def columns(rows, name, n=None):
    if n is None:
        return np.array([float(r[name]) for r in rows])
    return np.array([[float(r[f"{name}[{i}]"]) for i in range(n)] for r in rows])


def test_hover_holds_through_10pct_loss_and_20ms_delay(tmp_path):
    """20 ms each way (40 ms round trip): the 'tuned' attitude loop (about 20 rad/s) loses
    the hover there, so this flies the 'tuned-soft' preset made for slow links."""
    sim = {**HOVER_SIM, "duration_s": 24.0,
           "link": {"loss_pct": 10.0, "delay_s": 0.020, "jitter_s": 0.002, "seed": 5}}
    soft = {**HOVER, "controller": {"kind": "fosmc", "preset": "tuned-soft"}}
    procs = Processes(tmp_path, sim, soft)
    try:
        assert procs.bridge.wait(patience_s(60)) == 0
    finally:
        procs.close()
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    t, pos, armed = columns(rows, "t_s"), columns(rows, "position_ned_m", 3), \
        columns(rows, "armed")
    start = t[np.argmax(armed > 0)]
    window = (t >= start + 2.0) & (t <= start + 22.0)
    assert np.sum(window) >= 4900
    err = np.linalg.norm(pos[window] - np.array([0, 0, -20.0]), axis=1)
    assert np.max(err) <= 0.10
    summary = json.loads((tmp_path / "bridge.json").read_text())
    imp = summary["link_impairment"]
    assert imp["dropped"] > 0.05 * (imp["dropped"] + imp["passed"])  # the loss was real
    assert summary["bridge"]["failsafes"] == 0


def test_a_cut_link_fires_the_failsafe_and_says_when_and_why(tmp_path):
    sim = {**HOVER_SIM, "duration_s": 6.0, "command_timeout_s": 0.5,
           "link": {"cut_after_s": 4.0}}
    procs = Processes(tmp_path, sim, HOVER, peer_timeout_s=30.0)
    try:
        assert procs.bridge.wait(patience_s(60)) == 0
    finally:
        procs.close()
    summary = json.loads((tmp_path / "bridge.json").read_text())
    fired = [e for e in summary["events"] if "failsafe:" in e]
    assert len(fired) == 1 and "no actuator command for" in fired[0]
    t_fired = float(fired[0].split("t=")[1].split("s")[0])
    assert abs(t_fired - 4.5) <= 0.05  # the cut at 4 s plus the 0.5 s timeout, +- a few ticks
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    fs = columns(rows, "failsafe")
    applied = columns(rows, "motor_cmd_applied", 4)
    assert np.all(applied[fs > 0] == 0.0)  # the failsafe's defined action: motors off


def test_controller_killed_and_restarted_reconnects_and_recovers(tmp_path):
    sim = {**HOVER_SIM, "duration_s": 16.0, "command_timeout_s": 0.3}
    procs = Processes(tmp_path, sim, HOVER)
    try:
        time.sleep(5.0)
        procs.controller.kill()
        procs.controller.wait(5)
        time.sleep(0.5)
        restarted = subprocess.Popen(
            [sys.executable, "-m", "fosmc_link.cli", "control", "--config",
             str(tmp_path / "ctl.json"), "--bridge", f"127.0.0.1:{procs.sim_port}",
             "--log", str(tmp_path / "controller2.csv"), "--peer-timeout", "3"],
            stderr=(tmp_path / "controller2.log").open("w"))
        assert procs.bridge.wait(patience_s(60)) == 0
        assert restarted.wait(patience_s(30)) == 0  # it saw 'flight complete'
    finally:
        procs.close()
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    t, pos, fs = columns(rows, "t_s"), columns(rows, "position_ned_m", 3), \
        columns(rows, "failsafe")
    assert np.any(fs > 0)  # the kill cut the motors
    drop = np.max(pos[:, 2]) + 20.0
    assert drop > 0.5  # it fell
    late = t >= t[-1] - 2.0
    assert np.max(np.abs(pos[late, 2] + 20.0)) <= 0.10  # and flies at 20 m again
    assert fs[-1] == 0


def test_when_the_bridge_dies_the_controller_says_so_and_exits_nonzero(tmp_path):
    sim = {**HOVER_SIM, "duration_s": 60.0}
    procs = Processes(tmp_path, sim, HOVER)
    try:
        time.sleep(4.0)
        procs.bridge.kill()
        code = procs.controller.wait(patience_s(30))
    finally:
        procs.close()
    assert code == 3
    log = (tmp_path / "controller.log").read_text()
    assert "has been silent for 3 s" in log
    lines = (tmp_path / "controller.csv").read_text().splitlines()
    assert len(lines) > 250  # seconds of flight were logged ...
    assert len(lines[-1].split(",")) == len(lines[0].split(","))  # ... to a complete last row


def children_of(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def start_run(tmp_path: Path, mission: str, duration_s: float = 400.0) -> subprocess.Popen:
    """`fosmc-link run` of a shipped mission made `duration_s` long: long enough that it is
    still flying when the test interrupts it, however fast lockstep runs."""
    text = (Path(__file__).parents[1] / "missions" / f"{mission}.toml").read_text()
    lines = [f"duration_s = {duration_s}" if line.startswith("duration_s") else line
             for line in text.splitlines()]
    path = tmp_path / f"{mission}.toml"
    path.write_text("\n".join(lines) + "\n")
    return subprocess.Popen([sys.executable, "-m", "fosmc_link.cli", "run", str(path), "--out",
                             str(tmp_path / "run"), "--no-figures", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_sigint_as_at_a_terminal)


def _sigint_as_at_a_terminal() -> None:
    """SIGINT back to its default in the child: a shell that starts this suite in the
    background without job control makes it ignored, and a Python started with SIGINT
    ignored keeps ignoring it (no KeyboardInterrupt), as a run started with `&` should."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for_children(proc: subprocess.Popen, n: int) -> list[int]:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        kids = children_of(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.1)
    raise AssertionError("the run did not start its two processes")


def test_ctrl_c_on_fosmc_link_run_leaves_no_orphans(tmp_path):
    run = start_run(tmp_path, "paper-example-2")
    kids = wait_for_children(run, 2)
    time.sleep(1.5)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=patience_s(30))
    assert run.returncode == 130
    assert "interrupted" in err
    time.sleep(0.5)
    assert not any(alive(k) for k in kids)


def test_a_child_that_dies_stops_the_run_and_its_sibling(tmp_path):
    run = start_run(tmp_path, "paper-example-2")
    kids = wait_for_children(run, 2)
    time.sleep(1.5)
    os.kill(kids[0], signal.SIGKILL)  # the bridge (started first)
    _, err = run.communicate(timeout=patience_s(30))
    assert run.returncode == 3
    assert "flight failed" in err
    time.sleep(0.5)
    assert not any(alive(k) for k in kids)


def test_a_controller_killed_mid_flight_leaves_a_partial_report(tmp_path):
    """kill -9 of the controller: the run writes summary.json and timeseries.csv from the
    logs up to then, marked partial with the reason, and exits non-zero."""
    run = start_run(tmp_path, "paper-example-2")
    kids = wait_for_children(run, 2)
    log = tmp_path / "run" / "controller.csv"
    for _ in range(600):  # until the controller has logged some ticks (bounded by count)
        if log.is_file() and log.stat().st_size > 20_000:
            break
        time.sleep(0.05)
    os.kill(kids[1], signal.SIGKILL)  # the controller (started second)
    _, err = run.communicate(timeout=patience_s(30))
    assert run.returncode == 3
    assert "flight failed: the controller exited with code -9" in err
    assert "a partial report of its logs is in" in err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["partial"] is True
    assert summary["partial_reason"] == "controller killed by SIGKILL"
    assert summary["passed"] is False
    assert summary["failures"][0] == "partial flight: controller killed by SIGKILL"
    rows = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()
    assert len(rows) > 10  # the header and the ticks both logs hold
    from fosmc_link.experiment.flight import rebuild_report

    written = (tmp_path / "run" / "summary.json").read_text()
    rebuild_report(tmp_path / "run", figures=False)  # from flight.json: partial again
    assert (tmp_path / "run" / "summary.json").read_text() == written
    time.sleep(0.5)
    assert not any(alive(k) for k in kids)


TUMBLE = {"name": "tumble", "duration_s": 4.0,
          "initial": {"position_ned_m": [0.0, 0.0, -20.0]},
          "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 20.0]},
          # 10 N m of roll: beyond what the motors can answer, so the roll rate passes the
          # link's 100 rad/s bound about 1.1 s in
          "disturbance": {"kind": "constant", "moment_frd_n_m": [10.0, 0.0, 0.0],
                          "start_s": 1.0},
          "sim": {"peer_timeout_s": 30.0}}


def test_a_tumbling_vehicle_ends_the_flight_with_a_report_not_a_timeout(tmp_path):
    """The link refuses states beyond its envelope. A vehicle that stays out (here, spun up
    by a disturbance no motor can answer) ends the flight within ENVELOPE_TIMEOUT_S, not
    the 30 s peer timeout, and the mission FAILS with its report written; in process the
    flight ends at the same state, with the same rows."""
    from fosmc_link.experiment.flight import fly_mission
    from fosmc_link.experiment.spec import mission_from_dict

    mission = mission_from_dict(TUMBLE, "tumble.toml")
    over_udp = fly_mission(mission, tmp_path / "udp", figures=False)
    in_process = fly_mission(mission, tmp_path / "inproc", transport="in-process",
                             figures=False)
    for r in (over_udp, in_process):
        assert not r.passed
        assert r.failures[0].startswith("vehicle lost: envelope at t = 1.0")
        assert "(body rate p = " in r.failures[0] and "beyond +-100 rad/s" in r.failures[0]
        summary = json.loads((r.out_dir / "summary.json").read_text())
        assert summary["passed"] is False
        assert summary["vehicle_lost"]["reason"] == "envelope"
        assert summary["vehicle_lost"]["t_s"] == r.flight.t_s[-1] + 0.004  # the first refused
    assert over_udp.failures[0].endswith("; every state since was refused (1 s))")
    assert over_udp.summary["vehicle_lost"]["t_s"] == in_process.summary["vehicle_lost"]["t_s"]
    t_udp, t_in = over_udp.flight.t_s, in_process.flight.t_s
    assert 1.0 < t_udp[-1] < 1.2 and np.array_equal(t_udp, t_in)
    assert np.array_equal(over_udp.flight.position_m, in_process.flight.position_m)


def test_a_bridge_started_by_hand_ends_when_its_controller_loses_the_vehicle(tmp_path):
    """The controller that gives the flight up tells the bridge (MAV_CMD_DO_FLIGHTTERMINATION):
    both processes exit 5 within seconds, not after the bridge's 30 s peer timeout, and the
    bridge's summary says why."""
    from fosmc_link.experiment.spec import mission_from_dict

    mission = mission_from_dict(TUMBLE, "tumble.toml")
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    procs = Processes(tmp_path, sim, mission.controller_config(), peer_timeout_s=30.0)
    try:
        assert procs.controller.wait(patience_s(30)) == 5
        assert procs.bridge.wait(patience_s(30)) == 5
    finally:
        procs.close()
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert any("flight terminated by the controller" in e for e in summary["events"])
    assert 1.0 < summary["t_end_s"] < 1.3


def test_the_bridge_answers_its_controllers_commands_as_a_ground_stations(tmp_path):
    """A command from the controller is targeted and answered as a ground station's: one the
    bridge does not know gets UNSUPPORTED and changes nothing; a flight termination
    addressed to every system (target 0) is ACCEPTED and ends the flight, exit 5."""
    from pymavlink.dialects.v20 import common as mavlink2

    from fosmc_link.experiment.spec import mission_from_dict
    from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint

    mission = mission_from_dict(TUMBLE, "tumble.toml")
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    procs = Processes(tmp_path, sim, None)
    controller = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    bridge_addr = ("127.0.0.1", procs.sim_port)

    def ack_of(command: int, target_system: int) -> int:
        controller.send([controller.mav.command_long_encode(
            target_system, 1, command, 0, 1.0, 0, 0, 0, 0, 0, 0)], bridge_addr)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            msgs, _ = controller.receive(0.5)
            for m in msgs:
                if m.get_type() == "COMMAND_ACK" and m.command == command:
                    return m.result
        raise AssertionError(f"no COMMAND_ACK for command {command}")

    try:
        assert ack_of(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == \
            mavlink2.MAV_RESULT_UNSUPPORTED
        assert procs.bridge.poll() is None  # still waiting for its flight
        assert ack_of(mavlink2.MAV_CMD_DO_FLIGHTTERMINATION, 0) == mavlink2.MAV_RESULT_ACCEPTED
        assert procs.bridge.wait(patience_s(30)) == 5
    finally:
        controller.close()
        procs.close()
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["bridge"]["commands"] == 2
    assert any("flight terminated by the controller" in e for e in summary["events"])


def test_compare_says_which_controllers_lost_the_vehicle(tmp_path):
    """A lost vehicle's figures cover only the seconds it flew: the comparison's table and
    JSON say how long each flight lasted and why it ended."""
    path = tmp_path / "tumble.toml"
    path.write_text('name = "tumble"\nduration_s = 4.0\n'
                    '[initial]\nposition_ned_m = [0.0, 0.0, -20.0]\n'
                    '[trajectory]\nkind = "hover"\nposition_m = [0.0, 0.0, 20.0]\n'
                    '[disturbance]\nkind = "constant"\nmoment_frd_n_m = [10.0, 0.0, 0.0]\n'
                    'start_s = 1.0\n')
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "compare", str(path),
                           "--controllers", "fosmc:tuned,pid", "--in-process", "--no-figures",
                           "--quiet", "--out", str(tmp_path / "cmp")],
                          capture_output=True, text=True, timeout=patience_s(120))
    assert proc.returncode == 1, proc.stderr  # a lost vehicle fails the comparison
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert [r["controller"] for r in rows] == ["fosmc:tuned", "pid"]
    assert [r["verdict"] for r in rows] == ["LOST", "LOST"]
    for r in rows:
        assert 1.0 < r["flown_s"] < 1.3 and r["vehicle_lost"]["reason"] == "envelope"
        assert r["passed"] is False
    table = (tmp_path / "cmp" / "comparison.md").read_text()
    assert table.count("s, vehicle lost |") == 2
    assert "pid          LOST: vehicle lost: envelope at t = 1.1" in proc.stdout
    assert "2 of 2 controllers failed: fosmc:tuned, pid" in proc.stdout


def test_a_controller_started_before_its_bridge_waits_for_the_ports_file(tmp_path):
    """fosmc-link run starts both processes at once; the controller reads the bridge's
    port from the bridge's --ports-file once it is ready, and says so when it never
    comes."""
    ports = tmp_path / "ports.json"
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "control",
                           "--bridge-ports-file", str(ports), "--peer-timeout", "0.5"],
                          capture_output=True, text=True, timeout=patience_s(60))
    assert proc.returncode == 3
    assert f"no bridge ports file {ports} after 0.5 s" in proc.stderr
