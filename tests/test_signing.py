"""MAVLink 2 signing: only correctly signed traffic from the expected system counts, and a
frame is taken once: never again, on any socket of the process, nor by a later process."""

import hashlib
import json
import logging
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mavlink_helpers import Processes, read_bridge_csv, wait_until_flying
from patience import patience_s
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.spec import prepare_mission
from fosmc_link.protocol.mavlink_udp import LinkError, MavlinkEndpoint, read_signing_key

KEY = hashlib.sha256(b"fosmc-link test key").digest()
OTHER_KEY = hashlib.sha256(b"another key").digest()
MAVLINK_EPOCH_UNIX_S = 1_420_070_400


@pytest.fixture(autouse=True)
def signing_state_dir(tmp_path, monkeypatch):
    """Each test keeps its replay state in its own folder (the processes it starts too)."""
    folder = tmp_path / "signing-state"
    monkeypatch.setenv("FOSMC_SIGNING_STATE_DIR", str(folder))
    return folder


def ticks_ago(seconds: float) -> int:
    """A signing timestamp (10 us units since 2015-01-01 UTC) `seconds` before now."""
    return int((time.time() - seconds - MAVLINK_EPOCH_UNIX_S) * 100_000)


def signed_frames(key: bytes, first_timestamp: int, count: int, *, kind: str = "actuators",
                  system_id: int = 1, component_id: int = 191) -> list[bytes]:
    """`count` frames signed with `key`, timestamps from `first_timestamp` on, as a sender
    whose clock says so (plain pymavlink, not an endpoint, which starts at now): the
    controller's HIL_ACTUATOR_CONTROLS (the hot path, parsed by protocol.wire) or HEARTBEATs
    (parsed by pymavlink, which keeps a replay state of its own per socket)."""
    mav = mavlink2.MAVLink(None, system_id, component_id)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.timestamp = first_timestamp
    if kind == "heartbeats":
        return [mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav) for _ in range(count)]
    return [mav.hil_actuator_controls_encode(4000 * k, [0.5] * 16, 128, 1).pack(mav)
            for k in range(count)]


NEW_PROCESS = """
import sys
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
ep = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1,
                     signing_key=bytes.fromhex(sys.argv[1]))
print(sum(len(ep.parse(bytes.fromhex(line))) for line in sys.stdin.read().split()))
ep.close()
"""


def accepted_by_a_new_process(frames: list[bytes]) -> int:
    """How many of `frames` a new process's endpoint with KEY takes (its replay state from
    $FOSMC_SIGNING_STATE_DIR, as the fixture sets it)."""
    out = subprocess.run([sys.executable, "-c", NEW_PROCESS, KEY.hex()], check=True,
                         input="\n".join(f.hex() for f in frames), capture_output=True,
                         text=True, timeout=patience_s(60))
    return int(out.stdout)


def receiver(**kw) -> MavlinkEndpoint:
    return MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, signing_key=KEY, **kw)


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
        assert procs.bridge.wait(patience_s(30)) == 0 and procs.controller.wait(patience_s(30)) == 0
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
        assert procs.controller.wait(patience_s(30)) == 3  # the bridge never answered
        assert procs.bridge.wait(patience_s(30)) == 3  # no (valid) controller came
    finally:
        procs.close()
    summary = json.loads((tmp_path / "unsigned" / "bridge.json").read_text())
    assert summary["sim_link"]["bad_signature"] >= 2
    assert summary["ticks_logged"] == 0


def test_a_new_streams_first_timestamp_over_a_minute_old_is_refused():
    ep = receiver()
    old = signed_frames(KEY, ticks_ago(120.0), 3, component_id=191)
    recent = signed_frames(KEY, ticks_ago(30.0), 3, component_id=192)
    assert [ep.parse(f) for f in old] == [[], [], []]  # each is a new stream's first
    assert [len(ep.parse(f)) for f in recent] == [1, 1, 1]  # within the minute: taken
    c = ep.counters
    assert (c.signature_stale, c.bad_signature, c.messages_received) == (3, 3, 3)
    ep.close()


