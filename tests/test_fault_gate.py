"""The fault gate (sitl.gcs): every FLT_* parameter and MAV_CMD_INJECT_FAILURE from a ground
station passes SYS_FAILURE_EN and the range checks, is answered with what the bridge holds,
says when it replaces a fault, and leaves the work of a tick within the cap of held faults.

The ground station's messages are real MAVLink frames, packed by a ground station's
MAVLink and decoded as the bridge decodes them; the vehicle is the JSBSim one."""

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sitl.bridge_log import BridgeCounters
from sitl.faults import Fault
from sitl.gcs import GroundStation
from sitl.vehicle import SimulatedVehicle

CAP = 16  # the faults a bridge holds at once (docs/mavlink.md, "Fault injection")
ADDR = ("127.0.0.1", 14550)


class Link:
    """What GroundStation sends: the frames, decoded again."""

    def __init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.sent: dict[str, list] = {}

    def send(self, msgs, addr=None) -> int:  # noqa: ANN001
        for m in msgs:
            m = self.mav.decode(bytearray(m.pack(self.mav)))
            self.sent.setdefault(m.get_type(), []).append(m)
        return 1

    def pack(self, msg) -> bytes:  # noqa: ANN001
        return msg.pack(self.mav)

    def send_frames(self, frames, addr=None) -> int:  # noqa: ANN001
        for f in frames:
            m = self.mav.decode(bytearray(f))
            self.sent.setdefault(m.get_type(), []).append(m)
        return 1

    def take(self, kind: str) -> list:
        return self.sent.pop(kind, [])


class Station:
    """A ground station talking to the bridge's GroundStation over frames."""

    def __init__(self, enabled: bool, faults=()) -> None:  # noqa: ANN001
        self.vehicle = SimulatedVehicle(faults=faults)
        self.link = Link()
        self.events: list[str] = []
        self.gcs = GroundStation(self.link, self.vehicle, BridgeCounters(), self.events.append,
                                 None, enabled)
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self._send(self.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS,
                                             mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def _send(self, msg) -> None:  # noqa: ANN001
        self.gcs.handle([self.mav.decode(bytearray(msg.pack(self.mav)))], ADDR)

    def param_set(self, name: str, value: float) -> float:
        """PARAM_SET; the value of the PARAM_VALUE that answers it (an INT32 decoded from its
        bytes, as PX4 encodes one)."""
        self._send(self.mav.param_set_encode(1, 1, name.encode(), value,
                                             mavlink2.MAV_PARAM_TYPE_REAL32))
        (pv,) = self.link.take("PARAM_VALUE")
        assert pv.param_id == name
        if pv.param_type == mavlink2.MAV_PARAM_TYPE_INT32:
            return struct.unpack("<i", struct.pack("<f", pv.param_value))[0]
        return pv.param_value

    def inject(self, ftype: int, motor: float, unit: float = 101) -> int:
        """MAV_CMD_INJECT_FAILURE; the result of the COMMAND_ACK that answers it."""
        self._send(self.mav.command_long_encode(1, 1, 420, 0, unit, ftype, motor, 0, 0, 0, 0))
        (ack,) = self.link.take("COMMAND_ACK")
        assert ack.command == 420
        return ack.result

    def texts(self) -> list[str]:
        return [m.text for m in self.link.take("STATUSTEXT")]

    def tick(self) -> None:
        self.vehicle.run_tick([0.5, 0.5, 0.5, 0.5], 4)

    def close(self) -> None:
        self.vehicle.close()


@pytest.fixture
def station():
    made: list[Station] = []

    def make(enabled: bool = True, faults=()) -> Station:  # noqa: ANN001
        made.append(Station(enabled, faults))
        return made[-1]

    yield make
    for s in made:
        s.close()


def test_fault_parameters_are_refused_while_failure_injection_is_off(station):
    gs = station(enabled=False)
    assert gs.param_set("FLT_M1_RHO", 0.5) == 1.0  # the value held: no fault
    assert gs.param_set("FLT_U2_BIAS", 0.3) == 0.0
    assert gs.param_set("FLT_INJ_RHO", 0.2) == pytest.approx(0.5)
    assert gs.vehicle.faults.faults == ()
    assert gs.texts() == ["param FLT_M1_RHO: refused: SYS_FAILURE_EN is 0",
                          "param FLT_U2_BIAS: refused: SYS_FAILURE_EN is 0",
                          "param FLT_INJ_RHO: refused: SYS_FAILURE_EN is 0"]
    assert gs.inject(5, 1) == mavlink2.MAV_RESULT_DENIED
    assert gs.texts() == ["cmd 420: SYS_FAILURE_EN is 0"]
    assert gs.param_set("SYS_FAILURE_EN", 1.0) == 1.0
    assert gs.param_set("FLT_M1_RHO", 0.5) == 0.5
    assert gs.vehicle.faults.faults == (Fault("motor1", "loss_of_effectiveness", 0.0, rho=0.5),)


def test_injection_sizes_and_commands_are_range_checked_with_a_reason(station):
    gs = station()
    assert gs.param_set("FLT_INJ_RHO", 1e30) == pytest.approx(0.5)  # refused: still 0.5
    assert gs.param_set("FLT_INJ_RHO", -0.1) == pytest.approx(0.5)
    texts = gs.texts()
    assert len(texts) == 2 and all("rho must be in [0, 1]" in t for t in texts), texts
    assert gs.param_set("FLT_INJ_RHO", 0.25) == 0.25
    assert gs.param_set("FLT_INJ_BIAS", math.inf) == pytest.approx(0.2)
    assert gs.texts() == ["param FLT_INJ_BIAS: value must be finite"]
    assert gs.inject(5, 7) == mavlink2.MAV_RESULT_DENIED  # no motor 7
    assert gs.inject(5, 1.5) == mavlink2.MAV_RESULT_DENIED  # not an instance
    assert gs.inject(3, 1) == mavlink2.MAV_RESULT_UNSUPPORTED  # GARBAGE
    assert gs.inject(5, 1, unit=100) == mavlink2.MAV_RESULT_UNSUPPORTED  # not a motor
    assert gs.texts() == ["cmd 420: no motor 7 (1-4, 0 = all)",
                          "cmd 420: params 1-3 must be integers",
                          "cmd 420: failure type 3 unsupported",
                          "cmd 420: failure unit 100 unsupported"]
    gs._send(gs.mav.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 10))  # NAV_TAKEOFF
    assert [a.result for a in gs.link.take("COMMAND_ACK")] == [mavlink2.MAV_RESULT_UNSUPPORTED]
    assert gs.texts() == []  # the ack says it: no STATUSTEXT for each unknown command
    assert gs.vehicle.faults.faults == ()
    assert gs.inject(5, 2) == mavlink2.MAV_RESULT_ACCEPTED  # SLOW with the rho held
    assert gs.vehicle.faults.faults == (Fault("motor2", "loss_of_effectiveness", 0.0,
                                              rho=0.25),)


