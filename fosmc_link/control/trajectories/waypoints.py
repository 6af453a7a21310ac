"""Rest-to-rest septic segments through waypoints (paper world frame, z up)."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fosmc_link.control.trajectories.base import (
    SEPTIC_PEAK_RATIO,
    FlatTrajectory,
    Vec3,
    _as_float,
    _check_time,
    _flat,
    _non_negative,
    _positive,
    _rest_values,
    _septic,
)


@dataclass(frozen=True, slots=True)
class Waypoints(FlatTrajectory):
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
    _rest: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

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
            seg_T = self._durations_at_speed(points, speed)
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
            tuple(_rest_values(p, y) for p, y in zip(points, yaw_tuple, strict=True)),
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
    def _durations_at_speed(points: tuple[Vec3, ...], speed: float) -> tuple[float, ...]:
        """Segment durations [s] whose septic peaks at `speed` [m/s] mid-segment."""
        seg = []
        for i in range(len(points) - 1):
            dist = math.dist(points[i], points[i + 1])
            if dist == 0.0:
                raise ValueError(
                    f"points_m[{i}] and points_m[{i + 1}] coincide; with speed_m_s "
                    "consecutive waypoints must differ (use segment_durations_s)"
                )
            seg.append(SEPTIC_PEAK_RATIO * dist / speed)
        return tuple(seg)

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

    def values(self, t_s: float) -> tuple[float, ...]:
        """Reference at ``t_s`` [s] as 18 floats; ``t_s < 0`` returns ``values(0.0)``."""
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
