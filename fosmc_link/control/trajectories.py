"""Reference trajectories for the fractional-order sliding-mode quadrotor controller.

Every trajectory is *pure*: :meth:`update` maps a time in seconds to a
:class:`FlatOutput` (position and its first four time derivatives plus yaw and
its first two derivatives).  There are no clocks, files or hidden state.

Frame and units
---------------
All quantities are expressed in the world frame of Shi et al., "Adaptive
Fractional-Order Sliding Mode Control ... of a Quadrotor", IEEE Access 2020:

* ``x`` forward / north, ``y`` left / west, ``z`` **up** (right-handed);
* lengths in metres, time in seconds, angles in radians;
* yaw ``psi`` is the rotation about the up (``z``) axis, positive
  counter-clockwise seen from above (from ``x`` towards ``y``).

Conventions shared by all trajectories
--------------------------------------
* All derivatives are analytic (closed form), never finite differences.
* ``update(t_s)`` raises :class:`ValueError` for a non-finite ``t_s``.
* For ``t_s < 0`` the value at ``t = 0`` is held: ``update(t_s)`` returns
  exactly ``update(0.0)`` (derivatives included).
* The arrays of a :class:`FlatOutput` are float64, shape ``(3,)`` and
  read-only, so the frozen dataclass really is immutable.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fosmc_link.control.frames import all_finite, read_only_vector

__all__ = [
    "TRAJECTORY_KINDS",
    "Circle",
    "FigureEight",
    "FlatOutput",
    "Hover",
    "PaperHelix",
    "Trajectory",
    "Waypoints",
    "make_trajectory",
]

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


def _flat(px: float, py: float, pz: float, vx: float, vy: float, vz: float,
          ax: float, ay: float, az: float, jx: float, jy: float, jz: float,
          sx: float, sy: float, sz: float,
          yaw: float, yaw_rate: float, yaw_accel: float) -> FlatOutput:
    """A FlatOutput from the 18 floats a trajectory computes (issue 7: update() runs every
    control tick, and FlatOutput's checking constructor cost about 11 us of its 15).

    The five vectors are read-only views of one buffer (`read_only_vector`); the values are
    tested finite in one pass, and a non-finite one goes through the checking constructor,
    which raises its usual ValueError."""
    if not all_finite(px, py, pz, vx, vy, vz, ax, ay, az, jx, jy, jz, sx, sy, sz,
                      yaw, yaw_rate, yaw_accel):
        return FlatOutput((px, py, pz), (vx, vy, vz), (ax, ay, az), (jx, jy, jz),
                          (sx, sy, sz), yaw, yaw_rate, yaw_accel)
    b = read_only_vector(px, py, pz, vx, vy, vz, ax, ay, az, jx, jy, jz, sx, sy, sz)
    out = _new_flat(FlatOutput)
    _set(out, "position_m", b[0:3])
    _set(out, "velocity_m_s", b[3:6])
    _set(out, "acceleration_m_s2", b[6:9])
    _set(out, "jerk_m_s3", b[9:12])
    _set(out, "snap_m_s4", b[12:15])
    _set(out, "yaw_rad", float(yaw))
    _set(out, "yaw_rate_rad_s", float(yaw_rate))
    _set(out, "yaw_accel_rad_s2", float(yaw_accel))
    return out


_new_flat = object.__new__
_set = object.__setattr__


@runtime_checkable
class Trajectory(Protocol):
    """A pure reference trajectory in the paper world frame (x north, y west, z up)."""

    def update(self, t_s: float) -> FlatOutput:
        """Reference at time ``t_s`` [s]; ``t_s < 0`` holds the ``t = 0`` value."""
        ...

    @property
    def duration_s(self) -> float | None:
        """Natural length of the trajectory [s], or ``None`` if unbounded."""
        ...


def _rest_output(position: Vec3, yaw: float) -> FlatOutput:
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
) -> tuple[complex, complex, complex, complex, complex]:
    """Derivatives 0..4 of ``exp(i theta(t))`` given theta and its derivatives.

    Real parts are the derivatives of ``cos(theta)``, imaginary parts those of
    ``sin(theta)`` (Faa di Bruno for the exponential).
    """
    e = complex(math.cos(th0), math.sin(th0))
    a = th1 * th1
    return (
        e,
        e * complex(0.0, th1),
        e * complex(-a, th2),
        e * complex(-3.0 * th1 * th2, th3 - a * th1),
        e * complex(a * a - 3.0 * th2 * th2 - 4.0 * th1 * th3, th4 - 6.0 * a * th2),
    )


# ---------------------------------------------------------------------------
# Trajectories
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Hover:
    """Stationary reference at ``position_m`` [m] with constant yaw ``yaw_rad`` [rad].

    Paper world frame (x north, y west, z up).  All derivatives are zero;
    ``duration_s`` is ``None`` (unbounded).
    """

    position_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    _output: FlatOutput = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        position = _as_vec3(self.position_m, "position_m")
        yaw = _as_float(self.yaw_rad, "yaw_rad")
        object.__setattr__(self, "position_m", position)
        object.__setattr__(self, "yaw_rad", yaw)
        object.__setattr__(self, "_output", _rest_output(position, yaw))

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s] (the same immutable object for every time)."""
        _check_time(t_s)
        return self._output


@dataclass(frozen=True, slots=True)
class PaperHelix:
    """Helix of Shi et al. (IEEE Access 2020), Example 1, paper world frame (z up).

    With ``D = duration_s``::

        tau(t)   = 2 t - t^2 / D          (D = 40 s: tau = -0.025 t^2 + 2 t)
        theta(t) = pi * tau / D           (D = 40 s: pi * tau / 40)
        x = radius_m * cos(theta),  y = radius_m * sin(theta),  z = climb_rate_m_s * t

    With the defaults (radius 1 m, climb 2 m/s, D = 40 s, yaw 0) this is exactly
    the paper's reference: at ``t = 0`` it is at (1, 0, 0) m with velocity
    (0, 2*pi/40, 2) m/s, while the paper's vehicle starts at rest at the
    origin (kept as in the paper).  Half a turn is completed at ``t = D``
    where the horizontal velocity vanishes.  Beyond ``duration_s`` the same
    formulas are evaluated unchanged.  Yaw is the constant ``yaw_rad``.
    """

    radius_m: float = 1.0
    climb_rate_m_s: float = 2.0
    duration_s: float = 40.0
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", _positive(self.radius_m, "radius_m"))
        object.__setattr__(self, "climb_rate_m_s", _as_float(self.climb_rate_m_s, "climb_rate_m_s"))
        object.__setattr__(self, "duration_s", _positive(self.duration_s, "duration_s"))
        object.__setattr__(self, "yaw_rad", _as_float(self.yaw_rad, "yaw_rad"))

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        d = self.duration_s
        k = math.pi / d
        th0 = k * (2.0 * t - t * t / d)
        th1 = k * (2.0 - 2.0 * t / d)
        th2 = -2.0 * k / d
        e0, e1, e2, e3, e4 = _phasor_derivatives(th0, th1, th2, 0.0, 0.0)
        r = self.radius_m
        c = self.climb_rate_m_s
        return _flat(
            r * e0.real, r * e0.imag, c * t,
            r * e1.real, r * e1.imag, c,
            r * e2.real, r * e2.imag, 0.0,
            r * e3.real, r * e3.imag, 0.0,
            r * e4.real, r * e4.imag, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )


@dataclass(frozen=True, slots=True)
class Circle:
    """Horizontal circle at constant altitude, paper world frame (x north, y west, z up).

    ``position = center_m + radius_m * (cos(theta), sin(theta), 0)``: the
    reference starts at ``center_m + (radius_m, 0, 0)`` and turns
    counter-clockwise seen from above (from +x towards +y).  At full speed
    one revolution takes ``period_s`` [s] (angular speed ``2*pi/period_s``).

    ``ramp_s`` [s] (default 3 s): the angular speed rises smoothly from 0 to
    full speed over ``ramp_s`` following the rest-to-rest septic profile, so
    the reference starts at rest (zero velocity, acceleration, jerk, snap)
    and position is C^4 everywhere.  ``ramp_s = 0`` starts at full speed.
    Yaw is the constant ``yaw_rad``; ``duration_s`` is ``None`` (unbounded).
    """

    radius_m: float = 1.0
    period_s: float = 10.0
    center_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    ramp_s: float = 3.0
    _omega: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", _positive(self.radius_m, "radius_m"))
        object.__setattr__(self, "period_s", _positive(self.period_s, "period_s"))
        object.__setattr__(self, "center_m", _as_vec3(self.center_m, "center_m"))
        object.__setattr__(self, "yaw_rad", _as_float(self.yaw_rad, "yaw_rad"))
        object.__setattr__(self, "ramp_s", _non_negative(self.ramp_s, "ramp_s"))
        object.__setattr__(self, "_omega", 2.0 * math.pi / self.period_s)

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        e0, e1, e2, e3, e4 = _phasor_derivatives(*_ramped_phase(t, self._omega, self.ramp_s))
        r = self.radius_m
        cx, cy, cz = self.center_m
        return _flat(
            cx + r * e0.real, cy + r * e0.imag, cz,
            r * e1.real, r * e1.imag, 0.0,
            r * e2.real, r * e2.imag, 0.0,
            r * e3.real, r * e3.imag, 0.0,
            r * e4.real, r * e4.imag, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )


@dataclass(frozen=True, slots=True)
class FigureEight:
    """Lissajous 1:2 figure-eight at constant altitude, paper world frame (z up).

    ``x = cx + amplitude_x_m * sin(theta)``, ``y = cy + amplitude_y_m * sin(2 theta)``,
    ``z = cz``.  The curve spans ``[-amplitude_x_m, amplitude_x_m]`` in x and
    ``[-amplitude_y_m, amplitude_y_m]`` in y about ``center_m``; it starts at
    the centre (the crossing point), heading +x and +y.  At full speed one
    full figure-eight takes ``period_s`` [s].

    ``ramp_s`` [s] (default 3 s) ramps the phase rate from 0 exactly as in
    :class:`Circle`, so the reference starts at rest.  Yaw is the constant
    ``yaw_rad``; ``duration_s`` is ``None`` (unbounded).
    """

    amplitude_x_m: float = 2.0
    amplitude_y_m: float = 1.0
    period_s: float = 20.0
    center_m: Vec3 = (0.0, 0.0, 2.0)
    yaw_rad: float = 0.0
    ramp_s: float = 3.0
    _omega: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude_x_m", _positive(self.amplitude_x_m, "amplitude_x_m"))
        object.__setattr__(self, "amplitude_y_m", _positive(self.amplitude_y_m, "amplitude_y_m"))
        object.__setattr__(self, "period_s", _positive(self.period_s, "period_s"))
        object.__setattr__(self, "center_m", _as_vec3(self.center_m, "center_m"))
        object.__setattr__(self, "yaw_rad", _as_float(self.yaw_rad, "yaw_rad"))
        object.__setattr__(self, "ramp_s", _non_negative(self.ramp_s, "ramp_s"))
        object.__setattr__(self, "_omega", 2.0 * math.pi / self.period_s)

    @property
    def duration_s(self) -> float | None:
        """Unbounded: always ``None``."""
        return None

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        th = _ramped_phase(t, self._omega, self.ramp_s)
        p = _phasor_derivatives(*th)
        q = _phasor_derivatives(*(2.0 * v for v in th))
        ax = self.amplitude_x_m
        ay = self.amplitude_y_m
        cx, cy, cz = self.center_m
        return _flat(
            cx + ax * p[0].imag, cy + ay * q[0].imag, cz,
            ax * p[1].imag, ay * q[1].imag, 0.0,
            ax * p[2].imag, ay * q[2].imag, 0.0,
            ax * p[3].imag, ay * q[3].imag, 0.0,
            ax * p[4].imag, ay * q[4].imag, 0.0,
            self.yaw_rad, 0.0, 0.0,
        )


#: Ratio of peak speed to mean speed of the rest-to-rest septic, ``s'(1/2)``.
SEPTIC_PEAK_RATIO = 35.0 / 16.0


@dataclass(frozen=True, slots=True)
class Waypoints:
    """Rest-to-rest septic segments through waypoints, paper world frame (z up).

    Schedule: the reference is at ``points_m[0]`` at ``t = 0``.  At every
    waypoint (the first included) it holds for ``hold_s`` [s], then moves to
    the next waypoint along a straight line with the rest-to-rest septic
    ``p = p_i + (p_{i+1} - p_i) s(u)``, ``u = (t - t_depart_i) / T_i``,
    ``s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7``.  Velocity, acceleration and
    jerk are zero at every waypoint and continuous everywhere (snap jumps at
    segment ends).  After the last waypoint it holds forever.

    Segment durations ``T_i`` [s] come from exactly one of:

    * ``speed_m_s``: ``T_i = (35/16) * |p_{i+1} - p_i| / speed_m_s`` so the
      peak speed of every segment (reached mid-segment) equals ``speed_m_s``
      [m/s]; consecutive waypoints must then be distinct;
    * ``segment_durations_s``: ``len(points_m) - 1`` positive durations.

    With a single waypoint neither is needed (the trajectory is a hover).

    Yaw: ``yaw_rad`` is either one constant [rad] or one yaw per waypoint,
    interpolated with the same septic on each segment.  Values are used as
    given (no angle wrapping), so pass unwrapped angles to choose the turn
    direction.

    ``duration_s`` is the arrival time at the last waypoint,
    ``sum(T_i) + (n - 1) * hold_s`` for ``n`` waypoints;
    ``arrival_times_s[i]`` is the arrival time at waypoint ``i``.
    """

    points_m: Sequence[Sequence[float]]
    speed_m_s: float | None = None
    segment_durations_s: Sequence[float] | None = None
    hold_s: float = 0.0
    yaw_rad: float | Sequence[float] = 0.0
    _points: tuple[Vec3, ...] = field(init=False, repr=False, compare=False)
    _yaws: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _seg_T: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _arrive: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _depart: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _rest: tuple[FlatOutput, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        points = self._validate_points(self.points_m)
        n = len(points)
        hold = _non_negative(self.hold_s, "hold_s")
        yaws = self._validate_yaws(self.yaw_rad, n)

        speed = None if self.speed_m_s is None else _positive(self.speed_m_s, "speed_m_s")
        durations: tuple[float, ...] | None = None
        if self.segment_durations_s is not None:
            durations = self._validate_durations(self.segment_durations_s, n)
        if speed is not None and durations is not None:
            raise ValueError("give exactly one of speed_m_s or segment_durations_s, not both")
        if n > 1 and speed is None and durations is None:
            raise ValueError(
                "with more than one waypoint, give speed_m_s (> 0) or segment_durations_s"
            )

        seg_T: tuple[float, ...]
        if durations is not None:
            seg_T = durations
        elif n > 1:
            assert speed is not None
            seg = []
            for i in range(n - 1):
                dist = math.dist(points[i], points[i + 1])
                if dist == 0.0:
                    raise ValueError(
                        f"points_m[{i}] and points_m[{i + 1}] coincide; with speed_m_s "
                        "consecutive waypoints must differ (use segment_durations_s)"
                    )
                seg.append(SEPTIC_PEAK_RATIO * dist / speed)
            seg_T = tuple(seg)
        else:
            seg_T = ()

        arrive = [0.0]
        depart = []
        for T in seg_T:
            depart.append(arrive[-1] + hold)
            arrive.append(depart[-1] + T)

        object.__setattr__(self, "points_m", points)
        object.__setattr__(self, "speed_m_s", speed)
        object.__setattr__(self, "segment_durations_s", durations)
        object.__setattr__(self, "hold_s", hold)
        object.__setattr__(self, "yaw_rad", yaws)
        object.__setattr__(self, "_points", points)
        yaw_tuple = yaws if isinstance(yaws, tuple) else (yaws,) * n
        object.__setattr__(self, "_yaws", yaw_tuple)
        object.__setattr__(self, "_seg_T", seg_T)
        object.__setattr__(self, "_arrive", tuple(arrive))
        object.__setattr__(self, "_depart", tuple(depart))
        object.__setattr__(
            self,
            "_rest",
            tuple(_rest_output(p, y) for p, y in zip(points, yaw_tuple, strict=True)),
        )

    @staticmethod
    def _validate_points(value: object) -> tuple[Vec3, ...]:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                "points_m must be a sequence of (3,) points in metres "
                f"(shape (N, 3), N >= 1), got {value!r}"
            ) from None
        if arr.size == 0:
            raise ValueError("points_m must contain at least 1 waypoint, got 0")
        if arr.shape == (3,):
            raise ValueError(
                "points_m must be a sequence of points with shape (N, 3), got one "
                "bare point of shape (3,); wrap a single point as [point]"
            )
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"points_m must have shape (N, 3) with N >= 1, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("points_m must contain only finite numbers")
        return tuple((float(r[0]), float(r[1]), float(r[2])) for r in arr)

    @staticmethod
    def _validate_yaws(value: object, n: int) -> float | tuple[float, ...]:
        try:
            items = tuple(value)  # type: ignore[call-overload]
        except TypeError:
            # Not iterable (a number, or a 0-d array): one yaw for every waypoint.
            return _as_float(value, "yaw_rad")
        yaws = tuple(_as_float(v, f"yaw_rad[{i}]") for i, v in enumerate(items))
        if len(yaws) != n:
            raise ValueError(
                f"yaw_rad must be one number or one yaw per waypoint ({n} values), "
                f"got {len(yaws)} values"
            )
        return yaws

    @staticmethod
    def _validate_durations(value: object, n: int) -> tuple[float, ...]:
        try:
            items = tuple(value)  # type: ignore[call-overload]
        except TypeError:
            raise ValueError(
                f"segment_durations_s must be a sequence of {n - 1} positive durations [s], "
                f"got {value!r}"
            ) from None
        out = tuple(_positive(v, f"segment_durations_s[{i}]") for i, v in enumerate(items))
        if len(out) != n - 1:
            raise ValueError(
                f"segment_durations_s must have len(points_m) - 1 = {n - 1} entries, got {len(out)}"
            )
        return out

    @property
    def duration_s(self) -> float:
        """Arrival time at the last waypoint [s]."""
        return self._arrive[-1]

    @property
    def arrival_times_s(self) -> tuple[float, ...]:
        """Arrival time [s] at each waypoint (``arrival_times_s[0] == 0``)."""
        return self._arrive

    @property
    def departure_times_s(self) -> tuple[float, ...]:
        """Departure time [s] from each waypoint but the last (arrival + ``hold_s``)."""
        return self._depart

    @property
    def segment_times_s(self) -> tuple[float, ...]:
        """Duration [s] of each moving segment."""
        return self._seg_T

    def update(self, t_s: float) -> FlatOutput:
        """Reference at ``t_s`` [s]; ``t_s < 0`` returns ``update(0.0)``."""
        t = _check_time(t_s)
        arrive = self._arrive
        if t >= arrive[-1]:
            return self._rest[-1]
        k = bisect.bisect_right(arrive, t) - 1
        t0 = self._depart[k]
        if t < t0:
            return self._rest[k]
        T = self._seg_T[k]
        s, s1, s2, s3, s4 = _septic((t - t0) / T)
        p0 = self._points[k]
        p1 = self._points[k + 1]
        dx = p1[0] - p0[0]
        dy = p1[1] - p0[1]
        dz = p1[2] - p0[2]
        d1 = s1 / T
        d2 = s2 / (T * T)
        d3 = s3 / (T * T * T)
        d4 = s4 / (T * T * T * T)
        y0 = self._yaws[k]
        dyaw = self._yaws[k + 1] - y0
        return _flat(
            p0[0] + dx * s, p0[1] + dy * s, p0[2] + dz * s,
            dx * d1, dy * d1, dz * d1,
            dx * d2, dy * d2, dz * d2,
            dx * d3, dy * d3, dz * d3,
            dx * d4, dy * d4, dz * d4,
            y0 + dyaw * s, dyaw * d1, dyaw * d2,
        )


# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

_KINDS: Mapping[str, Callable[..., Any]] = {
    "hover": Hover,
    "paper_helix": PaperHelix,
    "circle": Circle,
    "figure8": FigureEight,
    "waypoints": Waypoints,
}

#: Accepted ``kind`` strings of :func:`make_trajectory`.
TRAJECTORY_KINDS: tuple[str, ...] = tuple(_KINDS)


def _init_params(cls: Any) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


def make_trajectory(kind: str, **params: Any) -> Trajectory:
    """Build a trajectory by name.

    Args:
        kind: one of ``"hover"``, ``"paper_helix"``, ``"circle"``, ``"figure8"``,
            ``"waypoints"``.
        **params: constructor parameters of the corresponding class
            (:class:`Hover`, :class:`PaperHelix`, :class:`Circle`,
            :class:`FigureEight`, :class:`Waypoints`); units as in their names.

    Raises:
        ValueError: unknown ``kind``, unknown parameter name (the message lists
            the allowed ones), or an invalid parameter value.
    """
    if not isinstance(kind, str) or kind not in _KINDS:
        raise ValueError(
            f"unknown trajectory kind {kind!r}; allowed kinds: {', '.join(TRAJECTORY_KINDS)}"
        )
    cls = _KINDS[kind]
    allowed = _init_params(cls)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for trajectory kind {kind!r}; "
            f"allowed parameters: {', '.join(allowed)}"
        )
    if kind == "waypoints" and "points_m" not in params:
        raise ValueError("trajectory kind 'waypoints' requires parameter points_m")
    traj: Trajectory = cls(**params)
    return traj
