"""fosmc_link.protocol.mavlink_udp helpers that are not about frames (those are in test_wire.py)."""

import io
import sys
import tempfile
import time

import numpy as np
import pytest
from patience import patience_s
from pymavlink import mavutil

from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint, peak_rss_mib


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_rss_follows_this_process_memory():
    before = peak_rss_mib()
    assert before is not None and 5.0 < before < 100_000.0
    block = np.ones(64 * 1024 * 1024 // 8)  # 64 MiB, touched
    after = peak_rss_mib()
    assert after >= before and after >= 60.0
    del block


def test_a_deferred_receive_is_logged_before_the_next_send():
    """The bridge writes an actuator frame's tlog record after answering it, in order."""
    tlog = io.BytesIO()
    clock = [1000]
    a = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1, tlog=tlog,
                        clock_usec=lambda: clock[0])
    b = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    a.defer_received_log = True
    heartbeat = [b.mav.heartbeat_encode(18, 8, 0, 0, 4)]
    try:
        b.send(heartbeat, a.address)
        msgs, addr = a.receive(2.0)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
        assert tlog.getvalue() == b""  # held
        clock[0] = 5000
        a.send([a.mav.system_time_encode(0, 0)], addr)
        stamps = [m._timestamp for m in tlog_messages(tlog.getvalue())]
        assert stamps == [1000e-6, 5000e-6]  # the receive, then the send
        b.send(heartbeat, a.address)
        a.receive(2.0)
        a.close()  # what is still held is written at close
        assert len(tlog_messages(tlog.getvalue())) == 3
    finally:
        b.close()


def tlog_messages(data: bytes) -> list:
    with tempfile.NamedTemporaryFile(suffix=".tlog") as fh:
        fh.write(data)
        fh.flush()
        log = mavutil.mavlink_connection(fh.name)
        out = []
        while (m := log.recv_match()) is not None:
            out.append(m)
        return out


def test_polling_yields_and_still_takes_a_late_datagram(monkeypatch):
    """receive() with spin_s polls, yields the CPU between polls after SPIN_PATIENCE_S, and
    takes a datagram that arrives during the polling, without waiting in select."""
    import threading

    from fosmc_link.protocol import mavlink_udp as link

    yields = []
    monkeypatch.setattr(link, "_sched_yield", lambda: yields.append(1))
    monkeypatch.setattr(link.select, "select", lambda *a: pytest.fail("should not block"))
    a = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    b = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    a.spin_s = 1.0
    try:
        later = threading.Timer(0.02, lambda: b.send([b.mav.heartbeat_encode(18, 8, 0, 0, 4)],
                                                     a.address))
        later.start()
        msgs, addr = a.receive(5.0)
        later.join()
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and addr == b.address
        assert yields  # 20 ms of polling is past the patience: it yielded
        # a datagram already waiting is taken at the first poll, before any yield
        yields.clear()
        b.send([b.mav.heartbeat_encode(18, 8, 0, 0, 4)], a.address)
        time.sleep(0.01)
        msgs, _ = a.receive(5.0)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and not yields
    finally:
        a.close()
        b.close()


def test_polling_stops_for_a_peer_on_the_wall_clock_and_resumes_in_lockstep(monkeypatch):
    """After a wait longer than spin_s (a peer on the wall clock, as a real-time bridge or an
    autopilot is) the next receive blocks in select at once instead of polling for spin_s;
    a wait shorter than spin_s turns polling on again. spin_s is 20 ms here, with waits of
    60 ms and 1 ms, so that a busy machine's timer threads cannot blur the two."""
    import threading

    a = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=1)
    b = MavlinkEndpoint(("127.0.0.1", 0), system_id=1, component_id=191)
    a.spin_s = 0.020
    polls = []
    looked = threading.Event()  # the receive's first look at the socket
    receive_now = a._receive_now

    def counted():  # noqa: ANN202 - _receive_now's own result
        polls.append(1)
        looked.set()
        return receive_now()

    monkeypatch.setattr(a, "_receive_now", counted)
    beat = [b.mav.heartbeat_encode(18, 8, 0, 0, 4)]

    def paced(n: int, period_s: float) -> list[int]:
        """Polls per receive while b answers period_s after the receive's first look (not
        after a timer started before it: on a busy machine the datagram could then be
        waiting before the first look, which tells nothing of the pace)."""
        counts = []
        for _ in range(n):
            polls.clear()
            looked.clear()

            def answer() -> None:
                if looked.wait(patience_s(5.0)):
                    time.sleep(period_s)
                    b.send(beat, a.address)

            sender = threading.Thread(target=answer)
            sender.start()
            msgs, _ = a.receive(patience_s(5.0))
            sender.join()
            assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
            counts.append(len(polls))
        return counts

    try:
        slow = paced(4, 0.060)
        assert slow[0] > 10  # the first wait polls for its 20 ms, then blocks
        assert slow[1:] == [2, 2, 2]  # then each wait blocks at once: a look, select, a read
        assert not a._polling_pays
        b.send(beat, a.address)  # a datagram already waiting tells nothing of the pace
        time.sleep(0.005)
        polls.clear()
        a.receive(5.0)
        assert polls == [1] and not a._polling_pays
        fast = paced(3, 0.001)  # lockstep again: answers within 20 ms
        assert fast[0] == 2 and a._polling_pays
        assert any(c > 2 for c in fast[1:])  # polling again: several polls per wait
    finally:
        a.close()
        b.close()