def test_a_fault_replaced_on_a_motor_is_acknowledged(station):
    gs = station()
    assert gs.inject(5, 2) == mavlink2.MAV_RESULT_ACCEPTED  # SLOW, rho 0.5
    assert gs.texts() == []  # nothing replaced
    gs.tick()
    assert gs.inject(1, 2) == mavlink2.MAV_RESULT_ACCEPTED  # OFF replaces it, and says so
    assert gs.texts() == ["motor 2: fault replaced"]
    assert any("motor 2: fault replaced (motor2:loss_of_effectiveness(rho=0.5))" in e
               for e in gs.events)
    assert [f.kind for f in gs.vehicle.faults.faults] == ["off"]
    # a parameter's fault, replaced by a new value and then by an injection
    assert gs.param_set("FLT_M3_RHO", 0.6) == pytest.approx(0.6)
    assert gs.param_set("FLT_M3_RHO", 0.7) == pytest.approx(0.7)
    assert gs.texts() == ["FLT_M3_RHO: fault replaced"]
    gs.tick()
    assert gs.inject(4, 3) == mavlink2.MAV_RESULT_ACCEPTED  # WRONG on motor 3
    assert gs.texts() == ["motor 3: fault replaced"]
    assert "FLT_M3_RHO: fault replaced (motor3:loss_of_effectiveness(rho=0.6))" in gs.events
    gs._send(gs.mav.param_request_read_encode(1, 1, b"FLT_M3_RHO", -1))
    assert [m.param_value for m in gs.link.take("PARAM_VALUE")] == [1.0]  # ended: neutral
    gs.tick()
    assert gs.inject(0, 0) == mavlink2.MAV_RESULT_ACCEPTED  # OK on all: each ended, said
    assert gs.texts() == ["motor 2: fault ended", "motor 3: fault ended"]
    assert gs.events[-3:-1] == ["motor 2: fault ended (motor2:off)",
                                "motor 3: fault ended (motor3:bias(bias=0.2))"]
    gs.tick()
    assert gs.vehicle.faults.faults == ()


def test_thousands_of_param_sets_leave_the_tick_work_within_the_cap(station):
    """4,200 PARAM_SETs, ten between ticks: the faults the plant walks at each tick (what
    the injector holds) stay within the cap, and what is held is what the values say."""
    gs = station()
    names = [f"FLT_M{i}_RHO" for i in range(1, 5)] + ["FLT_U2_BIAS", "FLT_U3_DRIFT"]
    values = (0.5, 0.6, 0.7)
    held_most = 0
    for k in range(4200):
        name = names[k % len(names)]
        value = values[k % 3] if not name.startswith("FLT_U") else (k % 5) * 0.01
        assert gs.param_set(name, value) == pytest.approx(value, abs=1e-7)
        if k % 10 == 9:
            gs.tick()
            held_most = max(held_most, len(gs.vehicle.faults.faults))
    assert held_most <= len(names) <= CAP
    gs.tick()
    assert len(gs.vehicle.faults.faults) == sum(
        1 for n in names if gs.gcs.params.values[n] != (1.0 if n.endswith("RHO") else 0.0))


