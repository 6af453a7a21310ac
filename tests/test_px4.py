"""PX4's simulator protocol as PX4 speaks it: `fosmc-sitl --px4` against a test double of
PX4's simulator side (tests/px4_double.py), and the parts one by one (TCP framing, the
identity, free-running, the sensors, the airframe)."""

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mavlink_helpers import GroundStation, read_bridge_csv, wait_for_ports
from patience import patience_s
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


def fly_px4_double(tmp: Path, duration_s: float, inject_at_s: float,
                   held_s: float = 0.0) -> dict:
    """A hover of the double over TCP, with a ground station's INJECT_FAILURE (SLOW, motor
    1) at exactly `inject_at_s` of sim time: the double holds the clock there until the
    command is acknowledged, and `held_s` of wall time more (the bridge resends its state
    meanwhile). The bridge's summary; its CSV is in `tmp`."""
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
        held = tmp / "go.held"
        for _ in range(6000):  # bounded: until the double holds the clock at inject_at_s
            gcs.pump(0.01)
            if held.exists() and held.read_text():
                break
        assert int(held.read_text()) == round(inject_at_s * 1e6)
        gcs.send(mav.command_long_encode(1, 1, 420, 0, 101, 5, 1, 0, 0, 0, 0))
        ack = gcs.wait_for("COMMAND_ACK", 30.0, lambda m: m.command == 420)
        assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
        time.sleep(held_s)
        go.write_text("go")
        assert bridge.wait(patience_s(120)) == 0, (tmp / "bridge.log").read_text()[-2000:]
        double.wait(patience_s(30))
    finally:
        gcs.ep.close()
        stop(double, bridge)
    return json.loads((tmp / "bridge.json").read_text())


@pytest.mark.slow
def test_the_px4_double_hovers_survives_a_failure_and_repeats_bit_for_bit(tmp_path):
    duration_s, inject_at_s = 24.0, 10.0
    a = fly_px4_double(tmp_path / "a", duration_s, inject_at_s)
    # held longer: the bridge resends its state at the held time more often (every 0.2 s),
    # as a loaded machine makes it do, and the flight must not change for it
    b = fly_px4_double(tmp_path / "b", duration_s, inject_at_s, held_s=1.0)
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
    assert injected and float(injected[0]["t_s"]) == inject_at_s  # at that tick exactly
    after = [r for r, ti in zip(rows, t, strict=True) if ti > inject_at_s + 0.01]
    assert after and all("motor1" in r["active_faults"] for r in after)


# -- the parts ----------------------------------------------------------------------------

def _frames(v_state=None, **cfg_keys):  # noqa: ANN001, ANN202 - one tick's frames, parsed
    from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
    from sitl.config import SimConfig
    from sitl.hil import HilFrames
    from sitl.sensors import SensorModel
    cfg = SimConfig.from_dict({"duration_s": 1.0, **cfg_keys})
    ep = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    try:
        hil = HilFrames(ep.packer, True, SensorModel(cfg, 1_700_000_000_000_000))
        vehicle = cfg.build_vehicle()
        try:
            v = vehicle.plant.state_values() if v_state is None else v_state
            reader = mavlink2.MAVLink(None, 255, 0)
            return v, [reader.parse_buffer(f)[0] for f in hil.ground_truth_frames(v)], hil
        finally:
            vehicle.close()
    finally:
        ep.close()


def test_hil_sensor_claims_only_the_sensors_it_holds():
    _, msgs, _ = _frames()
    sensor = next(m for m in msgs if m.get_type() == "HIL_SENSOR")
    # PX4's SensorSource: accel 0b111, gyro 0b111000, mag 0b111000000, baro 0b1101000000000
    assert sensor.fields_updated == 0b111 | 0b111000 | 0b111000000 | 0b1101000000000
    assert not sensor.fields_updated & 0b10000000000  # no differential pressure (airspeed)


def test_hil_gps_tells_utc_time_from_the_flights_start():
    _, msgs, _ = _frames()
    gps = next(m for m in msgs if m.get_type() == "HIL_GPS")
    assert gps.time_usec == 1_700_000_000_000_000  # t = 0 of a flight started then
    sensor = next(m for m in msgs if m.get_type() == "HIL_SENSOR")
    assert sensor.time_usec == 0  # the autopilot's clock stays the sim time


