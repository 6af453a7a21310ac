"""What every reference trajectory shares: `FlatOutput`, the `Trajectory` protocol, the
checks of their parameters and the analytic phase helpers.

Paper world frame (x north, y west, z up), SI units; the conventions are in the package's
docstring (`fosmc_link.control.trajectories`). A trajectory's `values(t_s)` is its 18
floats (FLAT_VALUES' order, checked finite by `_flat`): the float path the controller
reads every tick. `update(t_s)` builds the FlatOutput record from them at the edge
(`FlatTrajectory`, `flat_output`); FlatOutput's own constructor checks what a caller hands
it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fosmc_link.control.frames import read_only_vector

Vec3 = tuple[float, float, float]

_FLAT_VECTOR_FIELDS = (
    "position_m",
    "velocity_m_s",
    "acceleration_m_s2",
    "jerk_m_s3",
    "snap_m_s4",
)
_FLAT_SCALAR_FIELDS = ("yaw_rad", "yaw_rate_rad_s", "yaw_accel_rad_s2")


# ---------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------


def _as_float(value: object, name: str) -> float:
    """Convert ``value`` to a finite float or raise ``ValueError`` naming ``name``."""
    if isinstance(value, bool | str | bytes) or value is None:
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite real number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return out


def _positive(value: object, name: str) -> float:
    out = _as_float(value, name)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return out


def _non_negative(value: object, name: str) -> float:
    out = _as_float(value, name)
    if out < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return out


def _as_vec3(value: object, name: str) -> Vec3:
    """Convert ``value`` to a tuple of three finite floats or raise ``ValueError``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a sequence of 3 finite numbers (metres), got {value!r}"
        ) from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _check_time(t_s: float) -> float:
    """Validate ``t_s`` (seconds); negative times are clamped to 0."""
    try:
        t = float(t_s)
    except (TypeError, ValueError):
        raise ValueError(f"t_s must be a finite time in seconds, got {t_s!r}") from None
    if not math.isfinite(t):
        raise ValueError(f"t_s must be a finite time in seconds, got {t_s!r}")
    return max(0.0, t)


