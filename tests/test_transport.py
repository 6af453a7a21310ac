"""The controller's end of the HIL link reads ODOMETRY, over real UDP on 127.0.0.1."""

import math
import threading

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from scipy.spatial.transform import Rotation

from fosmc_link.control.frames import rotate_frd_to_ned
from fosmc_link.protocol.envelope import implausibility, plausible
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from fosmc_link.transport.base import LinkLost, VehicleLost
from fosmc_link.transport.hil_mavlink import HilMavlinkLink
from sitl.hil import ODOMETRY_TAIL
from sitl.plant import JsbsimQuad
from sitl.state import STATE_VALUES, PlantState

NED, FRD = mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD
YAW_90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # FRD -> NED, w first


@pytest.fixture
def pair():
    bridge = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    link = HilMavlinkLink(bridge.address)
    yield bridge, link
    link.close()
    bridge.close()


def odometry(bridge, t_usec, pos, q, vel, rates, frame=NED, child=NED):
    return bridge.mav.odometry_encode(t_usec, frame, child, *pos, list(q), *vel, *rates,
                                      [math.nan] * 21, [math.nan] * 21).pack(bridge.mav)


def send(bridge, link, *frames):
    bridge.sock.sendto(b"".join(frames), link.endpoint.address)


def test_a_state_arrives_as_its_float32_fields(pair):
    bridge, link = pair
    pos, vel, rates = (1.1, -2.2, -3.3), (0.1, 0.2, -0.3), (0.01, -0.02, 0.03)
    send(bridge, link, odometry(bridge, 4000, pos, YAW_90, vel, rates))
    s = link.receive_state(2.0)
    f32 = lambda v: tuple(np.float32(v).astype(float).tolist())  # noqa: E731
    assert s.time_usec == 4000
    assert s.position_ned_m == f32(pos) and s.velocity_ned_m_s == f32(vel)
    assert s.quaternion_wxyz == f32(YAW_90) and s.body_rate_frd_rad_s == f32(rates)


def test_a_body_frame_velocity_is_rotated_into_ned(pair):
    """PX4 streams ODOMETRY with the velocity in FRD: yawed 90 deg, forward is east."""
    bridge, link = pair
    send(bridge, link, odometry(bridge, 4000, (0, 0, -2), YAW_90, (1.0, 0.0, 0.0),
                                (0, 0, 0), child=FRD))
    s = link.receive_state(2.0)
    assert s.velocity_ned_m_s == pytest.approx((0.0, 1.0, 0.0), abs=1e-7)


