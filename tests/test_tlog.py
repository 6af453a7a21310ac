"""Telemetry logs that pymavlink's tools read right: the vehicle's HEARTBEAT in every tlog,
wall-clock stamps that never step back, one sequence counter per (system, component)
across the bridge's two sockets, and headings in range (docs/mavlink.md, "tlogs")."""

import io
import json
import math
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest
from mavlink_helpers import read_bridge_csv
from patience import patience_s
from pymavlink import mavutil

from fosmc_link.experiment.flight import (
    bridge_command,
    controller_command,
    fly_mission,
    write_inputs,
)
from fosmc_link.experiment.spec import prepare_mission
from fosmc_link.protocol.mavlink_udp import LinkError, MavlinkEndpoint, free_udp_port
from fosmc_link.protocol.tlog import tlog_clock
from sitl.config import ConfigError, SimConfig
from sitl.gcs_telemetry import encode
from sitl.state import plant_state_from_values
from sitl.status import UNKNOWN_COURSE, centidegrees, ground_track


def _records(tlog: bytes) -> list:
    """The messages of a tlog, read with pymavlink's sequential log reader."""
    with tempfile.NamedTemporaryFile(suffix=".tlog") as fh:
        fh.write(tlog)
        fh.flush()
        log = mavutil.mavlogfile(fh.name)
        out = []
        while (m := log.recv_match()) is not None:
            out.append(m)
        log.close()
        return out


# -- the endpoint --------------------------------------------------------------------
def test_two_sockets_of_one_component_count_on_one_sequence():
    """The bridge's sim and ground-station sockets: frames numbered in the order sent."""
    tlog = io.BytesIO()
    a = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, tlog=tlog)
    b = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, tlog=tlog,
                        share_with=a)
    rx = MavlinkEndpoint(("127.0.0.1", 0), system_id=255, component_id=190)
    try:
        for ep in (a, b, b, a, b):
            ep.send([ep.mav.system_time_encode(0, 0)], rx.address)
        seqs = [m.get_seq() for m in _records(tlog.getvalue())]
        assert seqs == [0, 1, 2, 3, 4]
        with pytest.raises(LinkError, match="same system and component"):
            MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191, share_with=a)
    finally:
        for ep in (a, b, rx):
            ep.close()


def test_a_held_record_goes_to_the_tlog_before_the_other_sockets_next_one():
    """A received frame held for the sim socket's next send (lockstep answers first) is
    written before anything the shared socket writes later, so stamps never step back."""
    tlog = io.BytesIO()
    clock = [1000]
    a = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, tlog=tlog,
                        clock_usec=lambda: clock[0])
    b = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, tlog=tlog,
                        clock_usec=lambda: clock[0], share_with=a)
    peer = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    a.defer_received_log = True
    try:
        peer.send([peer.mav.heartbeat_encode(18, 8, 0, 0, 4)], a.address)
        msgs, _ = a.receive(2.0)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
        clock[0] = 5000
        b.send([b.mav.system_time_encode(0, 0)], peer.address)  # the ground-station socket
        stamps = [m._timestamp for m in _records(tlog.getvalue())]
        assert stamps == [1000e-6, 5000e-6]
    finally:
        for ep in (a, b, peer):
            ep.close()


def test_the_tlog_clock_is_the_start_plus_the_sim_time():
    sim = [0]
    start, clock = tlog_clock(1_797_000_000_000_000, lambda: sim[0])
    sim[0] = 4_000
    assert (start, clock()) == (1_797_000_000_000_000, 1_797_000_000_004_000)
    before = time.time_ns() // 1000
    start, clock = tlog_clock(None, lambda: 250)
    assert before <= start <= time.time_ns() // 1000 and clock() == start + 250


def test_the_sim_config_takes_the_tlog_start_and_names_a_bad_one():
    assert SimConfig.from_dict({"start_time_unix_us": 1_797_000_000_000_000}) \
        .start_time_unix_us == 1_797_000_000_000_000
    assert SimConfig.from_dict({}).start_time_unix_us is None
    for bad in (1.5, -1, "now"):
        with pytest.raises(ConfigError, match="start_time_unix_us"):
            SimConfig.from_dict({"start_time_unix_us": bad})