def test_the_dipole_field_splits_as_a_dipole_does():
    from sitl.sensors import DIPOLE_B0_GAUSS, dipole_field_ned_gauss
    north, east, down = dipole_field_ned_gauss(45.0)
    assert east == 0.0 and down / north == pytest.approx(2.0)  # tan I = 2 tan(latitude)
    assert dipole_field_ned_gauss(0.0) == pytest.approx((DIPOLE_B0_GAUSS, 0.0, 0.0))
    assert dipole_field_ned_gauss(90.0) == pytest.approx((0.0, 0.0, 2 * DIPOLE_B0_GAUSS))
    assert dipole_field_ned_gauss(-30.0)[2] < 0  # upward in the southern hemisphere
    north, _, down = dipole_field_ned_gauss(47.397742)  # the default home, Zurich
    assert north == pytest.approx(0.199, abs=0.001) and down == pytest.approx(0.433, abs=0.001)


@pytest.mark.parametrize("latitude_deg", [47.397742, -33.9, 0.5])
def test_the_magnetometer_reads_the_field_at_the_home(latitude_deg):
    from sitl.sensors import dipole_field_ned_gauss
    _, msgs, _ = _frames(home={"latitude_deg": latitude_deg})
    sensor = next(m for m in msgs if m.get_type() == "HIL_SENSOR")
    # level, nose north: FRD is NED
    assert (sensor.xmag, sensor.ymag, sensor.zmag) == pytest.approx(
        dipole_field_ned_gauss(latitude_deg), abs=1e-6)


def test_sensor_noise_is_off_by_default_and_seeded_with_px4_like_size_when_on():
    v, quiet, _ = _frames()
    _, again, _ = _frames()
    assert [m.get_msgbuf() for m in quiet] == [m.get_msgbuf() for m in again]
    from sitl.sensors import NOISE
    gyro = []
    for seed in (3, 3, 4):
        _, _, hil = _frames(sensor_noise=True, seed=seed)
        reader = mavlink2.MAVLink(None, 255, 0)
        samples = []
        for _ in range(2000):  # 2000 ticks of one state: the spread is the noise
            for f in hil.ground_truth_frames(v):
                m = reader.parse_buffer(f)[0]
                if m.get_type() == "HIL_SENSOR":
                    samples.append((m.xgyro, m.zacc, m.xmag, m.abs_pressure))
        gyro.append(np.array(samples))
    assert np.array_equal(gyro[0], gyro[1]) and not np.array_equal(gyro[0], gyro[2])
    std = gyro[0].std(axis=0)
    expected = (NOISE["gyro_rad_s_rthz"] * math.sqrt(250), NOISE["accel_m_s2_rthz"]
                * math.sqrt(250), NOISE["mag_gauss_rthz"] * math.sqrt(250), NOISE["baro_hpa"])
    assert std == pytest.approx(expected, rel=0.1)


def test_a_tcp_stream_is_cut_into_whole_frames_wherever_the_reads_end():
    from fosmc_link.protocol.mavlink_tcp import split_frames
    mav = mavlink2.MAVLink(None, 1, 1)
    frames = [mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav),
              mav.hil_actuator_controls_encode(4000, [0.5] * 16, 129, 1).pack(mav)]
    data = b"\x00junk" + frames[0] + b"\x01" + frames[1]
    for cut in range(1, len(data)):
        stream = bytearray(data[:cut])
        got, junk1 = split_frames(stream)
        stream += data[cut:]
        rest, junk2 = split_frames(stream)
        assert got + rest == frames[0] + frames[1] and not stream
        assert junk1 + junk2 >= 2


