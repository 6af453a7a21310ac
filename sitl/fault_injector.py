"""The `FaultInjector`: Eq. 8's faults (`sitl.faults`) between the motor command a
controller sent and the plant. It returns the command the faulty actuators deliver,
and the true f_1..f_4 of Eq. 9-10 that the faults added to the virtual inputs, for
comparison with a fault estimator. M of Eq. 1 is built here from `AircraftParams`: the
simulator never imports the controller.

* Order: all U-channel faults first (a faulty control channel), then motor faults (the
  physical actuators). Several faults on one target compose in the order added.
* Input: four finite numbers; NaN, inf or a wrong shape raises `FaultError` and nothing
  is passed on. Finite values outside [0, 1] are clipped first, as the plant does; that
  is saturation of the command, not of a fault, and does not set `clipped`.
* `clipped` is set when a fault asked for more than the motors can give (or less than
  zero). `fault_u` = M (Omega'^2 - Omega^2) is computed from the output actually
  delivered, so it includes the effect of that clipping.
* Held faults: at most `MAX_FAULTS` at once (a mission's are all held from the start),
  `add` refuses one more; `cap_refusal` is that rule, and its text, for every place that
  takes faults. A fault is forgotten once `apply` is called at or after its end (time
  only runs forward), so what a tick walks stays within that cap however many faults a
  ground station starts and ends.
* Everything is floats (`FaultInjector.apply`, `applied_values`); the in-process runner's
  record of a tick is built from them at the edge (`sitl.vehicle.tick_record`).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Sequence

import numpy as np

from sitl.aircraft import AircraftParams
from sitl.faults import FAULT_TARGETS, Fault, FaultError, FaultSlot, is_real


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


_ZERO_VALUES4 = (0.0, 0.0, 0.0, 0.0)
_LABEL = operator.attrgetter("label")  # a slot's label, in C: no generator per tick
#: the most faults an injector holds at once: what each `apply` walks
MAX_FAULTS = 16
_ROUNDING = 1e-12  # of w = Omega^2 / omega_max^2, in [0, 1]


def cap_refusal(held: int, adding: int = 1) -> str | None:
    """The one rule of `MAX_FAULTS` for every place that takes faults (the injector, the
    ground station's gate, a mission): None when `adding` more fit beside `held`, else the
    refusal's text (short enough for a STATUSTEXT after its prefix)."""
    if held + adding <= MAX_FAULTS:
        return None
    return f"at most {MAX_FAULTS} faults at once"


class FaultInjector:
    """Applies `Fault`s to motor commands; see the module docstring for the semantics."""

    def __init__(self, params: AircraftParams, faults: Sequence[Fault] = ()) -> None:
        self.params = params
        m = np.array(params.mixer_rows)  # Eq. 1, paper frame
        w_scale = params.omega_max_rad_s**2
        self._mixer_w = _read_only(m * w_scale)  # U = M_w @ w, w = u^2
        # b, b l and d times omega_max^2: `_virtual_floats`' first three arguments
        self._mix = (float(self._mixer_w[0, 0]), float(self._mixer_w[1, 3]),
                     float(self._mixer_w[3, 1]))
        self._mixer_w_inv = _read_only(np.linalg.inv(m) / w_scale)
        self._inv_rows = tuple(tuple(row) for row in self._mixer_w_inv.tolist())
        self._slots: list[FaultSlot] = []
        self._next_end_s = math.inf  # the earliest end_s held: forget_ended is due from it
        for f in faults:
            self.add(f)

    @property
    def faults(self) -> tuple[Fault, ...]:
        """Every fault held, in the order added (an ended one until it is forgotten)."""
        return tuple(s.fault for s in self._slots)

    def add(self, fault: Fault) -> None:
        """Register a fault (runtime injection); it composes after those already added."""
        if not isinstance(fault, Fault):
            raise FaultError(f"add() takes a Fault, got {type(fault).__name__}")
        refusal = cap_refusal(len(self._slots))
        if refusal is not None:
            raise FaultError(f"{refusal}; {fault.label()} refused")
        self._slots.append(FaultSlot(fault))
        self._note_ends()

    def forget_ended(self, t_s: float) -> None:
        """Forget the faults over by `t_s` (end_s <= t_s): time only runs forward, so they
        cannot act again."""
        self._slots = [s for s in self._slots if s.fault.end_s is None or s.fault.end_s > t_s]
        self._note_ends()

    def _note_ends(self) -> None:
        ends = [s.fault.end_s for s in self._slots if s.fault.end_s is not None]
        self._next_end_s = min(ends) if ends else math.inf

    def clear(self, target: str | None = None, t_s: float | None = None) -> None:
        """End the faults on `target` (all targets when None).

        With `t_s` None they are removed. Otherwise faults still running at `t_s` end
        there and faults that have not started by then are removed; the ended ones are
        forgotten at the next `apply` from `t_s` on (`forget_ended`).
        """
        if target is not None and target not in FAULT_TARGETS:
            raise FaultError(f"clear() target must be one of {FAULT_TARGETS} or None, "
                             f"got {target!r}")
        if t_s is not None and not (is_real(t_s) and math.isfinite(t_s)):
            raise FaultError(f"clear() t_s must be a finite number or None, got {t_s!r}")
        kept: list[FaultSlot] = []
        for slot in self._slots:
            f = slot.fault
            if target is not None and f.target != target:
                kept.append(slot)
            elif t_s is not None and f.start_s < t_s:  # else it had not started: removed
                if f.end_s is None or f.end_s > t_s:
                    slot.fault = dataclasses.replace(f, end_s=float(t_s))
                kept.append(slot)
        self._slots = kept
        self._note_ends()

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
        kept: list[FaultSlot] = []
        for slot in self._slots:
            if slot.fault is fault or slot.fault == fault:
                if fault.start_s >= t_s:
                    continue
                if fault.end_s is None or fault.end_s > t_s:
                    slot.fault = dataclasses.replace(fault, end_s=float(t_s))
            kept.append(slot)
        self._slots = kept
        self._note_ends()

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
            if type(v) is not float and not is_real(v):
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
        if type(t_s) is not float and not is_real(t_s) or not math.isfinite(t_s):
            raise FaultError(f"t_s must be a finite number, got {t_s!r}")
        if t_s >= self._next_end_s:  # one comparison a call until a fault ends
            self.forget_ended(t_s)
        v0, v1, v2, v3 = values
        w0, w1, w2, w3 = v0 * v0, v1 * v1, v2 * v2, v3 * v3
        mix = self._mix
        u_cmd = _virtual_floats(*mix, w0, w1, w2, w3)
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
            w = _inverse_mix(*u, self._inv_rows)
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
        return ([sqrt(w0), sqrt(w1), sqrt(w2), sqrt(w3)], u_cmd,
                _virtual_floats(*mix, w0, w1, w2, w3),
                tuple(active), clipped)


def _virtual_floats(bw: float, blw: float, dw: float, w0: float, w1: float, w2: float,
                    w3: float) -> tuple[float, ...]:
    """U = M Omega^2 for w = u^2 (Eq. 1, paper frame; b, b l and d times omega_max^2), in
    scalars: cheaper than numpy for 4x4, and exact (zero moments) for equal commands."""
    return (bw * (w0 + w1 + w2 + w3), blw * (w3 - w1), blw * (w2 - w0),
            dw * (w1 + w3 - w0 - w2))


def _inverse_mix(u0: float, u1: float, u2: float, u3: float,
                 rows: tuple[tuple[float, ...], ...]) -> list[float]:
    """w = M_w^-1 U, from the four rows of M_w^-1, in scalars."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = rows
    return [a0 * u0 + a1 * u1 + a2 * u2 + a3 * u3, b0 * u0 + b1 * u1 + b2 * u2 + b3 * u3,
            c0 * u0 + c1 * u1 + c2 * u2 + c3 * u3, d0 * u0 + d1 * u1 + d2 * u2 + d3 * u3]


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

