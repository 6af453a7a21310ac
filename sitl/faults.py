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
* `FaultResult.clipped` is set when a fault asked for more than the motors can give
  (or less than zero). `fault_u` = M (Omega'^2 - Omega^2) is computed from the output
  actually delivered, so it includes the effect of that clipping.
* Arrays in a `FaultResult` are read-only; with no active fault `u_actual` is the same
  array as `u_commanded` and `fault_u` a shared array of zeros.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sitl.aircraft import AircraftParams
from sitl.plant import read_only_vector

FAULT_KINDS = ("bias", "drift", "loss_of_effectiveness", "off", "stuck")
FAULT_TARGETS = ("motor1", "motor2", "motor3", "motor4", "U1", "U2", "U3", "U4")

#: the parameters each kind uses; every other one must keep its default
_KIND_PARAMS = {
    "bias": ("bias",),
    "drift": ("rate",),
    "loss_of_effectiveness": ("rho",),
    "off": (),
    "stuck": ("stuck_value",),
}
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
        if self.kind not in FAULT_KINDS:
            raise FaultError(f"Fault.kind must be one of {FAULT_KINDS}, got {self.kind!r}")
        _check_finite("start_s", self.start_s)
        if self.start_s < 0:
            raise FaultError(f"Fault.start_s must be >= 0 s, got {self.start_s!r}")
        if self.end_s is not None:
            _check_finite("end_s", self.end_s)
            if self.end_s <= self.start_s:
                raise FaultError(
                    f"Fault.end_s must be later than start_s ({self.start_s!r}), "
                    f"got {self.end_s!r}"
                )
        for name in ("rho", "bias", "rate"):
            _check_finite(name, getattr(self, name))
        if self.stuck_value is not None:
            _check_finite("stuck_value", self.stuck_value)
        used = _KIND_PARAMS[self.kind]
        for name, default in _PARAM_DEFAULTS.items():
            if name not in used and getattr(self, name) != default:
                allowed = ", ".join(used) if used else "none"
                raise FaultError(
                    f"Fault.{name} does not apply to a {self.kind} fault "
                    f"(its parameters: {allowed}); got {name}={getattr(self, name)!r}"
                )
        if not 0.0 <= self.rho <= 1.0:
            raise FaultError(f"Fault.rho must be in [0, 1] (effectiveness kept), got {self.rho!r}")
        if (self.kind == "stuck" and self.stuck_value is not None
                and self.target.startswith("motor") and not 0.0 <= self.stuck_value <= 1.0):
            raise FaultError(
                f"Fault.stuck_value for a motor is the command u and must be in [0, 1], "
                f"got {self.stuck_value!r}"
            )

    def active(self, t_s: float) -> bool:
        """True for start_s <= t_s < end_s."""
        return self.start_s <= t_s and (self.end_s is None or t_s < self.end_s)

    def label(self, onset_value: float | None = None) -> str:
        """Human-readable, e.g. ``motor1:loss_of_effectiveness(rho=0.5)``."""
        k = self.kind
        if k == "loss_of_effectiveness":
            detail = f"(rho={self.rho:g})"
        elif k == "bias":
            detail = f"(bias={self.bias:g})"
        elif k == "drift":
            detail = f"(rate={self.rate:g}/s)"
        elif k == "stuck":
            if self.stuck_value is not None:
                v = self.stuck_value
                detail = f"(u={v:g})" if self.target.startswith("motor") else f"(value={v:g})"
            elif onset_value is None:
                detail = "(at onset)"
            elif self.target.startswith("motor"):
                detail = f"(at onset, u={math.sqrt(onset_value):.4g})"
            else:
                detail = f"(at onset, value={onset_value:.4g})"
        else:
            detail = ""
        return f"{self.target}:{k}{detail}"


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


_ZERO_VALUES4 = (0.0, 0.0, 0.0, 0.0)


class FaultResult(NamedTuple):
    """What `FaultInjector.apply` delivers. Arrays are read-only. A NamedTuple: immutable,
    and a third of a frozen dataclass's construction cost (one per tick on the bridge)."""

    motor_cmd: np.ndarray  # after faults, each in [0, 1]
    u_commanded: np.ndarray  # M Omega^2 of the incoming command (4,)
    u_actual: np.ndarray  # M Omega^2 of the outgoing command (4,)
    fault_u: np.ndarray  # u_actual - u_commanded: f_1..f_4 of Eq. 9-10 (N, N*m)
    active: tuple[str, ...]  # labels of the active faults
    clipped: bool  # a fault asked for more than the motors can give (or < 0)


class _Slot:
    """A registered fault and what it remembers (the stuck value at onset)."""

    __slots__ = ("fault", "index", "is_motor", "onset", "label")

    def __init__(self, fault: Fault) -> None:
        self.fault = fault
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
            elif t_s is None or f.start_s >= t_s:
                continue
            else:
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
            if f.kind == "drift" and f.active(t0_s):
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
    def apply(self, t_s: float, motor_cmd: object) -> FaultResult:
        """The command the actuators deliver at `t_s` for the commanded `motor_cmd`."""
        return self.result(self.apply_floats(t_s, self.checked(motor_cmd)))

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

    def apply_floats(self, t_s: float, values: list[float]) -> tuple:
        """`apply` on a `checked` command, in floats and without arrays (the bridge's critical
        path): (motor command after faults, U commanded, U actual, active slots, clipped).
        `result` turns it into the FaultResult, once the physics has what it needs."""
        if type(t_s) is not float and not _is_real(t_s) or not math.isfinite(t_s):
            raise FaultError(f"t_s must be a finite number, got {t_s!r}")
        v0, v1, v2, v3 = values
        w0, w1, w2, w3 = v0 * v0, v1 * v1, v2 * v2, v3 * v3
        u_cmd = self._virtual(w0, w1, w2, w3)
        active = [s for s in self._slots if s.fault.active(t_s)] if self._slots else None
        if not active:
            return values, u_cmd, u_cmd, (), False
        w = [w0, w1, w2, w3]
        clipped = False
        u_slots = [s for s in active if not s.is_motor]
        if u_slots:
            u = list(u_cmd)
            for s in u_slots:
                u[s.index] = self._fault_value(s, t_s, u[s.index])
            w = [r0 * u[0] + r1 * u[1] + r2 * u[2] + r3 * u[3]
                 for r0, r1, r2, r3 in self._inv_rows]
            lo, hi = min(w), max(w)
            if lo < 0.0 or hi > 1.0:
                w = [min(max(x, 0.0), 1.0) for x in w]
                clipped = lo < -_ROUNDING or hi > 1.0 + _ROUNDING  # not for M^-1 M round-off
        for s in active:
            if s.is_motor:
                i = s.index
                wi = self._fault_value(s, t_s, w[i])
                if wi < 0.0 or wi > 1.0:
                    wi = 0.0 if wi < 0.0 else 1.0
                    clipped = True
                w[i] = wi
        cmd = [math.sqrt(x) for x in w]
        return cmd, u_cmd, self._virtual(*w), tuple(active), clipped

    @staticmethod
    def result(floats: tuple) -> FaultResult:
        """The FaultResult of an `apply_floats` result (read-only arrays, fault labels)."""
        _, u_cmd, u_act, _, _ = floats
        cmd, fault_u, clipped, labels = FaultInjector.result_values(floats)
        a = read_only_vector(*cmd, *u_cmd, *u_act, *fault_u)  # one buffer, four views
        return FaultResult(a[0:4], a[4:8], a[8:12], a[12:16], labels, clipped)

    @staticmethod
    def result_values(floats: tuple) -> tuple:
        """What the bridge's log takes of an `apply_floats` result, in floats: (motor command
        after faults, fault_u, clipped, active labels), as `result` gives them."""
        cmd, u_cmd, u_act, active, clipped = floats
        if not active:
            return cmd, _ZERO_VALUES4, False, ()
        return (cmd, [x - c for x, c in zip(u_act, u_cmd, strict=True)], clipped,
                tuple(s.label for s in active))

    def _virtual(self, w0: float, w1: float, w2: float, w3: float) -> tuple[float, ...]:
        """U = M Omega^2 for w = u^2, in scalars: cheaper than numpy for 4x4, and exact
        (zero moments) for equal commands."""
        bw, blw, dw = self._bw, self._blw, self._dw
        return (bw * (w0 + w1 + w2 + w3), blw * (w3 - w1), blw * (w2 - w0),
                dw * (w1 + w3 - w0 - w2))

    @staticmethod
    def _fault_value(slot: _Slot, t_s: float, x: float) -> float:
        """One fault applied to one value (w for a motor, U_i for a channel)."""
        f = slot.fault
        k = f.kind
        if k == "loss_of_effectiveness":
            return f.rho * x
        if k == "bias":
            return x + f.bias
        if k == "drift":
            return x + f.rate * (t_s - f.start_s)
        if k == "off":
            return 0.0
        # stuck
        if f.stuck_value is not None:
            return f.stuck_value * f.stuck_value if slot.is_motor else f.stuck_value
        if slot.onset is None:
            slot.onset = x
            slot.label = f.label(x)
        return slot.onset