def test_the_tcp_server_takes_a_client_frames_its_stream_and_takes_the_next():
    from fosmc_link.protocol.mavlink_tcp import TcpServerEndpoint
    server = TcpServerEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    mav = mavlink2.MAVLink(None, 1, 1)
    try:
        for client_no in (1, 2):
            client = socket.create_connection(server.address, timeout=10)
            frame = mav.hil_actuator_controls_encode(client_no, [0.25] * 16, 129, 1).pack(mav)
            client.sendall(frame[:7])  # a frame in two reads
            got: list = []
            for _ in range(200):
                msgs, addr = server.receive(0.05)
                got += msgs
                if addr is not None and server.connected and not got:
                    client.sendall(frame[7:])
                if got:
                    break
            assert [m.time_usec for m in got] == [client_no] and server.connections == client_no
            assert server.send_frames([mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav)]) > 0
            client.settimeout(10)
            assert mavlink2.MAVLink(None, 255, 0).parse_buffer(client.recv(1000))
            client.close()
            for _ in range(200):  # the server sees it go
                server.receive(0.05)
                if not server.connected:
                    break
            assert not server.connected
    finally:
        server.close()


def test_px4_over_udp_the_bridge_speaks_first_and_takes_1_1_and_the_newest_command(tmp_path):
    """PX4's UDP mode binds and waits for the simulator: the bridge sends to `--sim-remote`
    first. Its commands come from 1:1; one stamped after the state's time is taken."""
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(0.5)
    ticks = 50
    bridge, _ = start_bridge(tmp_path, {"duration_s": ticks / 250, "peer_timeout_s": 30.0},
                             "--px4", "--sim-transport", "udp", "--sim-port", "0",
                             "--sim-remote", str(peer.getsockname()[1]), "--no-gcs")
    px4 = mavlink2.MAVLink(None, 1, 1)
    ours = mavlink2.MAVLink(None, 1, 191)  # not the autopilot: dropped as wrong_system
    reader = mavlink2.MAVLink(None, 255, 0)
    kinds: set[str] = set()
    acks = []
    try:
        peer.sendto(px4.command_long_encode(0, 0, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 115,
                                            5000, 0, 0, 0, 0, 0).pack(px4), _bridge_addr(tmp_path))
        for _ in range(5000):  # bounded: until the bridge ends the flight
            try:
                data, addr = peer.recvfrom(65536)
            except TimeoutError:
                if bridge.poll() is not None:
                    break
                continue
            for m in reader.parse_buffer(data) or []:
                kinds.add(m.get_type())
                if m.get_type() == "COMMAND_ACK":
                    acks.append(m)
                if m.get_type() == "HIL_SENSOR":  # answer 1 us late: at or after t
                    for mav in (ours, px4):
                        peer.sendto(mav.hil_actuator_controls_encode(
                            m.time_usec + 1, [0.0] * 16, 1, 1).pack(mav), addr)
        assert bridge.wait(patience_s(60)) == 0, (tmp_path / "bridge.log").read_text()[-1500:]
    finally:
        peer.close()
        stop(bridge)
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["end"] == "complete" and summary["bridge"]["wrong_system"] > 0
    assert {"HIL_SENSOR", "HIL_STATE_QUATERNION", "HIL_GPS"} <= kinds
    assert "ODOMETRY" not in kinds  # PX4 would take it as a vision estimate
    assert acks and acks[0].result == mavlink2.MAV_RESULT_ACCEPTED
    assert summary["gcs_link"]["datagrams_sent"] == 0  # --no-gcs
    assert len(read_bridge_csv(tmp_path / "bridge.csv")) == ticks


def _bridge_addr(tmp: Path) -> tuple[str, int]:
    return ("127.0.0.1", json.loads((tmp / "ports.json").read_text())["sim"])


