"""Actuator faults of Eq. 8 of Shi et al. (2020), u_a = rho * u_d + d(t).

A `FaultInjector` sits between the motor command a controller sent (u in [0, 1] per
rotor; rotor 1 front, 2 right, 3 rear, 4 left; Omega = u * omega_max) and the plant.
It returns the command the faulty actuators deliver, and the true f_1..f_4 of Eq. 9-10
that the fault added to the virtual inputs, for comparison with a fault estimator.

Virtual inputs (Eq. 1, paper frame: body x forward, y left, z up):
U = M Omega^2 with M = [[b, b, b, b], [0, -bl, 0, bl], [-bl, 0, bl, 0], [-d, d, -d, d]];
U_1 is the thrust (N), U_2..U_4 the roll, pitch and yaw moments (N*m). M is built
here from `AircraftParams`: the simulator never imports the controller.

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
* Order: all U-channel faults first (a faulty control channel), then motor faults (the
  physical actuators). Several faults on one target compose in the order added.
* Input: four finite numbers; NaN, inf or a wrong shape raises `FaultError` and nothing
  is passed on. Finite values outside [0, 1] are clipped first, as the plant does; that
  is saturation of the command, not of a fault, and does not set `clipped`.
* `clipped` is set when a fault asked for more than the motors can give (or less than
  zero). `fault_u` = M (Omega'^2 - Omega^2) is computed from the output actually
  delivered, so it includes the effect of that clipping.
* Everything is floats (`FaultInjector.apply`, `applied_values`); the in-process runner's
  record of a tick is built from them at the edge (`sitl.vehicle.tick_record`).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sitl.aircraft import AircraftParams

FAULT_TARGETS = ("motor1", "motor2", "motor3", "motor4", "U1", "U2", "U3", "U4")
_PARAM_DEFAULTS = {"rho": 1.0, "bias": 0.0, "rate": 0.0, "stuck_value": None}


class FaultError(ValueError):
    """A fault description or a motor command the injector refuses."""


def _is_real(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _check_finite(name: str, value: object) -> None:
    if not _is_real(value) or not math.isfinite(value):  # type: ignore[arg-type]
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


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


_ZERO_VALUES4 = (0.0, 0.0, 0.0, 0.0)
_LABEL = operator.attrgetter("label")  # a slot's label, in C: no generator per tick


class _Slot:
    """A registered fault and what it remembers (the stuck value at onset)."""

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


_ROUNDING = 1e-12  # of w = Omega^2 / omega_max^2, in [0, 1]


class FaultInjector:
    """Applies `Fault`s to motor commands; see the module docstring for the semantics."""

    def __init__(self, params: AircraftParams, faults: Sequence[Fault] = ()) -> None:
        self.params = params
        m = np.array(params.mixer_rows)  # Eq. 1, paper frame
        w_scale = params.omega_max_rad_s**2
        self._mixer_w = _read_only(m * w_scale)  # U = M_w @ w, w = u^2
        self._bw = float(self._mixer_w[0, 0])
        self._blw = float(self._mixer_w[1, 3])
        self._dw = float(self._mixer_w[3, 1])
        self._mixer_w_inv = _read_only(np.linalg.inv(m) / w_scale)
        self._inv_rows = tuple(tuple(row) for row in self._mixer_w_inv.tolist())
        self._slots: list[_Slot] = []
        for f in faults:
            self.add(f)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Every fault registered, in the order added (ended ones included)."""
        return tuple(s.fault for s in self._slots)

    def add(self, fault: Fault) -> None:
        """Register a fault (runtime injection); it composes after those already added."""
        if not isinstance(fault, Fault):
            raise FaultError(f"add() takes a Fault, got {type(fault).__name__}")
        self._slots.append(_Slot(fault))

    def clear(self, target: str | None = None, t_s: float | None = None) -> None:
        """End the faults on `target` (all targets when None).

        With `t_s` None they are removed. Otherwise faults still running at `t_s` end
        there, faults that have not started by then are removed, and faults already
        over stay in `faults` as a record.
        """
        if target is not None and target not in FAULT_TARGETS:
            raise FaultError(f"clear() target must be one of {FAULT_TARGETS} or None, "
                             f"got {target!r}")
        if t_s is not None and not (_is_real(t_s) and math.isfinite(t_s)):
            raise FaultError(f"clear() t_s must be a finite number or None, got {t_s!r}")
        kept: list[_Slot] = []
        for slot in self._slots:
            f = slot.fault
            if target is not None and f.target != target:
                kept.append(slot)
            elif t_s is not None and f.start_s < t_s:  # else it had not started: removed
                if f.end_s is None or f.end_s > t_s:
                    slot.fault = dataclasses.replace(f, end_s=float(t_s))
                kept.append(slot)
        self._slots = kept

    def static_between(self, t0_s: float, t1_s: float) -> bool:
        """True when `apply` gives the same result for the same command at every t in
        [t0_s, t1_s): no fault starts or ends inside, and none active varies in time."""
        for slot in self._slots:
            f = slot.fault
            if t0_s < f.start_s < t1_s or (f.end_s is not None and t0_s < f.end_s < t1_s):
                return False
            if slot.varies and f.active(t0_s):
                return False
        return True

    def end(self, fault: Fault, t_s: float) -> None:
        """End one fault (as added) at `t_s`; removed if it had not started by then."""
        kept: list[_Slot] = []
        for slot in self._slots:
            if slot.fault is fault or slot.fault == fault:
                if fault.start_s >= t_s:
                    continue
                if fault.end_s is None or fault.end_s > t_s:
                    slot.fault = dataclasses.replace(fault, end_s=float(t_s))
            kept.append(slot)
        self._slots = kept

    # -- hot path -----------------------------------------------------------
    def checked(self, motor_cmd: object) -> list[float]:
        """`motor_cmd` as four floats in [0, 1] (clamped); FaultError if it is not four finite
        numbers. Pure-Python checks: for four values they are cheaper than numpy's."""
        if isinstance(motor_cmd, np.ndarray):
            if motor_cmd.shape != (4,):
                raise FaultError(f"motor_cmd must have shape (4,), got {motor_cmd.shape}")
            values = motor_cmd.tolist()
        else:
            try:
                values = list(motor_cmd)  # type: ignore[call-overload]
            except TypeError:
                raise FaultError(f"motor_cmd must be 4 numbers, got {motor_cmd!r}") from None
        if len(values) != 4:
            raise FaultError(f"motor_cmd must be 4 numbers, got {values!r}")
        for i, v in enumerate(values):
            if type(v) is not float and not _is_real(v):
                raise FaultError(f"motor_cmd must be 4 numbers, got {values!r}")
            if not 0.0 <= v <= 1.0:  # also catches NaN
                if not math.isfinite(v):
                    raise FaultError(f"motor_cmd must be finite, got {values}")
                values[i] = 0.0 if v < 0.0 else 1.0
        return values

    def apply(self, t_s: float, values: list[float]) -> tuple:
        """The command the actuators deliver at `t_s` for the `checked` command `values`, in
        floats: (motor command after faults, U commanded, U actual (N, N*m, paper frame),
        active slots, clipped). `applied_values` gives what is logged of it, once the
        physics has what it needs. Loops, not comprehensions: a call per tick each."""
        if type(t_s) is not float and not _is_real(t_s) or not math.isfinite(t_s):
            raise FaultError(f"t_s must be a finite number, got {t_s!r}")
        v0, v1, v2, v3 = values
        w0, w1, w2, w3 = v0 * v0, v1 * v1, v2 * v2, v3 * v3
        u_cmd = self._virtual(w0, w1, w2, w3)
        active = []
        for s in self._slots:
            if s.fault.active(t_s):
                active.append(s)
        if not active:
            return values, u_cmd, u_cmd, (), False
        clipped, u = False, None
        for s in active:  # the U-channel faults first, in the order added
            if not s.is_motor:
                if u is None:
                    u = list(u_cmd)
                u[s.index] = s.step(s, t_s, u[s.index])
        w = [w0, w1, w2, w3]
        if u is not None:
            u0, u1, u2, u3 = u
            (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = \
                self._inv_rows
            w = [a0 * u0 + a1 * u1 + a2 * u2 + a3 * u3, b0 * u0 + b1 * u1 + b2 * u2 + b3 * u3,
                 c0 * u0 + c1 * u1 + c2 * u2 + c3 * u3, d0 * u0 + d1 * u1 + d2 * u2 + d3 * u3]
            lo, hi = min(w), max(w)
            if lo < 0.0 or hi > 1.0:
                w = [min(max(x, 0.0), 1.0) for x in w]
                clipped = lo < -_ROUNDING or hi > 1.0 + _ROUNDING  # not for M^-1 M round-off
        for s in active:
            if s.is_motor:
                i = s.index
                wi = s.step(s, t_s, w[i])
                if wi < 0.0 or wi > 1.0:
                    wi = 0.0 if wi < 0.0 else 1.0
                    clipped = True
                w[i] = wi
        w0, w1, w2, w3 = w
        sqrt = math.sqrt
        return ([sqrt(w0), sqrt(w1), sqrt(w2), sqrt(w3)], u_cmd, self._virtual(w0, w1, w2, w3),
                tuple(active), clipped)

    def _virtual(self, w0: float, w1: float, w2: float, w3: float) -> tuple[float, ...]:
        """U = M Omega^2 for w = u^2, in scalars: cheaper than numpy for 4x4, and exact
        (zero moments) for equal commands."""
        bw, blw, dw = self._bw, self._blw, self._dw
        return (bw * (w0 + w1 + w2 + w3), blw * (w3 - w1), blw * (w2 - w0),
                dw * (w1 + w3 - w0 - w2))


def applied_values(floats: tuple) -> tuple:
    """What the logs take of a `FaultInjector.apply` result, in floats: (motor command after
    faults, fault_u = U actual - U commanded (f_1..f_4 of Eq. 9-10, N and N*m), clipped,
    the active faults' labels)."""
    cmd, u_cmd, u_act, active, clipped = floats
    if not active:
        return cmd, _ZERO_VALUES4, False, ()
    a0, a1, a2, a3 = u_act
    c0, c1, c2, c3 = u_cmd
    return cmd, (a0 - c0, a1 - c1, a2 - c2, a3 - c3), clipped, tuple(map(_LABEL, active))


# -- the kinds: adding one is one entry of FAULT_KIND_TABLE ------------------------------
# Per-step functions take the slot, the time (s) and the value under the fault: w = u^2 of
# a motor, or U_i of a channel (N, N*m); they return the value the fault makes of it.

def _loss_step(slot: _Slot, t_s: float, x: float) -> float:
    return slot.fault.rho * x


def _bias_step(slot: _Slot, t_s: float, x: float) -> float:
    return x + slot.fault.bias


def _drift_step(slot: _Slot, t_s: float, x: float) -> float:
    f = slot.fault
    return x + f.rate * (t_s - f.start_s)


def _off_step(slot: _Slot, t_s: float, x: float) -> float:
    return 0.0


def _stuck_step(slot: _Slot, t_s: float, x: float) -> float:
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
    step: Callable[[_Slot, float, float], float]  # see above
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
