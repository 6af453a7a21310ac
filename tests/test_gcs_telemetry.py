"""The ground station's streams (sitl.gcs_telemetry) on the JSBSim vehicle: message intervals
that change, stop and come back, the landed state from where the feet are, SYS_STATUS's
motor health under a fault, and TIMESYNC in simulation time. Frames are real MAVLink,
decoded again as a ground station decodes them."""

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_fault_gate import ADDR, Link

from sitl.bridge_log import BridgeCounters
from sitl.faults import Fault
from sitl.gcs import GroundStation
from sitl.gcs_telemetry import MOTORS
from sitl.plant import InitialState
from sitl.vehicle import SimulatedVehicle

TICK_S = 0.004  # 250 Hz, 4 physics steps of 1 ms


class Station:
    def __init__(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle
        self.link = Link()
        self.gcs = GroundStation(self.link, vehicle, BridgeCounters(), lambda text: None,
                                 ADDR, True)
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, msg) -> None:  # noqa: ANN001
        self.gcs.handle([self.mav.decode(bytearray(msg.pack(self.mav)))], ADDR)

    def command(self, cmd: int, *params: float) -> int:
        p = (list(params) + [0.0] * 7)[:7]
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        (ack,) = self.link.take("COMMAND_ACK")
        return ack.result

    def fly(self, seconds: float, armed: bool = True) -> None:
        """Ticks of the vehicle with its telemetry, motors at hover."""
        for _ in range(round(seconds / TICK_S)):
            self.vehicle.run_tick([0.51] * 4, 4)
            self.gcs.send_telemetry(self.vehicle.plant.state_values(), (0.51,) * 4, armed)


@pytest.fixture
def station():
    made = []

    def make(**kw) -> Station:  # noqa: ANN003
        made.append(Station(SimulatedVehicle(**kw)))
        return made[-1]

    yield make
    for s in made:
        s.vehicle.close()


def test_message_intervals_change_stop_and_come_back(station):
    st = station()
    st.fly(1.0)
    assert len(st.link.take("ATTITUDE")) == pytest.approx(50, abs=1)  # 50 Hz by default
    assert st.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                      mavlink2.MAVLINK_MSG_ID_ATTITUDE, 100_000) == mavlink2.MAV_RESULT_ACCEPTED
    st.fly(1.0)
    assert len(st.link.take("ATTITUDE")) == pytest.approx(10, abs=1)
    st.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_ATTITUDE, -1)
    st.link.sent.clear()
    st.fly(1.0)
    assert st.link.take("ATTITUDE") == []  # stopped
    assert len(st.link.take("HEARTBEAT")) == 1  # the rest goes on
    st.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_ATTITUDE, 0)
    st.fly(1.0)
    assert len(st.link.take("ATTITUDE")) == pytest.approx(50, abs=1)  # its default again
    st.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT)
    (gps,) = st.link.take("GPS_RAW_INT")[-1:]
    assert gps.fix_type == mavlink2.GPS_FIX_TYPE_3D_FIX and gps.time_usec == 4_000_000


def test_the_landed_state_follows_the_feet(station):
    on_ground = station(initial=InitialState(on_ground=True))
    on_ground.fly(0.5, armed=False)
    (ess,) = on_ground.link.take("EXTENDED_SYS_STATE")
    assert ess.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
    aloft = station(initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)))
    aloft.fly(0.5)
    (ess,) = aloft.link.take("EXTENDED_SYS_STATE")
    assert ess.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR


def test_sys_status_says_a_motor_fault_and_the_controls_armed(station):
    st = station(initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)),
                 faults=[Fault("motor2", "off", 0.5)])
    st.fly(0.2)
    (before,) = st.link.take("SYS_STATUS")
    assert before.onboard_control_sensors_health & MOTORS
    assert before.onboard_control_sensors_enabled & MOTORS  # armed
    st.fly(1.0)
    (after,) = st.link.take("SYS_STATUS")
    assert not after.onboard_control_sensors_health & MOTORS  # motor 2 is off
    st.fly(1.0, armed=False)
    (disarmed,) = st.link.take("SYS_STATUS")
    assert not disarmed.onboard_control_sensors_enabled & MOTORS


def test_timesync_answers_in_simulation_time(station):
    st = station(initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)))
    st.fly(0.5)
    st.send(st.mav.timesync_encode(0, 987))
    (ts,) = st.link.take("TIMESYNC")
    assert (ts.tc1, ts.ts1) == (500_000_000, 987)
    st.send(st.mav.timesync_encode(5, 987))  # an answer, not a request: not answered
    assert st.link.take("TIMESYNC") == []


def test_a_requested_message_is_of_the_vehicle_now_without_a_peer(station):
    st = station(initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)))
    st.gcs.target, st.gcs.peers = None, ()  # nobody to stream to: no HEARTBEAT heard either
    for t_ms in (100, 500):
        st.fly(t_ms / 1000 - st.vehicle.t_s)
        st.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_ATTITUDE)
        (att,) = st.link.take("ATTITUDE")
        assert att.time_boot_ms == t_ms
