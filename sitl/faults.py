"""Actuator faults of Eq. 8 of Shi et al. (2020), u_a = rho * u_d + d(t).

A `Fault` describes one actuator fault between the motor command a controller sent
(u in [0, 1] per rotor; rotor 1 front, 2 right, 3 rear, 4 left; Omega = u * omega_max)
and the plant: its target, kind, times and parameters, checked when it is built. Each
kind is one entry of `FAULT_KIND_TABLE`. `sitl.fault_injector.FaultInjector` applies
them.

Virtual inputs (Eq. 1, paper frame: body x forward, y left, z up):
U = M Omega^2 with M = [[b, b, b, b], [0, -bl, 0, bl], [-bl, 0, bl, 0], [-d, d, -d, d]];
U_1 is the thrust (N), U_2..U_4 the roll, pitch and yaw moments (N*m).

Semantics:

* Motor faults (targets ``motor1``..``motor4``) act on the rotor's normalised thrust
  w = u^2 = Omega^2 / omega_max^2, which is proportional to both its force and its
  reaction torque; Eq. 8 says a loss of effectiveness scales the actuator's torque.
    - ``loss_of_effectiveness``: w' = rho * w (rho in [0, 1] is the effectiveness kept)
    - ``bias``: w' = w + bias (bias in fractions of the rotor's maximum thrust)
    - ``drift``: w' = w + rate * (t - start_s) (rate in fractions of max thrust per s)
    - ``off``: w' = 0
    - ``stuck``: w' = stuck_value^2 (stuck_value is the command u, in [0, 1]); with
      stuck_value None, the w reaching the fault at the first `apply` call where it
      is active, remembered for that fault.
  Each kind is one entry of `FAULT_KIND_TABLE`: its parameters, its per-step function,
  its label and, where it has them, its MAVLink parameter and FAILURE_TYPE.
  w' is clipped to [0, 1] and u' = sqrt(w').
* U-channel faults (targets ``U1``..``U4``: the paper's f_i in the i-th control
  channel) act on the virtual inputs: U_i' = rho * U_i (loss of effectiveness),
  U_i + bias, U_i + rate * (t - start_s), 0 (off), or a stuck value (stuck_value in N
  for U1, N*m for U2..U4; None = U_i at onset as above). Then Omega'^2 = M^-1 U',
  clipped to [0, omega_max^2], and u' = sqrt(Omega'^2) / omega_max. A clipped channel
  spills into the others: that is what saturated motors do.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

FAULT_TARGETS = ("motor1", "motor2", "motor3", "motor4", "U1", "U2", "U3", "U4")
_PARAM_DEFAULTS = {"rho": 1.0, "bias": 0.0, "rate": 0.0, "stuck_value": None}


class FaultError(ValueError):
    """A fault description or a motor command the injector refuses."""


def is_real(x: object) -> bool:
    """A real number (not a bool)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _check_finite(name: str, value: object) -> None:
    if not is_real(value) or not math.isfinite(value):  # type: ignore[arg-type]
        raise FaultError(f"Fault.{name} must be a finite number, got {value!r}")


@dataclass(frozen=True, slots=True)
class Fault:
    """One actuator fault on `target` from `start_s` until `end_s` (None = forever)."""

    target: str
    kind: str
    start_s: float
    end_s: float | None = None
    rho: float = 1.0  # loss_of_effectiveness: effectiveness kept, in [0, 1]
    bias: float = 0.0  # bias: additive offset (fraction of max thrust; N or N*m on U)
    rate: float = 0.0  # drift: d(t) = rate * (t - start_s), per second
    stuck_value: float | None = None  # stuck: motor command u, or N / N*m on U; None = onset

    def __post_init__(self) -> None:
        if self.target not in FAULT_TARGETS:
            raise FaultError(f"Fault.target must be one of {FAULT_TARGETS}, got {self.target!r}")
        kind = FAULT_KIND_TABLE.get(self.kind)
        if kind is None:
            raise FaultError(f"Fault.kind must be one of {FAULT_KINDS}, got {self.kind!r}")
        _check_finite("start_s", self.start_s)
        if self.start_s < 0:
            raise FaultError(f"Fault.start_s must be >= 0 s, got {self.start_s!r}")
        if self.end_s is not None:
            _check_finite("end_s", self.end_s)
            if self.end_s <= self.start_s:
                raise FaultError(f"Fault.end_s must be later than start_s ({self.start_s!r}), "
                                 f"got {self.end_s!r}")
        for name in ("rho", "bias", "rate"):
            _check_finite(name, getattr(self, name))
        if self.stuck_value is not None:
            _check_finite("stuck_value", self.stuck_value)
        used = kind.params
        for name, default in _PARAM_DEFAULTS.items():
            if name not in used and getattr(self, name) != default:
                allowed = ", ".join(used) if used else "none"
                raise FaultError(f"Fault.{name} does not apply to a {self.kind} fault "
                                 f"(its parameters: {allowed}); got {name}={getattr(self, name)!r}")
        if not 0.0 <= self.rho <= 1.0:
            raise FaultError(f"Fault.rho must be in [0, 1] (effectiveness kept), got {self.rho!r}")
        if kind.check is not None:
            kind.check(self)

    def active(self, t_s: float) -> bool:
        """True for start_s <= t_s < end_s."""
        return self.start_s <= t_s and (self.end_s is None or t_s < self.end_s)

    def label(self, onset_value: float | None = None) -> str:
        """Human-readable, e.g. ``motor1:loss_of_effectiveness(rho=0.5)``."""
        return f"{self.target}:{self.kind}{FAULT_KIND_TABLE[self.kind].detail(self, onset_value)}"