# -- headings ------------------------------------------------------------------------
def test_headings_and_courses_stay_within_0_to_35999():
    assert centidegrees(359.999999) == 0 and centidegrees(-0.004) == 0
    assert centidegrees(-90.0) == 27000 and centidegrees(359.99) == 35999
    assert ground_track(1.0, -1e-9) == (100, 0)  # due north, a hair west of it
    assert ground_track(0.05, 0.0) == (5, UNKNOWN_COURSE)  # too slow for a course
    link = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    try:
        v = [0.0] * 30
        v[9] = -1e-7  # yaw a hair west of north: 359.9999943 deg
        v[10], v[24], v[25], v[26] = 1.0, 47.397742, 8.545594, 488.0
        msg = encode(link.mav, "GLOBAL_POSITION_INT", 0.0, plant_state_from_values(tuple(v)),
                     (0.0,) * 4, False)
        assert msg.hdg == 0
    finally:
        link.close()


# -- flights -------------------------------------------------------------------------
def _tool(name: str, *args: str) -> str:
    """The stdout of one of pymavlink's tools (as pip installs them: pymavlink.tools)."""
    proc = subprocess.run([sys.executable, "-m", f"pymavlink.tools.{name}", *args],
                          capture_output=True, text=True, timeout=patience_s(120), check=True)
    return proc.stdout


def _positions_by_time(bridge_csv) -> dict[int, tuple[float, float, float]]:
    """bridge.csv's position (NED, m) at each tick's time (us), in float32 as ODOMETRY."""
    return {round(float(r["t_s"]) * 1e6): tuple(float(np.float32(r[f"position_ned_m[{i}]"]))
                                                for i in range(3))
            for r in read_bridge_csv(bridge_csv)}


@pytest.mark.slow
def test_pymavlink_tools_read_a_runs_tlog(tmp_path):
    """mavflighttime, mavlogdump and mavutil on a run's tlog, ground-station traffic on."""
    duration_s = 6.0
    before_us = time.time_ns() // 1000
    r = fly_mission(prepare_mission("paper-example-2", duration_s=duration_s), tmp_path,
                    figures=False, gcs_target=free_udp_port())
    tlog = str(tmp_path / "flight.tlog")
    start_us = r.flight.meta["bridge"]["start_time_unix_us"]
    assert before_us <= start_us <= time.time_ns() // 1000
    truth = _positions_by_time(tmp_path / "bridge.csv")
    assert len(truth) == 1500

    # mavflighttime: in the air (horizontal speed over 5 cm/s) from t = 0.1 s to the end;
    # it counts whole seconds of the stamps
    out = _tool("mavflighttime", "--groundspeed", "0.05", tlog)
    m, s = map(int, re.search(r"Total time in air: (\d+):(\d\d)", out).groups())
    assert duration_s - 1.0 <= 60 * m + s <= duration_s, out

    # mavlogdump: every ODOMETRY, stamped start + its time, with the vehicle's position
    rows = [json.loads(line) for line in
            _tool("mavlogdump", "--types", "ODOMETRY", "--format", "json", tlog).splitlines()]
    assert len(rows) == 1500
    for row in rows:
        d = row["data"]
        assert row["meta"]["timestamp"] == pytest.approx(start_us * 1e-6 + d["time_usec"] * 1e-6,
                                                         abs=1e-5)
        assert (d["x"], d["y"], d["z"]) == truth[d["time_usec"]]

    # mavutil follows the vehicle (its HEARTBEAT): .messages tracks every ODOMETRY
    log = mavutil.mavlink_connection(tlog)
    stamps, last = [], None
    while (msg := log.recv_match()) is not None:
        stamps.append(msg._timestamp)
        if msg.get_type() == "ODOMETRY":
            last = msg
            assert log.messages["ODOMETRY"].time_usec == msg.time_usec
    assert log.sysid == 1
    assert (last.x, last.y, last.z) == truth[max(truth)]
    assert np.all(np.diff(stamps) >= 0)
    # one sequence per (system, component): nothing is lost. The mmap reader that
    # mavlink_connection opens reads each type's first frame out of order while it builds
    # its index, which costs it at most 255 frames per (system, component) once
    pairs = {(msg.get_srcSystem(), msg.get_srcComponent()) for msg in _records(
        (tmp_path / "flight.tlog").read_bytes())}
    assert log.mav_loss <= 255 * len(pairs)
    sequential = mavutil.mavlogfile(tlog)
    while sequential.recv_match() is not None:
        pass
    assert sequential.mav_count == len(stamps) and sequential.packet_loss() == 0.0


