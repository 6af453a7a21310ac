"""The real-time bridge under load, with real processes on 127.0.0.1: it reads its sockets
every tick, ahead of the wall clock or behind it, keeps a bounded set of ground stations,
and flies only on fresh commands, the newest first."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from mavlink_helpers import Processes, read_bridge_csv, wait_until_flying
from patience import patience_s
from pymavlink.dialects.v20 import common as mavlink2

pytestmark = pytest.mark.slow

ALTITUDE_M = 20.0
HOVER = {"controller": {"kind": "fosmc", "preset": "tuned"},
         "trajectory": {"kind": "hover", "position_m": [0, 0, ALTITUDE_M]}, "control_hz": 250}
HOVER_SIM = {"mode": "realtime", "command_timeout_s": 0.5,
             "initial": {"position_ned_m": [0, 0, -ALTITUDE_M]}}
N_STATIONS = 500


def _columns(rows, name, n=None):
    if n is None:
        return np.array([float(r[name]) for r in rows])
    return np.array([[float(r[f"{name}[{i}]"]) for i in range(n)] for r in rows])


def applied_command_ages_s(tmp_path):
    """For every bridge tick that ran the motors (armed, no failsafe): how old the state was
    that the applied command was computed from, in sim time. Read from the two logs alone:
    each command the bridge applied (bridge.csv motor_cmd_in, float32 on the wire) is found
    among the controller's (controller.csv motor_cmd, rounded to float32), which gives the
    time of its state."""
    bridge = read_bridge_csv(tmp_path / "bridge.csv")
    ctl = read_bridge_csv(tmp_path / "controller.csv")
    state_t = {tuple(np.float32(c).tolist()): t for t, c in
               zip(_columns(ctl, "t_s"), _columns(ctl, "motor_cmd", 4), strict=True)}
    t, cmd = _columns(bridge, "t_s"), _columns(bridge, "motor_cmd_in", 4)
    running = (_columns(bridge, "armed") > 0) & (_columns(bridge, "failsafe") == 0)
    ages = [t[k] - state_t[tuple(cmd[k].tolist())] for k in np.flatnonzero(running)]
    return t[running], np.array(ages)


def heartbeat_frame():
    mav = mavlink2.MAVLink(None, 255, 190)
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                0, 0, 0).pack(mav)


def busy_cpu():
    """A CPU-bound process beside the flight (the test kills it)."""
    return subprocess.Popen([sys.executable, "-c", "while 1: pass"])


def test_500_ground_stations_and_a_busy_cpu_neither_starve_the_controller(tmp_path):
    sim = {**HOVER_SIM, "duration_s": 10.0}
    hog = busy_cpu()
    stations = []
    try:
        procs = Processes(tmp_path, sim, HOVER)
        try:
            wait_until_flying(tmp_path / "controller.csv")
            frame = heartbeat_frame()
            for _ in range(N_STATIONS):  # 500 ground stations, each from its own port
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind(("127.0.0.1", 0))
                s.sendto(frame, ("127.0.0.1", procs.gcs_port))
                stations.append(s)
            for s in stations:  # and each says it again, as a ground station does at 1 Hz
                s.sendto(frame, ("127.0.0.1", procs.gcs_port))
            assert procs.bridge.wait(patience_s(90)) == 0
            assert procs.controller.wait(patience_s(30)) == 0
        finally:
            procs.close()
    finally:
        hog.kill()
        hog.wait()
        for s in stations:
            s.close()
    log = (tmp_path / "bridge.log").read_text()
    assert log.count("ground station at") >= N_STATIONS  # every one was heard
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["bridge"]["failsafes"] == 0, summary["events"]
    t, ages = applied_command_ages_s(tmp_path)
    assert len(ages) > 2000
    assert np.max(ages) <= HOVER_SIM["command_timeout_s"]
    rows = read_bridge_csv(tmp_path / "bridge.csv")
    bt, down = _columns(rows, "t_s"), _columns(rows, "position_ned_m", 3)[:, 2]
    hover = bt >= t[0] + 2.0  # settled after arming
    assert np.sum(hover) > 1500
    assert np.max(np.abs(down[hover] + ALTITUDE_M)) <= 0.1


def test_a_stopped_controller_s_late_commands_are_dropped_and_the_newest_wins(tmp_path):
    """SIGSTOP the controller for 2 s: the failsafe cuts the motors; once it runs again it
    answers the states queued meanwhile, oldest first. The bridge flies none of those
    older than command_timeout_s (it drops and counts them) and takes the newest of what
    came in a tick, so the motors run again on fresh commands only."""
    sim = {**HOVER_SIM, "duration_s": 9.0, "initial": {"position_ned_m": [0, 0, -60.0]}}
    # no loss monitor: the fall while the motors are off would be a flyaway, and this is
    # about which commands the bridge takes
    ctl = {**HOVER, "trajectory": {"kind": "hover", "position_m": [0, 0, 60.0]}, "loss": None}
    procs = Processes(tmp_path, sim, ctl, peer_timeout_s=10.0)
    try:
        wait_until_flying(tmp_path / "controller.csv")
        for _ in range(3000):  # until 3 s of flight are in the controller's log
            if (tmp_path / "controller.csv").read_bytes().count(b"\n") > 750:
                break
            time.sleep(0.01)
        os.kill(procs.controller.pid, signal.SIGSTOP)
        try:
            procs.bridge.wait(2.0)
        except subprocess.TimeoutExpired:
            pass
        os.kill(procs.controller.pid, signal.SIGCONT)
        assert procs.bridge.wait(patience_s(60)) == 0
        assert procs.controller.wait(patience_s(30)) == 0
    finally:
        procs.close()
    t, ages = applied_command_ages_s(tmp_path)
    assert np.max(ages) <= HOVER_SIM["command_timeout_s"]
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["bridge"]["failsafes"] == 1
    assert summary["bridge"]["expired_controls"] > 100  # the queued answers, counted
    late = t >= t[-1] - 2.0  # flying again, on commands of the last tick or two
    assert np.sum(late) > 400 and np.max(ages[late]) <= 0.02