@pytest.mark.parametrize("kind", ["actuators", "heartbeats"])
def test_the_replay_state_is_the_processs_not_the_sockets(kind):
    first, second = receiver(), receiver()  # two sockets of one process, one key
    frames = signed_frames(KEY, ticks_ago(1.0), 5, kind=kind)
    assert [len(first.parse(f)) for f in frames[:3]] == [1, 1, 1]
    # what one socket took is a replay on the other, and older frames are too
    assert [second.parse(f) for f in frames[:3]] == [[], [], []]
    assert second.counters.signature_replayed == 3
    assert [len(second.parse(f)) for f in frames[3:]] == [1, 1]  # later ones are new
    assert first.parse(frames[4]) == []
    for ep in (first, second):
        ep.close()


def test_a_later_process_never_accepts_an_older_timestamp(signing_state_dir):
    frames = signed_frames(KEY, ticks_ago(1.0), 20)
    ep = receiver()
    assert sum(len(ep.parse(f)) for f in frames[:10]) == 10
    ep.close()  # writes the state file
    assert accepted_by_a_new_process(frames[:10]) == 0  # a previous flight's frames
    assert accepted_by_a_new_process(frames[5:]) == 10  # the stream goes on: taken
    assert accepted_by_a_new_process(frames) == 0
    # the file is named by a hash of the key and holds no key; the owner's alone
    (state_file,) = signing_state_dir.glob("*.json")
    assert KEY not in state_file.read_bytes() and KEY.hex().encode() not in \
        state_file.read_bytes() and KEY.hex()[:8] not in state_file.name
    assert os.stat(state_file).st_mode & 0o077 == 0


def test_an_endpoint_sends_past_every_timestamp_its_key_has_seen(signing_state_dir):
    from fosmc_link.protocol.signing_state import SigningState

    # a stream whose sender ran ahead of the wall clock (over 100,000 frames a second)
    ahead = ticks_ago(-3600.0)
    ep = receiver()
    assert len(ep.parse(signed_frames(KEY, ahead, 1)[0])) == 1
    ep.close()
    sender = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191,
                             signing_key=KEY, signing=SigningState(KEY, signing_state_dir))
    assert sender.mav.signing.timestamp > ahead
    sender.close()
    assert SigningState(KEY, signing_state_dir).sent[(1, 191, 0)] > ahead


def test_empty_key_variable_is_an_error_not_an_unsigned_link(monkeypatch):
    monkeypatch.setenv("FOSMC_MAVLINK_KEY", "")
    with pytest.raises(LinkError, match=r"\$FOSMC_MAVLINK_KEY is set but empty"):
        read_signing_key(None)
    monkeypatch.setenv("FOSMC_MAVLINK_KEY", "  \n")
    with pytest.raises(LinkError, match="set but empty"):
        read_signing_key(None)