@pytest.mark.parametrize(("flags", "message"), [
    (["--autopilot-id", "1-1"], "--autopilot-id must be SYSTEM:COMPONENT"),
    (["--autopilot-id", "1:300"], "autopilot_id"),
    (["--px4", "--sim-remote", "4561"], "sim_remote"),
])
def test_a_bad_px4_link_option_is_one_line_and_exit_2(flags, message):
    proc = subprocess.run([sys.executable, "-m", "sitl.bridge", *flags, "--sim-port", "0",
                           "--gcs-port", "0"], capture_output=True, text=True,
                          timeout=patience_s(60))
    assert proc.returncode == 2 and message in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_the_px4_profile_and_no_gcs():
    from sitl.bridge_args import build_parser, config_from_args
    cfg = config_from_args(build_parser("x").parse_args(["--px4", "--no-gcs"]))
    assert (cfg.sim_transport, cfg.sim_bind[1], cfg.autopilot_id) == ("tcp", 4560, (1, 1))
    assert cfg.free_run_until_command and cfg.lockstep_newest and not cfg.send_odometry
    assert cfg.gcs_target is None and cfg.gcs_bind[1] == 0 and not cfg.sensor_noise
    default = config_from_args(build_parser("x").parse_args([]))
    assert (default.sim_transport, default.autopilot_id) == ("udp", (1, 191))
    assert not (default.free_run_until_command or default.lockstep_newest)
    assert default.send_odometry and default.gcs_target is not None


def test_the_committed_airframe_is_the_rendering_of_params():
    from fosmc_aircraft import load_vehicle
    from fosmc_aircraft.px4_airframe import airframe_path, airframe_text
    assert airframe_path() == AIRFRAME
    assert AIRFRAME.read_text() == airframe_text(load_vehicle()), (
        "aircraft/px4/ is stale: run `python -m fosmc_aircraft.px4_airframe --write`")


def test_px4s_allocation_of_the_airframe_gives_the_torques_eq1_says():
    """The airframe through PX4's normalised allocation (as the double mixes), then Eq. 1's
    mixer of the simulated vehicle: each unit torque setpoint yields that torque alone, in
    FRD, of the size the airframe's derivation states (2 l CT, 4 KM CT)."""
    sys.path.insert(0, str(TESTS))
    from fosmc_aircraft import load_vehicle, mixer_rows
    from px4_double import allocation, read_airframe
    v = load_vehicle()
    params = read_airframe(AIRFRAME)
    mix = allocation(params)
    m = np.array(mixer_rows(v))  # paper frame: U_z, U_phi, U_theta, U_psi (z up)
    ct = params["CA_ROTOR0_CT"]
    for axis, size in ((0, 2 * v.arm_m * ct), (1, 2 * v.arm_m * ct),
                       (2, 4 * abs(params["CA_ROTOR0_KM"]) * ct)):
        setpoint = np.zeros(4)
        setpoint[axis], setpoint[3] = 0.1, 0.5  # a torque on top of half thrust
        f = mix @ setpoint
        u_z, u_phi, u_theta, u_psi = m @ (f * v.omega_max_rad_s ** 2)
        frd = np.array([u_phi, -u_theta, -u_psi])  # y and z flip from the paper's frame
        want = np.zeros(3)
        want[axis] = 0.1 * size
        assert frd == pytest.approx(want, rel=1e-5, abs=1e-9)  # the file has 6 digits
        assert u_z == pytest.approx(0.5 * 4 * ct)


def test_the_bridge_runs_free_while_px4_boots_and_gives_up_on_a_silent_one(tmp_path):
    """Before PX4's first actuator message the sim clock moves on (PX4 steps its own clock
    on HIL_SENSOR); an autopilot that never commands ends the flight (exit 3)."""
    bridge, ports = start_bridge(tmp_path, {"peer_timeout_s": 1.0}, "--px4", "--sim-port",
                                 "0", "--no-gcs")
    px4 = mavlink2.MAVLink(None, 1, 1)
    reader = mavlink2.MAVLink(None, 255, 0)
    newest_usec = -1
    try:
        sock = socket.create_connection(("127.0.0.1", ports["sim"]), timeout=10)
        sock.sendall(px4.heartbeat_encode(2, 12, 0, 0, 0).pack(px4))
        for _ in range(100_000):  # bounded: until the clock passed 0.2 s
            for m in reader.parse_buffer(sock.recv(65536)) or []:
                if m.get_type() == "HIL_SENSOR":
                    newest_usec = max(newest_usec, m.time_usec)
            if newest_usec >= 200_000:
                break
        assert newest_usec >= 200_000  # never answered, yet the clock moved
        assert bridge.wait(patience_s(60)) == 3
        sock.close()
    finally:
        stop(bridge)
    assert "no actuator message after 1 s of free running" in (tmp_path / "bridge.log").read_text()