def test_frames_it_cannot_read_are_counted_not_believed(pair):
    bridge, link = pair
    bad = odometry(bridge, 4000, (5, 5, 5), YAW_90, (0, 0, 0), (0, 0, 0),
                   frame=mavlink2.MAV_FRAME_BODY_NED)
    hsq = bridge.mav.hil_state_quaternion_encode(4000, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, 0, 0,
                                                 0, 0, 0, 0, 0, 0).pack(bridge.mav)
    good = odometry(bridge, 8000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    send(bridge, link, bad)
    send(bridge, link, hsq)  # ground truth for PX4 alone is not the controller's state
    send(bridge, link, good)
    s = link.receive_state(2.0)
    assert s.time_usec == 8000
    assert link.counters()["unsupported_frames"] == 1


def test_after_a_long_gap_the_resumed_stream_is_believed_again_but_never_an_older_time(pair):
    """A bridge stalled for 1.5 s in real time: its first state after the stall is refused
    (past the 1 s gap), the next one, 4 ms on, resynchronises the link. Before, every later
    state was refused for good."""
    bridge, link = pair
    hover = ((0, 0, -2), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    send(bridge, link, odometry(bridge, 1_000_000, *hover))
    assert link.receive_state(2.0).time_usec == 1_000_000
    send(bridge, link, odometry(bridge, 2_500_000, *hover))  # after the stall
    send(bridge, link, odometry(bridge, 2_504_000, *hover))
    assert link.receive_state(2.0).time_usec == 2_504_000
    assert (link.rejected_states, link.resyncs) == (1, 1)
    for t_usec in (2_508_000, 2_512_000):  # and on as before
        send(bridge, link, odometry(bridge, t_usec, *hover))
        assert link.receive_state(2.0).time_usec == t_usec
    # two old states in a row, as a replay would send them: never believed again
    send(bridge, link, odometry(bridge, 1_004_000, *hover))
    send(bridge, link, odometry(bridge, 1_008_000, *hover))
    send(bridge, link, odometry(bridge, 2_516_000, *hover))
    assert link.receive_state(2.0).time_usec == 2_516_000
    assert (link.rejected_states, link.resyncs) == (3, 1)
    assert link.counters()["resyncs"] == 1


def test_a_bridge_that_sends_only_unbelievable_states_is_not_called_silent(pair):
    """A tumbling vehicle (body rates beyond MAX_RATE_RAD_S) sends states the controller will
    not fly on: the link gives up saying so, not that the bridge went quiet."""
    bridge, link = pair
    for k in range(3):
        send(bridge, link, odometry(bridge, 4000 * (k + 1), (0, 0, -2), (1, 0, 0, 0),
                                    (0, 0, 0), (0.0, 150.0, 0.0)))
    with pytest.raises(LinkLost, match=r"no usable state .* 3 states refused"):
        link.receive_state(0.3)
    with pytest.raises(LinkLost, match="has been silent for 0.2 s"):  # now it is quiet
        link.receive_state(0.2)


def test_a_vehicle_that_stays_beyond_the_envelope_is_lost_not_silent():
    """Every state refused as implausible for envelope_timeout_s, none accepted: the link
    calls the vehicle lost and says which bound, at once rather than at the peer timeout.
    In lockstep the bridge resends the state it cannot get past every 0.2 s."""
    bridge = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    link = HilMavlinkLink(bridge.address, envelope_timeout_s=0.3)
    try:
        send(bridge, link, odometry(bridge, 4000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0),
                                    (0, 0, 0)))
        assert link.receive_state(1.0).time_usec == 4000
        tumbling = odometry(bridge, 8000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0),
                            (0.0, 150.0, 0.0))
        send(bridge, link, tumbling)
        with pytest.raises(VehicleLost, match=r"at t = 0.008 s: body rate q = 150 rad/s, "
                                              r"beyond \+-100 rad/s; every state since"):
            for _ in range(20):  # resends, as the bridge sends them
                send(bridge, link, tumbling)
                try:
                    link.receive_state(0.1)
                except LinkLost:
                    pass
    finally:
        link.close()
        bridge.close()


def test_a_stalled_bridge_after_one_refused_state_is_silent_not_a_lost_vehicle(pair):
    """Lockstep: one implausible datagram (junk, or a state the vehicle left at once), then
    the bridge stalls for longer than envelope_timeout_s. The silence is no refusal: the
    link waits, and flies on when the bridge resumes."""
    bridge, link = pair
    hover = ((0, 0, -2), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0))
    send(bridge, link, odometry(bridge, 4000, *hover))
    assert link.receive_state(1.0).time_usec == 4000
    send(bridge, link, odometry(bridge, 8000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0),
                                (0.0, 150.0, 0.0)))
    resume = threading.Timer(1.5 * link.envelope_timeout_s,
                             lambda: send(bridge, link, odometry(bridge, 8000, *hover)))
    resume.start()
    try:
        assert link.receive_state(5.0).time_usec == 8000
    finally:
        resume.cancel()
        resume.join()
    assert link.rejected_states == 1


def test_refused_states_after_a_stall_start_the_envelope_s_count_over(pair):
    """A refused state, a stall, then refused states again: the time counted is that of the
    refusals after the stall, never the stall's."""
    bridge, link = pair
    send(bridge, link, odometry(bridge, 4000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0),
                                (0, 0, 0)))
    assert link.receive_state(1.0).time_usec == 4000
    tumbling = odometry(bridge, 8000, (0, 0, -2), (1, 0, 0, 0), (0, 0, 0), (0.0, 150.0, 0.0))
    send(bridge, link, tumbling)
    with pytest.raises(LinkLost, match="1 states refused"):
        link.receive_state(1.2 * link.envelope_timeout_s)  # the stall
    send(bridge, link, tumbling)  # the bridge resends: the count starts here
    with pytest.raises(LinkLost, match="1 states refused"):
        link.receive_state(0.2)
    with pytest.raises(VehicleLost, match="every state since was refused"):
        for _ in range(40):  # then resends every 0.1 s, 4 s at most
            send(bridge, link, tumbling)
            try:
                link.receive_state(0.1)
            except LinkLost:
                pass