def test_both_processes_exit_2_on_an_empty_key_variable(tmp_path, monkeypatch, capsys):
    from fosmc_link.cli import main as cli_main
    from sitl.bridge import main as bridge_main

    monkeypatch.setenv("FOSMC_MAVLINK_KEY", "")
    config = tmp_path / "sim.json"  # were the key ignored: no controller, exit 3 in 0.3 s
    config.write_text(json.dumps({"sim_bind": ["127.0.0.1", 0], "gcs_bind": ["127.0.0.1", 0],
                                  "peer_timeout_s": 0.3}))
    assert bridge_main(["--config", str(config)]) == 2
    assert cli_main(["control", "--bridge", "127.0.0.1:9", "--peer-timeout", "0.3"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert [("set but empty" in line) for line in lines] == [True, True]


def test_a_key_mismatch_counts_as_bad_signatures():
    ep = receiver()
    for f in signed_frames(OTHER_KEY, ticks_ago(0.5), 4):
        assert ep.parse(f) == []
    c = ep.counters.as_dict()
    assert (c["bad_signature"], c.get("signature_mismatch"), c.get("signature_replayed"),
            c.get("signature_stale"), c.get("signature_unsigned")) == (4, 4, 0, 0, 0)
    from fosmc_link.protocol.signing_state import refusal_line

    c = ep.counters
    assert refusal_line(c) == "signing refused 4 frames: 4 bad signature (another key?)"
    ep.close()


@pytest.mark.parametrize("mode", [0o644, 0o660, 0o600, 0o400])
def test_a_key_file_others_can_read_or_write_gets_a_warning(tmp_path, caplog, mode):
    path = tmp_path / "key"
    path.write_text(KEY.hex() + "\n")
    path.chmod(mode)
    with caplog.at_level(logging.WARNING):
        assert read_signing_key(str(path)) == KEY
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    if mode & 0o066:
        assert len(warnings) == 1 and str(path) in warnings[0] and "chmod 600" in warnings[0]
        assert f"{mode:04o}" in warnings[0]
    else:
        assert warnings == []


def captured_frames(tlog: Path, system_id: int, component_id: int) -> list[bytes]:
    """The signed MAVLink 2 frames of (system_id, component_id) in a tlog (8-byte time, frame)."""
    data, frames, i = tlog.read_bytes(), [], 0
    while i + 8 + 12 <= len(data):
        i += 8
        assert data[i] == 0xFD, f"not a MAVLink 2 frame at byte {i}"
        total = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        frame = data[i:i + total]
        if frame[2] & 0x01 and (frame[5], frame[6]) == (system_id, component_id):
            frames.append(frame)
        i += total
    return frames


@pytest.mark.slow
def test_a_replay_of_an_earlier_signed_flight_changes_nothing_in_a_new_bridge(tmp_path):
    from fosmc_link.experiment.flight import fly_mission

    mission = prepare_mission("paper-example-2", duration_s=6.0)
    fly_mission(mission, tmp_path / "first", figures=False, signing_key=KEY)
    frames = captured_frames(tmp_path / "first" / "flight.tlog", 1, 191)
    def msgid(f):
        return f[7] | f[8] << 8 | f[9] << 16

    actuators = [f for f in frames if msgid(f) == 93]  # HIL_ACTUATOR_CONTROLS
    heartbeats = [f for f in frames if msgid(f) == 0]
    assert len(actuators) >= 1500 and heartbeats
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    sim["peer_timeout_s"] = 3.0
    # a ground station's 150 HEARTBEATs, taken by an earlier process with the key
    station_beats = signed_frames(KEY, ticks_ago(1.0), 150, kind="heartbeats",
                                  system_id=255, component_id=190)
    assert accepted_by_a_new_process(station_beats) == 150
    heartbeats += station_beats
    (tmp_path / "second").mkdir()
    procs = Processes(tmp_path / "second", sim, None, key=KEY)
    try:
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for f in frames:  # the controller's whole side of the first flight, in order
            sender.sendto(f, ("127.0.0.1", procs.sim_port))
        stations = []
        for f in heartbeats:  # each from its own socket: each would be a ground station
            stations.append(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            stations[-1].sendto(f, ("127.0.0.1", procs.gcs_port))
        code = procs.bridge.wait(patience_s(30))
    finally:
        procs.close()
        for s in (sender, *stations):
            s.close()
    summary = json.loads((tmp_path / "second" / "bridge.json").read_text())
    sim_link, gcs_link = summary["sim_link"], summary["gcs_link"]
    assert (sim_link["messages_received"], gcs_link["messages_received"],
            summary["bridge"]["actuator_messages"], summary["ticks_logged"]) == (0, 0, 0, 0)
    assert code == 3  # no controller came
    assert sim_link["signature_replayed"] == len(frames)
    assert gcs_link["signature_replayed"] == len(heartbeats)
    log = (tmp_path / "second" / "bridge.log").read_text()
    assert f"controller link: signing refused {len(frames)} frames: {len(frames)} replayed" in log


@pytest.mark.slow
def test_a_key_mismatch_is_reported_as_bad_signatures_by_the_bridge(tmp_path):
    mission = prepare_mission("paper-example-2", duration_s=2.0)
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    sim["peer_timeout_s"] = 2.0
    procs = Processes(tmp_path, sim, mission.controller_config(), key=KEY,
                      controller_key=OTHER_KEY, peer_timeout_s=2.0)
    try:
        assert procs.controller.wait(patience_s(30)) == 3 and procs.bridge.wait(patience_s(30)) == 3
    finally:
        procs.close()
    bridge_log = (tmp_path / "bridge.log").read_text()
    assert "bad signature (another key?)" in bridge_log  # not only "no controller"
    link = json.loads((tmp_path / "bridge.json").read_text())["sim_link"]
    assert link["signature_mismatch"] >= 2 and link["signature_mismatch"] == link["bad_signature"]
    assert link["messages_received"] == 0
    n = link["signature_mismatch"]
    assert f"controller link: signing refused {n} frames: {n} bad signature (another key?)" \
        in bridge_log
    assert "another key" in (tmp_path / "controller.log").read_text()


def test_the_state_file_is_written_at_most_once_a_second_not_per_frame(monkeypatch,
                                                                        signing_state_dir):
    from fosmc_link.protocol import signing_state

    now = [1000.0]  # the monotonic clock the writes are paced by, moved by hand
    writes = []
    real_write = signing_state._write_atomic
    monkeypatch.setattr(signing_state, "_monotonic", lambda: now[0])
    monkeypatch.setattr(signing_state, "_write_atomic",
                        lambda path, content, durable: (writes.append(durable),
                                                        real_write(path, content, durable)))
    ep = receiver()
    assert writes == [True]  # at once, when the state is made: an unwritable folder shows
    frames = signed_frames(KEY, ticks_ago(1.0), 1000)
    assert sum(len(ep.parse(f)) for f in frames[:500]) == 500
    assert writes == [True]  # none within the second
    now[0] += signing_state.SAVE_EVERY_S
    assert sum(len(ep.parse(f)) for f in frames[500:]) == 500
    assert writes == [True, False]  # one, at the first frame a second later
    ep.close()
    assert writes == [True, False, True]  # the last one durable (fsync)
    stored = json.loads(next(signing_state_dir.glob("*.json")).read_text())
    assert stored["streams"]["1/191/0"] == int.from_bytes(frames[-1][-12:-6], "little")


def test_a_state_file_that_cannot_be_read_is_an_error_naming_it(signing_state_dir):
    from fosmc_link.protocol.signing_state import key_tag

    signing_state_dir.mkdir()
    bad = signing_state_dir / f"{key_tag(KEY)}.json"
    bad.write_text('{"format": 1, "streams": {"1/191": 5}}')
    with pytest.raises(LinkError, match=f"signing state file {bad}: 'streams.1/191' must be"):
        receiver()
    bad.write_text("{")
    with pytest.raises(LinkError, match="remove it only if no old signed frames"):
        receiver()


def test_verify_passes_a_datagram_whole_or_keeps_only_its_good_frames():
    from fosmc_link.protocol.signing_state import SigningCounts, SigningState

    state, counts = SigningState(KEY, None), SigningCounts()
    good = signed_frames(KEY, ticks_ago(0.5), 4)
    whole = b"".join(good[:2])
    kept, truncated = state.verify(whole, counts)
    assert kept is whole and truncated == 0  # all of it taken: not copied
    plain = mavlink2.MAVLink(None, 1, 191)
    unsigned = plain.hil_actuator_controls_encode(0, [0.5] * 16, 128, 1).pack(plain)
    mixed = good[2] + signed_frames(OTHER_KEY, ticks_ago(0.5), 1)[0] + unsigned + good[0] \
        + good[3] + good[3][:20]  # a replay, then the newest, then a frame cut short
    kept, truncated = state.verify(mixed, counts)
    assert kept == good[2] + good[3] and truncated == 1
    assert (counts.bad_signature, counts.signature_mismatch, counts.signature_unsigned,
            counts.signature_replayed, counts.signature_stale) == (3, 1, 1, 1, 0)