@pytest.mark.slow
def test_a_realtime_tlog_with_ground_stations_never_steps_back(tmp_path):
    """In real time the ground-station telemetry goes out between a command's arrival and
    its tlog record; the record is written first all the same."""
    mission = prepare_mission("paper-example-2").with_changes(
        {"duration_s": 2.0, "sim.mode": "realtime"})
    r = fly_mission(mission, tmp_path, figures=False, gcs_target=free_udp_port())
    start_s = r.flight.meta["bridge"]["start_time_unix_us"] * 1e-6
    msgs = _records((tmp_path / "flight.tlog").read_bytes())
    stamps = np.array([m._timestamp for m in msgs])
    kinds = {m.get_type() for m in msgs}
    assert {"ATTITUDE", "HIL_ACTUATOR_CONTROLS", "ODOMETRY"} <= kinds
    assert int(np.sum(np.diff(stamps) < 0)) == 0
    assert start_s <= stamps[0] and stamps[-1] <= start_s + 2.0 + 1e-6


@pytest.mark.slow
def test_both_processes_tlogs_have_the_vehicle_even_thinned(tmp_path):
    """The bridge's tlog keeps one tick in 5 of the sim link, and every HEARTBEAT and
    GPS_RAW_INT; the controller's --tlog has the vehicle's HEARTBEAT too."""
    mission = prepare_mission("paper-example-2").with_changes(
        {"duration_s": 2.0, "log.every_n_ticks": 5})
    ports = write_inputs(mission, tmp_path, None)
    bridge = subprocess.Popen([*bridge_command(tmp_path, ports)],
                              stderr=(tmp_path / "bridge.log").open("w"))
    ctl = subprocess.Popen([*controller_command(mission, tmp_path, ports),
                            "--tlog", str(tmp_path / "controller.tlog")],
                           stderr=(tmp_path / "controller.log").open("w"))
    try:
        assert ctl.wait(patience_s(120)) == 0 and bridge.wait(patience_s(30)) == 0
    finally:
        for p in (ctl, bridge):
            if p.poll() is None:
                p.kill()
    for name in ("flight.tlog", "controller.tlog"):
        msgs = _records((tmp_path / name).read_bytes())
        vehicle = [m for m in msgs if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]
        beats = [m for m in vehicle if m.get_type() == "HEARTBEAT"]
        gps = [m for m in vehicle if m.get_type() == "GPS_RAW_INT"]
        assert [m.type for m in beats] == [2, 2], name  # MAV_TYPE_QUADROTOR at t = 0, 1 s
        assert [m.time_usec for m in gps] == [k * 100_000 for k in range(20)], name
        assert all(m.fix_type == 3 and m.lat != 0 for m in gps), name
        assert all(math.isfinite(m._timestamp) and m._timestamp > 1.7e9 for m in msgs), name
        log = mavutil.mavlink_connection(str(tmp_path / name))
        last = None
        while (msg := log.recv_match()) is not None:
            last = msg if msg.get_type() == "ODOMETRY" else last
        assert log.sysid == 1, name  # it found the vehicle: .messages are the vehicle's
        assert log.messages["ODOMETRY"].time_usec == last.time_usec == \
            {"flight.tlog": 1_980_000, "controller.tlog": 1_996_000}[name]  # the last kept
    odometry = [m.time_usec for m in _records((tmp_path / "flight.tlog").read_bytes())
                if m.get_type() == "ODOMETRY"]
    assert odometry == [k * 4000 for k in range(0, 500, 5)]  # the sim link stays thinned