# ---------------------------------------------------------------------------
# Flat output and protocol
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class FlatOutput:
    """Reference at one instant, paper world frame (x north, y west, z up).

    Attributes:
        position_m: position [m], shape (3,).
        velocity_m_s: velocity [m/s], shape (3,).
        acceleration_m_s2: acceleration [m/s^2], shape (3,).
        jerk_m_s3: jerk [m/s^3], shape (3,).
        snap_m_s4: snap [m/s^4], shape (3,).
        yaw_rad: paper yaw psi [rad] about z up (counter-clockwise from x to y).
        yaw_rate_rad_s: d(psi)/dt [rad/s].
        yaw_accel_rad_s2: d^2(psi)/dt^2 [rad/s^2].

    Array fields are stored as read-only float64 arrays of shape (3,); inputs
    that are writeable arrays are copied, so the caller's array is never
    frozen or aliased.  Equality compares all fields element-wise exactly;
    instances are not hashable.
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    jerk_m_s3: np.ndarray
    snap_m_s4: np.ndarray
    yaw_rad: float
    yaw_rate_rad_s: float
    yaw_accel_rad_s2: float

    def __post_init__(self) -> None:
        for name in _FLAT_VECTOR_FIELDS:
            value = getattr(self, name)
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a (3,) array of finite floats") from None
            if arr.shape != (3,):
                raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
            # Arrays built by the trajectories arrive read-only and owning their
            # data: keep them (update() runs at up to 1 kHz).  Anything else is
            # copied so the caller's array is neither frozen nor aliased.
            if arr.flags.writeable or arr.base is not None:
                if arr is value or arr.base is not None:
                    arr = arr.copy()
                arr.flags.writeable = False
            x, y, z = arr.tolist()
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                raise ValueError(f"{name} must contain only finite numbers, got {arr}")
            object.__setattr__(self, name, arr)
        for name in _FLAT_SCALAR_FIELDS:
            value = getattr(self, name)
            if type(value) is not float or not math.isfinite(value):
                object.__setattr__(self, name, _as_float(value, name))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FlatOutput):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, n), getattr(other, n)) for n in _FLAT_VECTOR_FIELDS
        ) and all(getattr(self, n) == getattr(other, n) for n in _FLAT_SCALAR_FIELDS)

    __hash__ = None  # type: ignore[assignment]


#: the 18 floats of a reference (`Trajectory.values`), in FlatOutput's field order
FLAT_VALUES = ("position_m", 3, "velocity_m_s", 3, "acceleration_m_s2", 3, "jerk_m_s3", 3,
               "snap_m_s4", 3, "yaw_rad", 1, "yaw_rate_rad_s", 1, "yaw_accel_rad_s2", 1)


def _flat(px: float, py: float, pz: float, vx: float, vy: float, vz: float,
          ax: float, ay: float, az: float, jx: float, jy: float, jz: float,
          sx: float, sy: float, sz: float,
          yaw: float, yaw_rate: float, yaw_accel: float) -> tuple[float, ...]:
    """The 18 floats a trajectory computes, as `values` gives them (FLAT_VALUES' order),
    tested finite by their sum (a NaN or an infinity makes it non-finite; so can an
    overflow of finite values): then FlatOutput's checking constructor tests each, and
    raises its usual ValueError naming the field."""
    values = (px, py, pz, vx, vy, vz, ax, ay, az, jx, jy, jz, sx, sy, sz,
              yaw, yaw_rate, yaw_accel)
    if not math.isfinite(sum(values)):
        FlatOutput(values[0:3], values[3:6], values[6:9], values[9:12], values[12:15],
                   yaw, yaw_rate, yaw_accel)
    return values


def flat_output(values: tuple[float, ...]) -> FlatOutput:
    """The FlatOutput record of a trajectory's 18 checked floats (`values`), built at the
    edge for code that wants arrays: the five vectors are read-only views of one buffer
    (`read_only_vector`), and the checking constructor is skipped (it cost about 11 us of
    its 15)."""
    b = read_only_vector(*values[:15])
    out = _new_flat(FlatOutput)
    set_p, set_v, set_a, set_j, set_s, set_yaw, set_rate, set_accel = _FLAT_SETTERS
    set_p(out, b[0:3])
    set_v(out, b[3:6])
    set_a(out, b[6:9])
    set_j(out, b[9:12])
    set_s(out, b[12:15])
    set_yaw(out, float(values[15]))
    set_rate(out, float(values[16]))
    set_accel(out, float(values[17]))
    return out


def flat_values(ref: FlatOutput) -> tuple[float, ...]:
    """A FlatOutput's 18 floats in FLAT_VALUES' order (the inverse of `flat_output`)."""
    return (*ref.position_m.tolist(), *ref.velocity_m_s.tolist(),
            *ref.acceleration_m_s2.tolist(), *ref.jerk_m_s3.tolist(), *ref.snap_m_s4.tolist(),
            float(ref.yaw_rad), float(ref.yaw_rate_rad_s), float(ref.yaw_accel_rad_s2))


_new_flat = object.__new__
#: the slots' own setters, in field order: a quarter cheaper than object.__setattr__ by name
_FLAT_SETTERS = tuple(FlatOutput.__dict__[name].__set__
                      for name in (*_FLAT_VECTOR_FIELDS, *_FLAT_SCALAR_FIELDS))


@runtime_checkable
class Trajectory(Protocol):
    """A pure reference trajectory in the paper world frame (x north, y west, z up)."""

    def values(self, t_s: float) -> tuple[float, ...]:
        """Reference at time ``t_s`` [s] as 18 floats (FLAT_VALUES' order): the float path
        the controller reads every tick; ``t_s < 0`` holds the ``t = 0`` value."""
        ...

    def update(self, t_s: float) -> FlatOutput:
        """The record of ``values(t_s)``."""
        ...

    @property
    def duration_s(self) -> float | None:
        """Natural length of the trajectory [s], or ``None`` if unbounded."""
        ...


class FlatTrajectory:
    """What a trajectory with `values` inherits: `update`, the record of its floats."""

    __slots__ = ()

    def values(self, t_s: float) -> tuple[float, ...]:
        raise NotImplementedError

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s] as a FlatOutput (`flat_output` of `values`)."""
        return flat_output(self.values(t_s))


def _rest_values(position: Vec3, yaw: float) -> tuple[float, ...]:
    x, y, z = position
    return _flat(x, y, z, *(0.0,) * 12, yaw, 0.0, 0.0)


# ---------------------------------------------------------------------------
# Polynomial / phase helpers (all analytic)
# ---------------------------------------------------------------------------


def _septic(u: float) -> tuple[float, float, float, float, float]:
    """Rest-to-rest septic ``s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`` and its
    first four derivatives with respect to ``u`` (for ``0 <= u <= 1``).

    ``s(0)=0``, ``s(1)=1``; s', s'', s''' vanish at both ends; the peak of
    ``s'`` is ``s'(1/2) = 35/16``.
    """
    v = 1.0 - u
    u2 = u * u
    s = u2 * u2 * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u)))
    s1 = 140.0 * u2 * u * v * v * v
    s2 = 420.0 * u2 * v * v * (1.0 - 2.0 * u)
    s3 = 840.0 * u * (1.0 + u * (-6.0 + u * (10.0 - 5.0 * u)))
    s4 = 840.0 * (1.0 + u * (-12.0 + u * (30.0 - 20.0 * u)))
    return s, s1, s2, s3, s4