def test_a_fault_beyond_the_cap_is_refused_with_a_reason(station):
    gs = station()
    names = [f"FLT_{t}_{p}" for t in ("U1", "U2", "U3", "U4", "M1", "M2")
             for p in ("BIAS", "DRIFT", "RHO")]  # 18 parameters: 16 faults fit
    held = [gs.param_set(n, 0.5) for n in names]
    assert held == [0.5] * CAP + [0.0, 1.0]  # FLT_M2_DRIFT and FLT_M2_RHO refused
    assert gs.texts() == ["param FLT_M2_DRIFT: at most 16 faults at once",
                          "param FLT_M2_RHO: at most 16 faults at once"]
    assert len(gs.vehicle.faults.faults) == CAP
    assert gs.inject(1, 3) == mavlink2.MAV_RESULT_FAILED  # OFF on motor 3: no room
    assert gs.texts() == ["cmd 420: at most 16 faults at once"]
    assert len(gs.vehicle.faults.faults) == CAP  # nothing changed
    assert gs.param_set("FLT_U1_RHO", 0.9) == pytest.approx(0.9)  # a replacement fits
    gs.tick()
    assert gs.inject(1, 0) == mavlink2.MAV_RESULT_ACCEPTED  # 4 motor faults replace 4
    assert [f.kind for f in gs.vehicle.faults.faults[-4:]] == ["off"] * 4
    assert len(gs.vehicle.faults.faults) == CAP
    assert gs.param_set("FLT_M1_RHO", 0.8) == 1.0  # its fault ended with the OFF: no room
    assert gs.texts()[-1] == "param FLT_M1_RHO: at most 16 faults at once"


def test_an_ended_fault_is_forgotten(station):
    gs = station(faults=[Fault("motor1", "off", 0.0, end_s=0.008), Fault("motor2", "off", 0.0)])
    gs.tick()
    assert len(gs.vehicle.faults.faults) == 2
    gs.tick()  # from 0.004 s to 0.008 s
    gs.tick()  # the first apply at 0.008 s forgets the first fault
    assert gs.vehicle.faults.faults == (Fault("motor2", "off", 0.0),)


def test_a_mission_with_more_faults_than_a_bridge_holds_is_refused_by_its_key():
    from fosmc_link.experiment.spec import MissionError, mission_from_dict

    faults = [{"target": "motor1", "kind": "bias", "start_s": 0.1 * i, "end_s": 0.1 * i + 0.05,
               "bias": 0.01} for i in range(CAP + 1)]
    base = {"name": "many", "duration_s": 2.0,
            "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 2.0]}}
    assert len(mission_from_dict({**base, "faults": faults[:CAP]}).faults) == CAP
    with pytest.raises(MissionError, match=r"many.toml: key 'faults' holds 17 faults; at most 16 "
                                           r"faults at once"):
        mission_from_dict({**base, "faults": faults}, "many.toml")


def test_the_injector_refuses_a_fault_beyond_the_cap_with_the_gates_text(tmp_path):
    """The injector refuses, in the words the ground station and the mission use; the
    bridge's config refuses a fault list beyond the cap before any vehicle is built, naming
    the file and the key, and the bridge exits 2 on that one line."""
    import json
    import subprocess
    import sys

    from sitl.aircraft import load_params
    from sitl.fault_injector import FaultInjector
    from sitl.faults import FaultError

    faults = [Fault("motor1", "bias", 0.1 * i, bias=0.01) for i in range(CAP + 1)]
    assert len(FaultInjector(load_params(), faults[:CAP]).faults) == CAP
    with pytest.raises(FaultError, match=r"^at most 16 faults at once; motor1:bias\(bias=0.01\) "
                                         r"refused$"):
        FaultInjector(load_params(), faults)
    config = tmp_path / "sim.json"
    config.write_text(json.dumps({
        "sim_bind": ["127.0.0.1", 0], "gcs_bind": ["127.0.0.1", 0], "gcs_target": None,
        "faults": [{"target": "motor1", "kind": "bias", "start_s": 0.1 * i, "bias": 0.01}
                   for i in range(CAP + 1)]}))
    run = subprocess.run([sys.executable, "-m", "sitl.bridge", "--config", str(config)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        f"fosmc-sitl: error: {config}: key 'faults' holds 17 faults; at most 16 faults at once"]
