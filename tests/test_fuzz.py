"""Parser robustness: 100,000 bad datagrams at every port of both processes during a flight."""

import json
import math
import random
import re
import signal
import struct
import time

import numpy as np
import pytest
from mavlink_helpers import Processes, read_bridge_csv
from patience import patience_s
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.spec import prepare_mission
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint

pytestmark = pytest.mark.slow
N_DATAGRAMS = 100_000
#: the fuzzing goes on until the flight has passed this (s of sim time, seen in the
#: bridge's telemetry): past the fault at 10 s, however slowly a loaded machine flies
FUZZ_UNTIL_S = 12.0
#: a bound the flight never reaches: it is stopped (SIGINT) once the fuzzing is over.
#: The fuzzing takes about 20 s of wall time at 5,000 datagrams/s, and the lockstep flight
#: has run at up to 34x real time beside it
FLIGHT_S = 3600.0


def valid_crc_frame(rng: random.Random, msg_id: int, sysid: int, compid: int) -> bytes:
    """A MAVLink 2 frame with a correct checksum and a random payload."""
    cls = mavlink2.mavlink_map[msg_id]
    length = rng.randint(1, cls.unpacker.size)
    payload = rng.randbytes(length)
    header = struct.pack("<BBBBBBBHB", 0xFD, length, 0, 0, rng.randint(0, 255), sysid, compid,
                         msg_id & 0xFFFF, msg_id >> 16)
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", cls.crc_extra))
    return header + payload + struct.pack("<H", crc.crc)


