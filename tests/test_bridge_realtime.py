"""The real-time bridge's parts, in one process over real UDP on 127.0.0.1 and real JSBSim:
the loop reads its sockets when it is behind the wall clock too, the newest fresh command
wins, and the ground stations are a bounded set whose telemetry is packed once."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import CONTROLLER_COMPONENT_ID, CONTROLLER_SYSTEM_ID
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl import gcs
from sitl.bridge import Bridge
from sitl.config import SimConfig
from sitl.loop import _wait_until

ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.fixture
def bridge():
    b = Bridge(SimConfig.from_dict({"mode": "realtime", "duration_s": 1.0,
                                    "sim_bind": ["127.0.0.1", 0], "gcs_bind": ["127.0.0.1", 0],
                                    "gcs_target": None}))
    yield b
    b.close()


@pytest.fixture
def controller(bridge):
    ep = MavlinkEndpoint(("127.0.0.1", 0), system_id=CONTROLLER_SYSTEM_ID,
                         component_id=CONTROLLER_COMPONENT_ID, remote=bridge.sim.address)
    yield ep
    ep.close()


def actuators(ep, time_usec, level):
    return ep.mav.hil_actuator_controls_encode(time_usec, [level] * 4 + [0.0] * 12, ARMED, 0)


def test_behind_the_wall_clock_the_loop_still_reads_and_the_newest_command_wins(bridge,
                                                                              controller):
    for k, level in enumerate((0.1, 0.2, 0.3)):  # three commands wait on the socket
        controller.send([actuators(controller, 0, level)] if k == 0 else
                        [actuators(controller, 4000 * k, level)])
    time.sleep(0.05)  # let them arrive
    past = time.monotonic() - 1.0  # a tick whose deadline went by a second ago
    last = _wait_until(bridge, past, 0.0)
    assert bridge.latest is not None and bridge.latest.time_usec == 8000
    assert bridge.latest.motor_cmd == pytest.approx((0.3,) * 4)
    assert last > past  # a command came: the failsafe's clock starts again


def test_an_older_command_than_the_one_held_and_an_expired_one_are_dropped_and_counted(
        bridge, controller):
    bridge.vehicle.run_tick((0.0,) * 4, bridge.config.steps_per_tick * 250)  # sim t = 1 s
    assert bridge.vehicle.t_s == pytest.approx(1.0)
    for t_usec in (400_000, 900_000, 800_000, 996_000):  # expired, fresh, older, newest
        controller.send([actuators(controller, t_usec, 0.5)])
    time.sleep(0.05)
    _wait_until(bridge, time.monotonic() - 1.0, 0.0)
    counters = bridge.counters
    assert (counters.superseded_controls, counters.expired_controls) == (1, 1)
    assert bridge.latest.time_usec == 996_000
    assert bridge.summary()["bridge"]["expired_controls"] == 1


def heartbeat(ep):
    return ep.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                   0, 0, 0)


@pytest.fixture
def stations(bridge):
    eps = [MavlinkEndpoint(("127.0.0.1", 0), system_id=255, component_id=190,
                           remote=bridge.gcs.address) for _ in range(gcs.MAX_PEERS + 4)]
    yield eps
    for ep in eps:
        ep.close()


def hear(bridge, eps):
    """Each of `eps` says HEARTBEAT, and the bridge reads it (in this order)."""
    for ep in eps:
        ep.send([heartbeat(ep)])
        for _ in range(100):
            if ep.address in bridge.station.heard:
                break
            bridge.poll(0.01)
        assert ep.address in bridge.station.heard


def test_ground_stations_are_bounded_the_most_silent_dropped(bridge, stations):
    station = bridge.station
    hear(bridge, stations[:gcs.MAX_PEERS])
    assert set(station.peers) == {ep.address for ep in stations[:gcs.MAX_PEERS]}
    hear(bridge, stations[:1])  # the first is heard again: the second is now the most silent
    hear(bridge, stations[gcs.MAX_PEERS:])
    kept = {stations[0].address, *(ep.address for ep in stations[-(gcs.MAX_PEERS - 1):])}
    assert len(station.peers) == gcs.MAX_PEERS and set(station.peers) == kept


def test_a_silent_ground_station_expires(bridge, stations):
    station = bridge.station
    hear(bridge, stations[:2])
    station.heard[stations[0].address] -= gcs.PEER_SILENCE_S + 1.0  # silent that long
    station.statustext("hello")
    assert station.peers == (stations[1].address,)


def test_telemetry_is_packed_once_for_every_ground_station(bridge, stations):
    station = bridge.station
    hear(bridge, stations[:3])
    seq = bridge.gcs.mav.seq
    station.send_telemetry(bridge.vehicle.plant.state_values(), (0.0,) * 4, False)
    got = []
    for ep in stations[:3]:
        ep.sock.settimeout(2.0)
        got.append(ep.sock.recv(65535))
    assert got[0] == got[1] == got[2]  # one buffer, the same sequence numbers to each
    n_msgs = len(gcs.GCS_PERIODS_S)  # every message is due at t = 0
    assert bridge.gcs.mav.seq == (seq + n_msgs) & 0xFF