#: Fault's fields, in order (a mission's fault table takes these keys)
FAULT_FIELDS = tuple(f.name for f in dataclasses.fields(Fault))


class FaultSlot:
    """A registered fault and what it remembers (the stuck value at onset); what the
    kinds' per-step functions take."""

    __slots__ = ("fault", "index", "is_motor", "onset", "label", "step", "varies")

    def __init__(self, fault: Fault) -> None:
        self.fault = fault
        #: the kind's per-step function: slot, t_s, value -> the value under this fault
        self.step = FAULT_KIND_TABLE[fault.kind].step
        self.varies = FAULT_KIND_TABLE[fault.kind].varies  # static_between asks every tick
        self.is_motor = fault.target.startswith("motor")
        self.index = int(fault.target[-1]) - 1
        self.onset: float | None = None
        self.label = fault.label()


# -- the kinds: adding one is one entry of FAULT_KIND_TABLE ------------------------------
# Per-step functions take the slot, the time (s) and the value under the fault: w = u^2 of
# a motor, or U_i of a channel (N, N*m); they return the value the fault makes of it.

def _loss_step(slot: FaultSlot, t_s: float, x: float) -> float:
    return slot.fault.rho * x


def _bias_step(slot: FaultSlot, t_s: float, x: float) -> float:
    return x + slot.fault.bias


def _drift_step(slot: FaultSlot, t_s: float, x: float) -> float:
    f = slot.fault
    return x + f.rate * (t_s - f.start_s)


def _off_step(slot: FaultSlot, t_s: float, x: float) -> float:
    return 0.0


def _stuck_step(slot: FaultSlot, t_s: float, x: float) -> float:
    f = slot.fault
    if f.stuck_value is not None:
        return f.stuck_value * f.stuck_value if slot.is_motor else f.stuck_value
    if slot.onset is None:
        slot.onset = x
        slot.label = f.label(x)
    return slot.onset


def _stuck_detail(f: Fault, onset_value: float | None) -> str:
    motor = f.target.startswith("motor")
    if f.stuck_value is not None:
        return f"(u={f.stuck_value:g})" if motor else f"(value={f.stuck_value:g})"
    if onset_value is None:
        return "(at onset)"
    return f"(at onset, u={math.sqrt(onset_value):.4g})" if motor else \
        f"(at onset, value={onset_value:.4g})"


def _stuck_check(f: Fault) -> None:
    if f.stuck_value is not None and f.target.startswith("motor") \
            and not 0.0 <= f.stuck_value <= 1.0:
        raise FaultError(f"Fault.stuck_value for a motor is the command u and must be in "
                         f"[0, 1], got {f.stuck_value!r}")


@dataclass(frozen=True, slots=True)
class FaultKind:
    """One kind of fault: what a `Fault` of it takes, and what it does at each step."""

    params: tuple[str, ...]  # the Fault fields it uses; every other one keeps its default
    step: Callable[[FaultSlot, float, float], float]  # see above
    detail: Callable[[Fault, float | None], str]  # the label's parenthesis (onset value or None)
    varies: bool = False  # its value changes with time while it is active
    check: Callable[[Fault], None] | None = None  # validation beyond finite parameters
    #: MAVLink parameter FLT_<target>_<param>: a non-neutral value (not params[0]'s default)
    #: starts this kind on the target with that value (sitl.gcs.FaultParameters)
    param: str | None = None
    #: MAVLink FAILURE_TYPE of MAV_CMD_INJECT_FAILURE that realises it on a motor, and its name
    failure: tuple[int, str] | None = None
    #: default of FLT_INJ_<param>: the params[0] an INJECT_FAILURE of this kind takes
    inject: float | None = None


#: in the order of the MAVLink parameters they give (FLT_<T>_RHO, _BIAS, _DRIFT)
FAULT_KIND_TABLE: dict[str, FaultKind] = {
    "loss_of_effectiveness": FaultKind(("rho",), _loss_step, lambda f, _: f"(rho={f.rho:g})",
                                       param="RHO", failure=(5, "slow"), inject=0.5),
    "bias": FaultKind(("bias",), _bias_step, lambda f, _: f"(bias={f.bias:g})",
                      param="BIAS", failure=(4, "wrong"), inject=0.2),
    "drift": FaultKind(("rate",), _drift_step, lambda f, _: f"(rate={f.rate:g}/s)",
                       varies=True, param="DRIFT"),
    "off": FaultKind((), _off_step, lambda f, _: "", failure=(1, "off")),
    "stuck": FaultKind(("stuck_value",), _stuck_step, _stuck_detail, check=_stuck_check,
                       failure=(2, "stuck")),
}
FAULT_KINDS = tuple(sorted(FAULT_KIND_TABLE))