def test_fuzzing_every_port_neither_crashes_nor_reaches_the_plant(tmp_path):
    # Example 2's controller, fault and disturbance, hovering: past its 40 s the paper's helix
    # turns ever faster (theta = pi (2t - t^2/D) / D, so d theta/dt grows linearly), and its
    # centripetal acceleration passes 3 m/s^2 by 500 s and g by 900 s. Tracking degrades
    # from about 450 s, and by 900-1000 s the vehicle may tumble faster than the link
    # believes, so the lockstep stalls.
    mission = prepare_mission("paper-example-2", duration_s=FLIGHT_S,
                              trajectory={"kind": "hover", "position_m": [0.0, 0.0, 2.0]},
                              log={"every_n_ticks": 1})  # every tick: the rows are checked
    sim = mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None)
    for k in ("sim_bind", "gcs_bind", "gcs_target"):
        sim.pop(k)
    sim["peer_timeout_s"] = 30.0
    cfg = mission.controller_config()
    procs = Processes(tmp_path, sim, cfg, peer_timeout_s=30.0)
    rng = random.Random(2026)
    as_bridge = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    as_controller = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    as_gcs = MavlinkEndpoint(("127.0.0.1", 0), system_id=255, component_id=190)
    # where the bridge sends its telemetry: the sim time it has reached
    watch = MavlinkEndpoint(("127.0.0.1", procs.gcs_target), system_id=255, component_id=191)
    sim_t_s = 0.0
    ids = sorted(mavlink2.mavlink_map)
    nan, inf = float("nan"), float("inf")
    good = as_controller.pack(as_controller.mav.hil_actuator_controls_encode(0, [0.5] * 16,
                                                                             128, 1))
    try:
        deadline = time.monotonic() + patience_s(15.0)
        ctl_port = None
        while ctl_port is None and time.monotonic() < deadline:
            m = re.search(r"from udp 127\.0\.0\.1:(\d+)", (tmp_path / "controller.log").read_text())
            ctl_port = int(m.group(1)) if m else None
            time.sleep(0.05)
        assert ctl_port is not None
        ports = [procs.sim_port, procs.gcs_port, ctl_port]
        sent = 0
        guard = time.monotonic() + patience_s(600.0)  # a hang, not a pace
        while (sent < N_DATAGRAMS or sim_t_s < FUZZ_UNTIL_S) and procs.bridge.poll() is None \
                and time.monotonic() < guard:
            port = ports[sent % 3]
            addr = ("127.0.0.1", port)
            kind = (sent // 3) % 5
            if kind == 0:
                data = rng.randbytes(rng.randint(1, 300))
            elif kind == 1:
                data = good[: rng.randint(1, len(good) - 1)]
            elif kind == 2:
                data = valid_crc_frame(rng, rng.choice(ids), rng.randint(0, 255),
                                       rng.randint(0, 255))
            elif kind == 3:  # the right ids, valid CRC, random payload of the messages used
                msg_id = rng.choice([93, 115, 331, 23, 76])
                data = valid_crc_frame(rng, msg_id, 1, 191 if port != ctl_port else 1)
            else:  # huge or NaN fields in well-formed messages from the expected ids
                bad = rng.choice([nan, inf, -inf, 1e38, -1e30, 2.0, -1.0])
                if port == procs.sim_port:
                    data = as_controller.pack(as_controller.mav.hil_actuator_controls_encode(
                        rng.getrandbits(40), [bad] + [0.5] * 15, 128, 1))
                elif port == ctl_port:
                    mav = as_bridge.mav
                    fields = [0.0, 0.0, -2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
                    fields[rng.randrange(13)] = bad
                    x, y, z, q0, q1, q2, q3, vx, vy, vz, p, q, r = fields
                    data = mav.odometry_encode(rng.getrandbits(40), 1, 1, x, y, z,
                                               [q0, q1, q2, q3], vx, vy, vz, p, q, r,
                                               [math.nan] * 21, [math.nan] * 21).pack(mav)
                else:
                    mav = as_gcs.mav
                    data = (mav.param_set_encode(1, 1, b"FLT_M1_RHO", bad, 9).pack(mav)
                            + mav.command_long_encode(1, 1, 420, 0, bad, bad, bad, 0, 0, 0, 0)
                            .pack(mav))
            as_gcs.sock.sendto(data, addr)
            sent += 1
            if sent % 48 == 0:
                time.sleep(0.008)  # about 5,000 datagrams/s: a flood the processes can parse
                while msgs := watch.receive(0.0)[0]:
                    sim_t_s = max([sim_t_s, *(m.time_boot_ms * 1e-3 for m in msgs
                                             if m.get_type() == "ATTITUDE")])
        assert procs.bridge.poll() is None, f"the bridge ended after {sent} datagrams"
        assert sent >= N_DATAGRAMS and sim_t_s >= FUZZ_UNTIL_S
        procs.bridge.send_signal(signal.SIGINT)  # the flight is over: both say interrupted
        assert procs.bridge.wait(patience_s(30.0)) == 130
        assert procs.controller.wait(patience_s(30.0)) == 130
    finally:
        watch.close()
        procs.close()
    bridge = json.loads((tmp_path / "bridge.json").read_text())
    sim_link, gcs_link, b = bridge["sim_link"], bridge["gcs_link"], bridge["bridge"]
    rejected_bridge = (sim_link["bad_data"] + gcs_link["bad_data"] + b["rejected_controls"]
                       + b["wrong_system"] + b["unknown_messages"] + b["stale_controls"]
                       + b["params_set"] + b["commands"] + b["malformed_messages"])
    fuzz_at_bridge = sim_link["datagrams_received"] + gcs_link["datagrams_received"] \
        - b["actuator_messages"]
    # every datagram the bridge received beyond the controller's is counted somewhere
    assert rejected_bridge >= fuzz_at_bridge
    assert fuzz_at_bridge >= 0.5 * (2 * N_DATAGRAMS / 3)  # most of them arrived
    assert bridge["plant_clamped_commands"] == 0
    assert not any("PARAM_SET FLT_M1_RHO = " in e for e in bridge["events"])  # NaN refused
    # the flight went on and nothing reached the plant: same trajectory as a clean flight
    # of as many ticks, past the fault at 10 s
    rows = read_bridge_csv(tmp_path / "controller.csv")  # the (float32) state it flew on
    pos = np.array([[float(r[f"position_m[{i}]"]) for i in range(3)] for r in rows])
    assert len(pos) >= FUZZ_UNTIL_S * 250
    clean = fly_in_process(mission.with_changes({"duration_s": len(pos) / 250}))
    assert len(clean.t_s) >= len(pos)
    assert np.max(np.abs(pos - clean.position_m[:len(pos)])) == 0.0
    assert math.isfinite(float(rows[-1]["t_s"]))
