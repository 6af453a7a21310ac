"""The bridge's ground-station microservices: telemetry, parameters and commands.

To ground stations (`gcs_target`, and up to `MAX_PEERS` that sent a HEARTBEAT, each until
`PEER_SILENCE_S` of silence; the most silent makes room for a new one): HEARTBEAT,
SYS_STATUS, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ACTUATOR_OUTPUT_STATUS
(motors after faults) at `GCS_PERIODS_S` in simulation time, and STATUSTEXT. From them:
PARAM_REQUEST_LIST/READ and PARAM_SET (answered with PARAM_VALUE), and COMMAND_LONG
MAV_CMD_INJECT_FAILURE (answered with COMMAND_ACK, gated by SYS_FAILURE_EN).

The fault parameters and failure types come from `sitl.faults.FAULT_KIND_TABLE`: a kind
with a `param` gets FLT_<T>_<param>, one with a `failure` answers that FAILURE_TYPE.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import BRIDGE_SYSTEM_ID
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters, say
from sitl.fault_injector import MAX_FAULTS
from sitl.faults import FAULT_KIND_TABLE, Fault, FaultError
from sitl.state import plant_state_from_values
from sitl.status import centidegrees, heartbeat
from sitl.vehicle import SimulatedVehicle

Address = tuple[str, int]
FAILURE_UNIT_MOTOR = 101  # FAILURE_UNIT_SYSTEM_MOTOR
MAV_CMD_INJECT_FAILURE = 420
#: FAILURE_TYPE -> the fault kind that realises it on a motor (0 = OK: none, faults end)
_FAILURE_KINDS = {k.failure[0]: name for name, k in FAULT_KIND_TABLE.items() if k.failure}
#: FAILURE_TYPE -> its name, as the events say (docs/mavlink.md)
FAILURE_TYPES = dict(sorted({0: "ok", **{k.failure[0]: k.failure[1]
                                         for k in FAULT_KIND_TABLE.values() if k.failure}}
                            .items()))
GCS_PERIODS_S = {  # ground-station message periods, in simulation time
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 0.02, "LOCAL_POSITION_NED": 1 / 30,
    "GLOBAL_POSITION_INT": 0.1, "ACTUATOR_OUTPUT_STATUS": 0.1,
}
_FAULT_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Fault)}
MAX_PEERS = 8  # ground stations heard (gcs_target aside): telemetry is sent to each
PEER_SILENCE_S = 5.0  # wall time without a message after which a ground station is dropped


def targets_us(m: Any) -> bool:
    """A command or PARAM_SET addressed to the bridge (or to every system)."""
    return m.target_system in (0, BRIDGE_SYSTEM_ID)


def ack(link: MavlinkEndpoint, m: Any, result: int, addr: Address) -> None:
    """COMMAND_ACK of command `m` with `result`, to its sender over `link`."""
    link.send([link.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(),
                                           m.get_srcComponent())], addr)


def _param_id(m: Any) -> str:
    return (m.param_id if isinstance(m.param_id, str) else m.param_id.decode()).rstrip("\x00")


class FaultParameters:
    """MAVLink parameters that inject faults (so `param set` in MAVProxy does it), and the
    one gate every fault from a ground station passes.

    FLT_<T>_RHO, FLT_<T>_BIAS, FLT_<T>_DRIFT for T in M1..M4 (motors) and U1..U4
    (virtual channels): setting one to a non-neutral value starts that fault now
    (replacing the previous parameter fault of that kind on T, which `note` says); the
    neutral value (1, 0, 0) ends it. FLT_INJ_RHO and FLT_INJ_BIAS size the SLOW and
    WRONG failure types. Every FLT_* parameter and MAV_CMD_INJECT_FAILURE is refused
    while SYS_FAILURE_EN is 0; a value is checked as the `Fault` it gives (rho in [0, 1],
    finite numbers, a stuck motor's u in [0, 1]), and a fault beyond the injector's
    MAX_FAULTS is refused. `note` gets each fault replaced or ended by another.
    """

    #: parameter suffix -> (fault kind, the Fault field it sets, that field's neutral value)
    KINDS = {k.param: (name, k.params[0], _FAULT_DEFAULTS[k.params[0]])
             for name, k in FAULT_KIND_TABLE.items() if k.param is not None}

    def __init__(self, vehicle: SimulatedVehicle, failure_enabled: bool,
                 note: Callable[[str, str], None] | None = None) -> None:
        self.vehicle = vehicle
        #: (what happened, e.g. "motor 2: fault replaced"; the faults it was about)
        self.note = note if note is not None else (lambda text, detail: None)
        self.values: dict[str, float] = {"SYS_FAILURE_EN": 1.0 if failure_enabled else 0.0}
        for k in FAULT_KIND_TABLE.values():
            if k.inject is not None:
                self.values[f"FLT_INJ_{k.param}"] = k.inject
        for t in ("M1", "M2", "M3", "M4", "U1", "U2", "U3", "U4"):
            for k, (_, _, neutral) in self.KINDS.items():
                self.values[f"FLT_{t}_{k}"] = neutral
        self._active: dict[str, Fault] = {}

    @staticmethod
    def target_name(t: str) -> str:
        return f"motor{t[1]}" if t[0] == "M" else t

    @property
    def enabled(self) -> bool:
        """SYS_FAILURE_EN is 1: ground stations may inject faults."""
        return self.values["SYS_FAILURE_EN"] == 1.0

    def set(self, name: str, value: float, t_s: float) -> str | None:
        """Apply a PARAM_SET; returns an error text, or None when accepted. A refused value
        leaves the parameter (and its fault) as it was."""
        if name not in self.values:
            return f"unknown parameter {name}"
        if not math.isfinite(value):
            return "value must be finite"
        if name == "SYS_FAILURE_EN":
            if value not in (0.0, 1.0):
                return "SYS_FAILURE_EN must be 0 or 1"
        elif not self.enabled:
            return "refused: SYS_FAILURE_EN is 0"
        else:
            error = self._set_size(name, value) if name.startswith("FLT_INJ_") \
                else self._set_fault(name, value, t_s)
            if error is not None:
                return error
        self.values[name] = float(value)
        return None

    def _set_size(self, name: str, value: float) -> str | None:
        """FLT_INJ_<param>: checked as the motor fault it will size."""
        kind = next(n for n, k in FAULT_KIND_TABLE.items() if f"FLT_INJ_{k.param}" == name)
        try:
            Fault("motor1", kind, 0.0, **{FAULT_KIND_TABLE[kind].params[0]: value})
        except FaultError as exc:
            return str(exc)
        return None

    def _set_fault(self, name: str, value: float, t_s: float) -> str | None:
        _, t, k = name.split("_")
        kind, attr, neutral = self.KINDS[k]
        fault = None
        if value != neutral:
            try:
                fault = Fault(self.target_name(t), kind, t_s, **{attr: value})
            except FaultError as exc:
                return str(exc)
        faults = self.vehicle.faults
        old = self._active.get(name)
        if fault is not None and old is None and len(faults.faults) >= MAX_FAULTS:
            faults.forget_ended(t_s)  # the ones over by now do not count
            if len(faults.faults) >= MAX_FAULTS:
                return f"{MAX_FAULTS} faults held already"
        if old is not None:
            del self._active[name]
            faults.end(old, t_s)
            faults.forget_ended(t_s)
            if fault is not None:
                self.note(f"{name}: fault replaced", old.label())
        if fault is not None:
            faults.add(fault)
            self._active[name] = fault
        return None

    def inject(self, ftype: int, motors: Sequence[int], t_s: float) -> str | None:
        """MAV_CMD_INJECT_FAILURE of FAILURE_TYPE `ftype` on `motors` (1..4) at `t_s`: every
        fault on each ends (`note` says so for a motor that had one running, and its FLT_M*
        parameters go back to neutral), then the type's kind starts (sized by
        FLT_INJ_<param>). Returns an error text, with nothing changed, when the new faults
        would be more than MAX_FAULTS."""
        name = _FAILURE_KINDS.get(ftype)
        kind = FAULT_KIND_TABLE[name] if name is not None else None
        size = {} if kind is None or kind.inject is None else \
            {kind.params[0]: self.values[f"FLT_INJ_{kind.param}"]}
        faults = self.vehicle.faults
        targets = {f"motor{i}" for i in motors}
        if name is not None:
            kept = sum(1 for f in faults.faults
                       if f.target not in targets and (f.end_s is None or f.end_s > t_s))
            if kept + len(targets) > MAX_FAULTS:
                return f"{MAX_FAULTS} faults held already"
        for i in motors:
            target = f"motor{i}"
            running = [f.label() for f in faults.faults if f.target == target and f.active(t_s)]
            faults.clear(target, t_s)
            for p in [p for p in self._active if p.startswith(f"FLT_M{i}_")]:
                del self._active[p]
                self.values[p] = self.KINDS[p.split("_")[2]][2]
            if running:
                self.note(f"motor {i}: fault {'replaced' if name else 'ended'}",
                          ", ".join(running))
        faults.forget_ended(t_s)
        if name is not None:
            for i in motors:
                faults.add(Fault(f"motor{i}", name, t_s, **size))
        return None


class GroundStation:
    """The ground-station socket's services; events go to `event` (the bridge's log)."""

    def __init__(self, link: MavlinkEndpoint, vehicle: SimulatedVehicle,
                 counters: BridgeCounters, event: Callable[[str], None],
                 target: Address | None, failure_enabled: bool) -> None:
        self.link = link
        self.vehicle = vehicle
        self.counters = counters
        self.event = event
        self.target = target
        #: the ground stations heard, by the wall time (monotonic) each last sent a message
        self.heard: dict[Address, float] = {}
        self.peers: tuple[Address, ...] = () if target is None else (target,)
        self.params = FaultParameters(vehicle, failure_enabled, self._note)
        self._next = dict.fromkeys(GCS_PERIODS_S, 0.0)

    def heartbeat_now(self) -> None:
        """Send HEARTBEAT with the next telemetry, whatever its period says."""
        self._next["HEARTBEAT"] = 0.0

    # -- telemetry ---------------------------------------------------------------
    def send_telemetry(self, v: tuple[float, ...], motors_out: Sequence[float],
                       armed: bool) -> None:
        """Telemetry that is due at the state `v` (JsbsimQuad.state_values' floats), with the
        motors after faults and whether the motors run (armed, no failsafe)."""
        if not self.peers:
            return
        t = v[0]
        due = [k for k, nxt in self._next.items() if t + 1e-9 >= nxt]
        if not due:
            return
        s = plant_state_from_values(v)
        msgs = []
        for k in due:
            self._next[k] += GCS_PERIODS_S[k]
            msgs.append(self._encode(k, t, s, motors_out, armed))
        self._send_to_peers(msgs)

    def _send_to_peers(self, msgs: list) -> None:
        """Pack `msgs` once and send the frames to every ground station still heard."""
        if self.heard:
            self._forget_silent(time.monotonic())
        if not self.peers:
            return
        frames = [self.link.pack(m) for m in msgs]
        for peer in self.peers:
            self.link.send_frames(frames, peer)

    def _forget_silent(self, now: float) -> None:
        silent = [a for a, last in self.heard.items() if now - last > PEER_SILENCE_S]
        for addr in silent:
            del self.heard[addr]
        if silent:
            self._update_peers()

    def _hear(self, addr: Address) -> None:
        """A message from `addr`: a new ground station once it sent a HEARTBEAT (the most
        silent one makes room when MAX_PEERS are heard), or a known one heard again."""
        if addr == self.target:  # always a peer
            return
        if addr not in self.heard:
            if len(self.heard) >= MAX_PEERS:
                del self.heard[min(self.heard, key=self.heard.__getitem__)]
            say(f"ground station at {addr[0]}:{addr[1]}")
        self.heard[addr] = time.monotonic()
        self._update_peers()

    def _update_peers(self) -> None:
        target = () if self.target is None else (self.target,)
        self.peers = (*target, *self.heard)

    def _encode(self, k: str, t: float, s: Any, motors_out: Sequence[float],
                armed: bool) -> Any:
        """Telemetry message `k` at `t` (s) of the PlantState `s`."""
        mav = self.link.mav
        t_ms = round(t * 1000)
        if k == "HEARTBEAT":
            return heartbeat(mav, armed)
        if k == "SYS_STATUS":
            sensors = 0x20 | 0x8 | 0x1  # gps, absolute pressure, 3d gyro
            return mav.sys_status_encode(sensors, sensors, sensors, 0, 12000, -1, -1,
                                         0, 0, 0, 0, 0, 0)
        if k == "ATTITUDE":
            return mav.attitude_encode(t_ms, *s.euler_frd_rad, *s.body_rate_frd_rad_s)
        if k == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(t_ms, *s.position_ned_m, *s.velocity_ned_m_s)
        if k == "GLOBAL_POSITION_INT":
            hdg = centidegrees(math.degrees(s.euler_frd_rad[2]))  # 0..35999
            return mav.global_position_int_encode(
                t_ms, round(s.latitude_deg * 1e7), round(s.longitude_deg * 1e7),
                round(s.altitude_m * 1000), round(-s.position_ned_m[2] * 1000),
                *(max(-32767, min(32767, round(c * 100))) for c in s.velocity_ned_m_s), hdg)
        # ACTUATOR_OUTPUT_STATUS
        out = [float(x) for x in motors_out] + [0.0] * 28
        return mav.actuator_output_status_encode(round(t * 1e6), 0b1111, out)

    def statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        self._send_to_peers([self.link.mav.statustext_encode(severity, text.encode()[:50])])

    # -- from ground stations ----------------------------------------------------
    def handle(self, msgs: list, addr: Address) -> None:
        for m in msgs:
            try:
                self._handle_message(m, addr)
            except (ValueError, TypeError, OverflowError, UnicodeDecodeError, AttributeError):
                self.counters.malformed_messages += 1

    def _handle_message(self, m: Any, addr: Address) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT" or addr in self.heard:
            self._hear(addr)
        if kind == "HEARTBEAT":
            return
        if kind == "PARAM_REQUEST_LIST":
            self._send_params(addr)
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            self._send_params(addr, only=name.rstrip("\x00"), index=m.param_index)
        elif kind == "PARAM_SET":
            self._param_set(m, addr)
        elif kind == "COMMAND_LONG":
            self._command(m, addr)
        else:
            self.counters.unknown_messages += 1

    def _send_params(self, addr: Address, only: str | None = None, index: int = -1) -> None:
        values = self.params.values
        names = list(values)
        msgs = []
        for i, name in enumerate(names):
            if only is not None and name != only and not (only == "" and i == index):
                continue
            msgs.append(self.link.mav.param_value_encode(
                name.encode(), values[name], mavlink2.MAV_PARAM_TYPE_REAL32, len(names), i))
        for start in range(0, len(msgs), 8):  # a few per datagram
            self.link.send(msgs[start:start + 8], addr)

    def _note(self, text: str, detail: str) -> None:
        """A fault replaced or ended by another: the bridge's log (with the faults it was
        about) and the ground stations."""
        self.event(f"{text} ({detail})")
        self.statustext(text, mavlink2.MAV_SEVERITY_WARNING)

    def _param_set(self, m: Any, addr: Address) -> None:
        """PARAM_SET through the fault gate: PARAM_VALUE with the value held (the old one if
        refused, with a STATUSTEXT of why)."""
        if not targets_us(m):
            self.counters.wrong_system += 1
            return
        name = _param_id(m)
        error = self.params.set(name, float(m.param_value), self.vehicle.t_s)
        self.counters.params_set += 1
        if error:
            self.event(f"PARAM_SET {name} refused: {error}")
            self.statustext(f"param {name}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
        else:
            self.event(f"PARAM_SET {name} = {float(m.param_value):g}")
        self._send_params(addr, only=name)

    def _command(self, m: Any, addr: Address) -> None:
        self.counters.commands += 1
        if not targets_us(m):
            self.counters.wrong_system += 1
            return
        result, error = mavlink2.MAV_RESULT_UNSUPPORTED, None  # another command: said by the ack
        if m.command == MAV_CMD_INJECT_FAILURE:
            params = (m.param1, m.param2, m.param3)
            if not all(math.isfinite(v) and v == int(v) for v in params):
                result, error = mavlink2.MAV_RESULT_DENIED, "params 1-3 must be integers"
                self.counters.malformed_messages += 1
            else:
                result, error = self._inject_failure(*(int(v) for v in params))
        if error is not None:
            self.event(f"INJECT_FAILURE refused: {error}")
            self.statustext(f"cmd {m.command}: {error}"[:50], mavlink2.MAV_SEVERITY_WARNING)
        ack(self.link, m, result, addr)

    def _inject_failure(self, unit: int, ftype: int, instance: int) -> tuple[int, str | None]:
        """MAV_CMD_INJECT_FAILURE through the fault gate: its MAV_RESULT and, unless it was
        accepted, why not."""
        if not self.params.enabled:
            return mavlink2.MAV_RESULT_DENIED, "SYS_FAILURE_EN is 0"
        if unit != FAILURE_UNIT_MOTOR:
            return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure unit {unit} unsupported"
        if ftype not in FAILURE_TYPES:
            return mavlink2.MAV_RESULT_UNSUPPORTED, f"failure type {ftype} unsupported"
        if not 0 <= instance <= 4:
            return mavlink2.MAV_RESULT_DENIED, f"no motor {instance} (1-4, 0 = all)"
        error = self.params.inject(ftype, range(1, 5) if instance == 0 else [instance],
                                   self.vehicle.t_s)
        if error is not None:
            return mavlink2.MAV_RESULT_FAILED, error
        self.event(f"INJECT_FAILURE motor {instance or 'all'}: {FAILURE_TYPES[ftype]}")
        return mavlink2.MAV_RESULT_ACCEPTED, None