@pytest.mark.parametrize("pos, vel, quat, rates, words", [
    ((0, 0, 2e6), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), "position z = 2e+06 m, beyond +-1e+06 m"),
    ((0, 0, 0), (0, math.nan, 0), (1, 0, 0, 0), (0, 0, 0), "velocity y is nan"),
    ((0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, -101), "body rate r = -101 rad/s"),
    ((0, 0, 0), (0, 0, 0), (2, 0, 0, 0), (0, 0, 0), "quaternion norm^2 = 4, outside 0.9..1.1"),
    ((0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), ""),
])
def test_implausibility_names_the_bound_plausible_refuses(pos, vel, quat, rates, words):
    assert implausibility(pos, vel, quat, rates).startswith(words)
    assert plausible(pos, vel, quat, rates) == (words == "")


@pytest.mark.parametrize("seed", range(5))
def test_rotate_frd_to_ned_agrees_with_scipy(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4) * 3.0  # not normalised: the function normalises
    v = rng.normal(size=3)
    expected = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(v)  # scalar last
    assert rotate_frd_to_ned(q, v) == pytest.approx(expected.tolist(), abs=1e-12)
    with pytest.raises(ValueError, match="non-zero"):
        rotate_frd_to_ned((0, 0, 0, 0), v)


def test_the_bridge_sends_the_plant_truth_as_odometry():
    """`JsbsimQuad.truth` is `state()`'s numbers in ODOMETRY's wire order, and the tail
    says NED for both pose and velocity."""
    with JsbsimQuad() as plant:
        for _ in range(50):
            plant.step([0.6, 0.5, 0.55, 0.5])
        s = plant.state()
        assert plant.truth() == (*s.position_ned_m.tolist(), *s.quaternion_wxyz.tolist(),
                                 *s.velocity_ned_m_s.tolist(), *s.body_rate_frd_rad_s.tolist())
    # after the 13 values: 2 x 21 covariances (unknown: NaN first), then the two frames
    assert ODOMETRY_TAIL[42:44] == (NED, NED) and math.isnan(ODOMETRY_TAIL[0])


@pytest.mark.parametrize("index", range(13))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e7])
def test_one_bad_value_makes_a_state_implausible(index, bad):
    good = [0.1, -0.2, -2.0, 0.1, 0.2, -0.3, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.03]
    assert plausible(good[0:3], good[3:6], good[6:10], good[10:13])
    v = list(good)
    v[index] = bad
    assert not plausible(v[0:3], v[3:6], v[6:10], v[10:13])


def test_truth_follows_every_step_and_reset():
    """truth() and state() share one reading per step: never a stale one."""
    with JsbsimQuad() as plant:
        start = plant.truth()
        for _ in range(3):
            before = plant.truth()
            plant.step([0.7, 0.7, 0.7, 0.7])
            assert plant.truth() != before
            assert plant.state().velocity_ned_m_s.tolist() == list(plant.truth()[7:10])
        moved = plant.truth()
        plant.reset()  # JSBSim's re-initialisation leaves ~1e-10 m of round-off, not a move
        assert plant.truth() == pytest.approx(start, abs=1e-9)
        assert plant.truth() != pytest.approx(moved, abs=1e-6)


def test_state_values_are_plant_states_fields_in_order():
    """The bridge logs and sends JsbsimQuad.state_values' 30 floats: PlantState's fields in
    order with each array spread out, the same numbers as state(), and truth()'s 13."""
    with JsbsimQuad() as plant:
        for _ in range(3):
            plant.step([0.7, 0.72, 0.7, 0.68])
            values = plant.state_values()
            state = plant.state()
            flat: list[float] = []
            for name in PlantState._fields:
                x = getattr(state, name)
                flat += x.tolist() if isinstance(x, np.ndarray) else [x]
            assert len(values) == 30 and all(type(v) is float for v in values)
            assert list(values) == flat
            for name, where in STATE_VALUES.items():  # the layout the bridge indexes by
                x = getattr(state, name)
                got = values[where]
                assert (list(got) if isinstance(where, slice) else [got]) == \
                    (x.tolist() if isinstance(x, np.ndarray) else [x])
            n, e, d, qw, qx, qy, qz, vn, ve, vd, p, q, r = plant.truth()
            assert (n, e, d) == values[1:4] and (vn, ve, vd) == values[4:7]
            assert (qw, qx, qy, qz) == values[10:14] and (p, q, r) == values[14:17]
