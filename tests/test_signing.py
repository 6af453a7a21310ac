"""MAVLink 2 signing: only correctly signed traffic from the expected system counts."""

import hashlib
import json
import time

import numpy as np
import pytest
from mavlink_helpers import Processes, read_bridge_csv, wait_until_flying
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.spec import prepare_mission
from fosmc_link.protocol.mavlink_udp import LinkError, MavlinkEndpoint, read_signing_key

KEY = hashlib.sha256(b"fosmc-link test key").digest()


def forged_frame(sender: MavlinkEndpoint, msg, timestamp: int) -> bytes:
    """A frame that claims `sender`'s ids, signed with the wrong key and a later timestamp."""
    wrong = MavlinkEndpoint(("127.0.0.1", 0), system_id=sender.mav.srcSystem,
                            component_id=sender.mav.srcComponent, signing_key=bytes(32))
    wrong.mav.signing.timestamp = timestamp
    frame = msg.pack(wrong.mav)
    wrong.close()
    return frame


def test_pymavlink_alone_is_locked_out_by_a_forged_timestamp_but_the_endpoint_is_not():
    real = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191, signing_key=KEY)
    hb = real.mav.heartbeat_encode(18, 8, 0, 0, 4)
    first = real.pack(hb)
    forged = forged_frame(real, hb, real.mav.signing.timestamp + 10**9)
    later = real.pack(hb)
    # plain pymavlink: the forged frame's timestamp is recorded before its signature fails
    raw = mavlink2.MAVLink(None, 1, 1)
    raw.robust_parsing = True
    raw.signing.secret_key = KEY
    assert raw.parse_buffer(first)[0].get_type() == "HEARTBEAT"
    assert raw.parse_buffer(forged)[0].get_type() == "BAD_DATA"
    assert raw.parse_buffer(later)[0].get_type() == "BAD_DATA"  # the real sender is locked out
    # our endpoint checks the signature first
    ep = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, signing_key=KEY)
    assert [m.get_type() for m in ep.parse(first)] == ["HEARTBEAT"]
    assert ep.parse(forged) == []
    assert [m.get_type() for m in ep.parse(later)] == ["HEARTBEAT"]
    assert ep.parse(later) == []  # a replay is refused
    assert ep.counters.bad_signature == 2
    unsigned = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    assert ep.parse(unsigned.pack(hb)) == []
    assert ep.counters.bad_signature == 3
    for e in (real, ep, unsigned):
        e.close()


def test_key_comes_from_a_file_or_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("FOSMC_MAVLINK_KEY", raising=False)
    assert read_signing_key(None) is None
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    assert read_signing_key(str(tmp_path / "hex")) == KEY
    (tmp_path / "raw").write_bytes(KEY)
    assert read_signing_key(str(tmp_path / "raw")) == KEY
    monkeypatch.setenv("FOSMC_MAVLINK_KEY", KEY.hex())
    assert read_signing_key(None) == KEY
    (tmp_path / "short").write_text("abc")
    with pytest.raises(LinkError, match="32 bytes or 64 hex digits"):
        read_signing_key(str(tmp_path / "short"))


def test_no_key_option_on_the_command_line():
    from fosmc_link.cli import main

    with pytest.raises(SystemExit):
        main(["control", "--key", KEY.hex()])


@pytest.mark.slow
def test_signed_flight_survives_forgeries_and_rejects_the_unsigned(tmp_path):
    # the forgeries start once the flight has (the controller's log has its first block on
    # disk) and go on until the bridge exits: over a second at signed lockstep speed
    mission = prepare_mission("paper-example-2", duration_s=40.0)
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    (tmp_path / "signed").mkdir()
    procs = Processes(tmp_path / "signed", sim, mission.controller_config(), key=KEY)
    forger = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    addr = ("127.0.0.1", procs.sim_port)
    future = int((time.time() - 1420070400) * 1e5) + 10**10
    sent = 0
    try:
        wait_until_flying(tmp_path / "signed" / "controller.csv")
        while procs.bridge.poll() is None:
            for cmd in ([1.0] * 16, [0.0] * 16):
                forger.sock.sendto(forged_frame(forger, forger.mav.hil_actuator_controls_encode(
                    0, cmd, 128, 1), future + sent), addr)
                forger.send([forger.mav.hil_actuator_controls_encode(0, cmd, 128, 1)], addr)
                sent += 2
            time.sleep(0.003)
        assert procs.bridge.wait(30) == 0 and procs.controller.wait(30) == 0
    finally:
        procs.close()
    summary = json.loads((tmp_path / "signed" / "bridge.json").read_text())
    # the last forgeries may land after the bridge stopped reading: most must be counted
    assert sent > 200 and summary["sim_link"]["bad_signature"] >= 0.75 * sent
    rows = read_bridge_csv(tmp_path / "signed" / "bridge.csv")
    pos = np.array([[float(r[f"position_ned_m[{i}]"]) for i in range(3)] for r in rows])
    clean = fly_in_process(mission)
    assert len(pos) == len(clean.t_s)
    # float64 log against the float32 truth the in-process flight keeps (z reaches 80 m)
    np.testing.assert_allclose(pos * np.array([1, -1, -1]), clean.position_m, rtol=1e-7,
                               atol=1e-9)
    # an unsigned controller gets nowhere: the bridge never accepts it, both give up
    (tmp_path / "unsigned").mkdir()
    sim["peer_timeout_s"] = 3.0
    procs = Processes(tmp_path / "unsigned", sim, mission.controller_config(), key=KEY,
                      controller_key=b"")
    try:
        assert procs.controller.wait(30) == 3  # the bridge never answered
        assert procs.bridge.wait(30) == 3  # no (valid) controller came
    finally:
        procs.close()
    summary = json.loads((tmp_path / "unsigned" / "bridge.json").read_text())
    assert summary["sim_link"]["bad_signature"] >= 2
    assert summary["ticks_logged"] == 0
