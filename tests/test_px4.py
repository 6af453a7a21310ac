"""PX4's simulator protocol as PX4 speaks it: `fosmc-sitl --px4` against a test double of
PX4's simulator side (tests/px4_double.py), and the parts one by one (TCP framing, the
identity, free-running, the sensors, the airframe)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mavlink_helpers import GroundStation, read_bridge_csv, wait_for_ports
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.mavlink_udp import free_udp_port

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
AIRFRAME = ROOT / "aircraft" / "px4" / "24100_fosmc_quad_plus"


def start_bridge(tmp: Path, sim: dict, *flags: str) -> tuple[subprocess.Popen, dict]:
    (tmp / "sim.json").write_text(json.dumps(sim))
    bridge = subprocess.Popen(
        [sys.executable, "-m", "sitl.bridge", "--config", str(tmp / "sim.json"), *flags,
         "--csv", str(tmp / "bridge.csv"), "--summary", str(tmp / "bridge.json"),
         "--ports-file", str(tmp / "ports.json")],
        stderr=(tmp / "bridge.log").open("w"))
    return bridge, wait_for_ports(tmp / "ports.json", bridge, tmp / "bridge.log")


def stop(*procs: subprocess.Popen | None) -> None:
    for p in procs:
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def fly_px4_double(tmp: Path, duration_s: float, inject_at_s: float) -> dict:
    """A hover of the double over TCP, with a ground station's INJECT_FAILURE (SLOW, motor
    1) at exactly `inject_at_s` of sim time: the double holds the clock there until the
    command is acknowledged. The bridge's summary; its CSV is in `tmp`."""
    tmp.mkdir(exist_ok=True)
    gcs_port = free_udp_port()
    sim = {"duration_s": duration_s, "gcs_bind": ["127.0.0.1", 0],
           "gcs_target": ["127.0.0.1", gcs_port], "peer_timeout_s": 60.0}
    bridge, ports = start_bridge(tmp, sim, "--px4", "--sim-port", "0", "--failure-injection")
    go = tmp / "go"
    double = subprocess.Popen(
        [sys.executable, str(TESTS / "px4_double.py"), "--port", str(ports["sim"]),
         "--airframe", str(AIRFRAME), "--hold-at", str(inject_at_s), "--go-file", str(go)],
        stderr=(tmp / "double.log").open("w"))
    gcs = GroundStation(gcs_port, ports["gcs"])
    mav = gcs.ep.mav
    try:
        # the bridge's telemetry says where the clock is: wait for the hold
        gcs.wait_for("ATTITUDE", 60.0, lambda m: m.time_boot_ms >= inject_at_s * 1000 - 20)
        gcs.send(mav.command_long_encode(1, 1, 420, 0, 101, 5, 1, 0, 0, 0, 0))
        ack = gcs.wait_for("COMMAND_ACK", 30.0, lambda m: m.command == 420)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        go.write_text("go")
        assert bridge.wait(120) == 0, (tmp / "bridge.log").read_text()[-2000:]
        double.wait(30)
    finally:
        gcs.ep.close()
        stop(double, bridge)
    return json.loads((tmp / "bridge.json").read_text())


@pytest.mark.slow
def test_the_px4_double_hovers_survives_a_failure_and_repeats_bit_for_bit(tmp_path):
    duration_s, inject_at_s = 24.0, 10.0
    a = fly_px4_double(tmp_path / "a", duration_s, inject_at_s)
    b = fly_px4_double(tmp_path / "b", duration_s, inject_at_s)
    for s in (a, b):
        assert s["end"] == "complete" and s["bridge"]["wrong_system"] == 0
        assert s["lockstep_from_s"] is not None and s["lockstep_from_s"] < 3.0  # arms at 3
        assert s["bridge"]["commands"] == 2  # its SET_MESSAGE_INTERVAL, and the INJECT_FAILURE
    assert (tmp_path / "a" / "bridge.csv").read_bytes() == \
        (tmp_path / "b" / "bridge.csv").read_bytes()
    rows = read_bridge_csv(tmp_path / "a" / "bridge.csv")
    t = np.array([float(r["t_s"]) for r in rows])
    pos = np.array([[float(r[f"position_ned_m[{i}]"]) for i in range(3)] for r in rows])
    tilt = np.array([max(abs(float(r["euler_frd_rad[0]"])), abs(float(r["euler_frd_rad[1]"])))
                     for r in rows])
    assert t[-1] == pytest.approx(duration_s - 0.004)
    booting = [r for r, ti in zip(rows, t, strict=True) if ti < 2.9]
    assert booting and all(r["armed"] == "0.0" for r in booting)  # disarmed until 3 s
    hovering = t >= 6.0
    assert np.all(np.abs(pos[hovering, 2] + 1.5) < 0.5)  # 1.5 m up, the fault's sag aside
    assert np.all(np.abs(pos[t >= 20.0, 2] + 1.5) < 0.1)  # and back
    assert np.all(np.hypot(pos[hovering, 0], pos[hovering, 1]) < 0.5)
    assert np.all(tilt[hovering] < 0.3)
    injected = [r for r in rows if "loss_of_effectiveness" in r["event"]
                or "inject" in r["event"].lower()]
    assert injected and float(injected[0]["t_s"]) == pytest.approx(inject_at_s, abs=0.005)
    after = [r for r, ti in zip(rows, t, strict=True) if ti > inject_at_s + 0.01]
    assert after and all("motor1" in r["active_faults"] for r in after)
