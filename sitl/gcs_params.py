"""The ground station's fault gate: the parameters that inject faults and the one check every
fault from a ground station passes (SYS_FAILURE_EN, ranges, the injector's cap).

The fault parameters and failure types come from `sitl.faults.FAULT_KIND_TABLE`: a kind
with a `param` gets FLT_<T>_<param>, one with a `failure` answers that FAILURE_TYPE.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl.fault_injector import cap_refusal
from sitl.faults import FAULT_KIND_TABLE, Fault, FaultError
from sitl.vehicle import SimulatedVehicle

FAILURE_UNIT_MOTOR = 101  # FAILURE_UNIT_SYSTEM_MOTOR
MAV_CMD_INJECT_FAILURE = 420
#: FAILURE_TYPE -> the fault kind that realises it on a motor (0 = OK: none, faults end)
_FAILURE_KINDS = {k.failure[0]: name for name, k in FAULT_KIND_TABLE.items() if k.failure}
#: FAILURE_TYPE -> its name, as the events say (docs/mavlink.md)
FAILURE_TYPES = dict(sorted({0: "ok", **{k.failure[0]: k.failure[1]
                                         for k in FAULT_KIND_TABLE.values() if k.failure}}
                            .items()))
_FAULT_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Fault)}


#: PX4's parameters that MAVSDK reads of every PX4 vehicle (and QGroundControl's PX4 support
#: too), read-only here: the simulated gyro, accelerometer and magnetometer are calibrated
#: (a device id other than 0), and this is no hardware-in-the-loop setup
READ_ONLY_PARAMS = {"CAL_ACC0_ID": 1.0, "CAL_GYRO0_ID": 1.0, "CAL_MAG0_ID": 1.0, "SYS_HITL": 0.0}
#: parameters that are integers (as PX4's are), the rest REAL32
INT32_PARAMS = frozenset({"SYS_FAILURE_EN", *READ_ONLY_PARAMS})
_INT_TYPES = {mavlink2.MAV_PARAM_TYPE_INT32, mavlink2.MAV_PARAM_TYPE_UINT32,
              mavlink2.MAV_PARAM_TYPE_INT16, mavlink2.MAV_PARAM_TYPE_UINT16,
              mavlink2.MAV_PARAM_TYPE_INT8, mavlink2.MAV_PARAM_TYPE_UINT8}
_F32, _I32 = struct.Struct("<f"), struct.Struct("<i")


def param_id(m: Any) -> str:
    """The parameter name of a PARAM_* message, without its NUL padding."""
    return (m.param_id if isinstance(m.param_id, str) else m.param_id.decode()).rstrip("\x00")


def param_type(name: str) -> int:
    """The MAV_PARAM_TYPE of parameter `name`."""
    return mavlink2.MAV_PARAM_TYPE_INT32 if name in INT32_PARAMS \
        else mavlink2.MAV_PARAM_TYPE_REAL32


def wire_value(name: str, value: float) -> float:
    """`value` as PARAM_VALUE's float carries it: an integer's own bytes in the float field
    (PX4's bytewise encoding, which MAVSDK, QGroundControl and MAVProxy decode for a PX4
    vehicle), a REAL32 as itself."""
    if name in INT32_PARAMS:
        return _F32.unpack(_I32.pack(int(value)))[0]
    return value


def set_value(m: Any) -> float:
    """The value of PARAM_SET `m`: bytewise for an integer type (MAVSDK and QGroundControl
    send SYS_FAILURE_EN so, and MAVProxy once it read the type), else the float itself
    (pymavlink's default, which PX4 would refuse for an INT32 parameter; taken here)."""
    if m.param_type in _INT_TYPES:
        raw = _F32.pack(m.param_value)
        return float(struct.unpack("<I" if m.param_type == mavlink2.MAV_PARAM_TYPE_UINT32
                                   else "<i", raw)[0])
    return float(m.param_value)


def param_values(mav: Any, values: dict[str, float], name: str | None = None,
                 index: int = -1) -> list[Any]:
    """PARAM_VALUE of every parameter (`name` None and `index` -1), of the one at `index`
    (0..), or of the one called `name`; [] when there is no such parameter."""
    names = list(values)
    if index >= 0:
        chosen = [index] if index < len(names) else []
    elif name is not None:
        chosen = [names.index(name)] if name in values else []
    else:
        chosen = list(range(len(names)))
    return [mav.param_value_encode(names[i].encode(), wire_value(names[i], values[names[i]]),
                                   param_type(names[i]), len(names), i) for i in chosen]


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
    MAX_FAULTS is refused (`cap_refusal`). `note` gets each fault replaced or ended by
    another.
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
        if fault is not None and old is None and cap_refusal(len(faults.faults)) is not None:
            faults.forget_ended(t_s)  # the ones over by now do not count
            refusal = cap_refusal(len(faults.faults))
            if refusal is not None:
                return refusal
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
            refusal = cap_refusal(kept, len(targets))
            if refusal is not None:
                return refusal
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