def _septic_integral(u: float) -> float:
    """``integral_0^u s(v) dv = 7u^5 - 14u^6 + 10u^7 - 2.5u^8`` (equals 1/2 at u=1)."""
    u2 = u * u
    return u2 * u2 * u * (7.0 + u * (-14.0 + u * (10.0 - 2.5 * u)))


def _ramped_phase(
    t: float, omega: float, ramp_s: float
) -> tuple[float, float, float, float, float]:
    """Phase ``theta(t)`` [rad] and its first four derivatives.

    The angular speed rises from 0 to ``omega`` [rad/s] over ``ramp_s`` [s]
    following the septic ``s(t/ramp_s)``, so the angular speed and its first
    three derivatives are continuous everywhere (position is C^4, i.e. snap is
    continuous).  ``ramp_s == 0`` means constant speed from ``t = 0``.
    """
    if t >= ramp_s:
        return omega * (t - 0.5 * ramp_s), omega, 0.0, 0.0, 0.0
    u = t / ramp_s
    s, s1, s2, s3, _ = _septic(u)
    return (
        omega * ramp_s * _septic_integral(u),
        omega * s,
        omega * s1 / ramp_s,
        omega * s2 / (ramp_s * ramp_s),
        omega * s3 / (ramp_s * ramp_s * ramp_s),
    )


def _phasor_derivatives(
    th0: float, th1: float, th2: float, th3: float, th4: float
) -> tuple[float, ...]:
    """Derivatives 0..4 of ``exp(i theta(t))`` given theta and its derivatives, as the
    real and imaginary parts of each (10 floats: re0, im0, ..., re4, im4).

    Real parts are the derivatives of ``cos(theta)``, imaginary parts those of
    ``sin(theta)`` (Faa di Bruno for the exponential). Each product is complex
    multiplication written out on floats, term for term as CPython's complex product
    computes it (``(a + bi)(c + di) = (ac - bd) + (ad + bc)i``), so the numbers are those
    of complex arithmetic, bit for bit, without its objects.
    """
    er, ei = math.cos(th0), math.sin(th0)
    a = th1 * th1
    b2r, b2i = -a, th2
    b3r, b3i = -3.0 * th1 * th2, th3 - a * th1
    b4r, b4i = a * a - 3.0 * th2 * th2 - 4.0 * th1 * th3, th4 - 6.0 * a * th2
    return (
        er, ei,
        er * 0.0 - ei * th1, er * th1 + ei * 0.0,
        er * b2r - ei * b2i, er * b2i + ei * b2r,
        er * b3r - ei * b3i, er * b3i + ei * b3r,
        er * b4r - ei * b4i, er * b4i + ei * b4r,
    )


#: Ratio of peak speed to mean speed of the rest-to-rest septic, ``s'(1/2)``.
SEPTIC_PEAK_RATIO = 35.0 / 16.0
