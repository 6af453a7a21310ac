"""Contract tests for fosmc_link.control.trajectories (paper world frame: x north, y west, z up)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pytest

from fosmc_link.control.trajectories import (
    TRAJECTORY_KINDS,
    Circle,
    FigureEight,
    FlatOutput,
    Hover,
    PaperHelix,
    Trajectory,
    Waypoints,
    flat_output,
    make_trajectory,
)

# Central differences: truncation ~ h^2/6 * f''' and round-off ~ eps*|f|/h.
# With h = 1e-4 both stay below ~1e-8 of the derivative scales used here,
# comfortably inside the 1e-5 relative tolerance.
H = 1e-4
RTOL = 1e-5

WAYPOINT_POINTS = ((0.0, 0.0, 0.0), (3.0, 4.0, 0.0), (3.0, 4.0, 2.0), (-1.0, 1.0, 5.0))
WAYPOINT_YAWS = (0.0, 1.0, -0.5, 2.5)


def _waypoints(hold_s: float = 0.5) -> Waypoints:
    return Waypoints(WAYPOINT_POINTS, speed_m_s=1.5, hold_s=hold_s, yaw_rad=WAYPOINT_YAWS)


_VECTORS = ("position_m", "velocity_m_s", "acceleration_m_s2", "jerk_m_s3", "snap_m_s4")
_SCALARS = ("yaw_rad", "yaw_rate_rad_s", "yaw_accel_rad_s2")


def _chains(out: FlatOutput) -> tuple[list[np.ndarray], list[float]]:
    vec = [
        out.position_m,
        out.velocity_m_s,
        out.acceleration_m_s2,
        out.jerk_m_s3,
        out.snap_m_s4,
    ]
    yaw = [out.yaw_rad, out.yaw_rate_rad_s, out.yaw_accel_rad_s2]
    return vec, yaw


def _scales(traj: Trajectory, t_end: float) -> tuple[list[float], list[float]]:
    """Largest magnitude of every derivative over [0, t_end] (floor 1 for zeros)."""
    vec_max = [0.0] * 5
    yaw_max = [0.0] * 3
    for t in np.linspace(0.0, t_end, 2001):
        vec, yaw = _chains(traj.update(float(t)))
        vec_max = [max(m, float(np.linalg.norm(v))) for m, v in zip(vec_max, vec, strict=True)]
        yaw_max = [max(m, abs(y)) for m, y in zip(yaw_max, yaw, strict=True)]
    return [m or 1.0 for m in vec_max], [m or 1.0 for m in yaw_max]


def _check_fd(
    traj: Trajectory,
    times: Iterable[float],
    t_end: float,
    vec_orders: int = 4,
    yaw_orders: int = 2,
) -> int:
    """Compare derivative k+1 with the central difference of derivative k.

    Error allowed: RTOL * (|analytic| + scale), scale = the derivative's peak
    magnitude, so zero crossings do not make the check meaningless.  Returns
    the number of comparisons made so callers can assert coverage.
    """
    vec_scale, yaw_scale = _scales(traj, t_end)
    n = 0
    for t in times:
        vec_lo, yaw_lo = _chains(traj.update(t - H))
        vec_hi, yaw_hi = _chains(traj.update(t + H))
        vec_mid, yaw_mid = _chains(traj.update(t))
        for k in range(vec_orders):
            fd = (vec_hi[k] - vec_lo[k]) / (2.0 * H)
            exact = vec_mid[k + 1]
            err = np.abs(fd - exact)
            bound = RTOL * (np.abs(exact) + vec_scale[k + 1])
            assert np.all(err <= bound), (type(traj).__name__, t, k + 1, fd, exact)
            n += 1
        for k in range(yaw_orders):
            fd_y = (yaw_hi[k] - yaw_lo[k]) / (2.0 * H)
            exact_y = yaw_mid[k + 1]
            assert abs(fd_y - exact_y) <= RTOL * (abs(exact_y) + yaw_scale[k + 1]), (
                type(traj).__name__,
                t,
                "yaw",
                k + 1,
                fd_y,
                exact_y,
            )
            n += 1
    return n


def _sample_times(t_end: float, n: int = 60, seed: int = 7) -> list[float]:
    rng = np.random.default_rng(seed)
    grid = np.linspace(3.0 * H, t_end, n)
    return [float(t) for t in np.concatenate([grid, rng.uniform(3.0 * H, t_end, n)])]


# ---------------------------------------------------------------------------
# Finite-difference consistency of the analytic derivatives, every kind
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("traj", "t_end"),
    [
        (Hover((1.0, -2.0, 3.0), 0.3), 10.0),
        (PaperHelix(), 40.0),
        (PaperHelix(radius_m=2.5, climb_rate_m_s=-0.5, duration_s=25.0), 25.0),
        (Circle(radius_m=1.5, period_s=8.0, center_m=(1.0, 2.0, 3.0)), 30.0),
        (Circle(radius_m=1.0, period_s=5.0, ramp_s=0.0), 20.0),
        (FigureEight(amplitude_x_m=2.0, amplitude_y_m=1.0, period_s=12.0), 40.0),
        (FigureEight(ramp_s=0.0), 40.0),
    ],
    ids=["hover", "helix", "helix_scaled", "circle", "circle_noramp", "fig8", "fig8_noramp"],
)
def test_derivatives_match_finite_differences(traj: Trajectory, t_end: float) -> None:
    n = _check_fd(traj, _sample_times(t_end), t_end)
    assert n == 120 * 6


@pytest.mark.parametrize("cls", [Circle, FigureEight])
def test_ramp_derivatives_near_and_at_ramp_end(cls: type[Circle] | type[FigureEight]) -> None:
    traj = cls(ramp_s=2.5)
    # Stencils wholly inside the ramp or wholly after it: all four orders.
    n = _check_fd(traj, [2.5 - 2 * H, 2.5 + 2 * H, 0.1, 1.25, 2.4], 10.0)
    # At the ramp end (and at t = 0) snap is continuous but its derivative is not,
    # so the central difference is exact to O(h^2) up to jerk only.
    n += _check_fd(traj, [0.0, 2.5], 10.0, vec_orders=3)
    assert n == 5 * 6 + 2 * 5


def test_waypoint_derivatives_including_segment_boundaries() -> None:
    traj = _waypoints(hold_s=0.5)
    t_end = traj.duration_s + 2.0
    boundaries = [t for t in traj.arrival_times_s + traj.departure_times_s if t > 0.0]
    assert len(boundaries) == 6
    n = _check_fd(traj, _sample_times(t_end), t_end)
    # Just beside each boundary the stencil stays in one piece: all orders.
    near = [b + d for b in boundaries for d in (-2 * H, 2 * H)]
    n += _check_fd(traj, near, t_end)
    # Exactly at a boundary snap jumps, so velocity and acceleration (and the yaw
    # derivatives, whose next derivative is continuous) are the exact checks.
    n += _check_fd(traj, boundaries, t_end, vec_orders=2)
    assert n == 120 * 6 + 12 * 6 + 6 * 4


def test_waypoint_derivatives_without_hold() -> None:
    traj = _waypoints(hold_s=0.0)
    t_end = traj.duration_s + 1.0
    n = _check_fd(traj, _sample_times(t_end, seed=11), t_end)
    n += _check_fd(traj, [b + d for b in traj.arrival_times_s[1:] for d in (-2 * H, 2 * H)], t_end)
    assert n == 120 * 6 + 6 * 6


@dataclasses.dataclass(frozen=True)
class _Perturbed:
    """A trajectory whose derivative of one order is off by a relative ``factor``."""

    inner: Trajectory
    field_name: str
    factor: float

    @property
    def duration_s(self) -> float | None:
        return self.inner.duration_s

    def update(self, t_s: float) -> FlatOutput:
        out = self.inner.update(t_s)
        value = getattr(out, self.field_name) * self.factor
        return dataclasses.replace(out, **{self.field_name: value})


@pytest.mark.parametrize(
    "field_name",
    ["velocity_m_s", "acceleration_m_s2", "jerk_m_s3", "snap_m_s4", "yaw_accel_rad_s2"],
)
def test_fd_check_detects_a_small_derivative_error(field_name: str) -> None:
    inner = Waypoints(WAYPOINT_POINTS, speed_m_s=1.5, yaw_rad=WAYPOINT_YAWS)
    t_end = inner.duration_s
    times = _sample_times(t_end - 0.01, n=10)  # keep stencils off the final arrival
    _check_fd(inner, times, t_end)  # passes unperturbed
    with pytest.raises(AssertionError):
        _check_fd(_Perturbed(inner, field_name, 1.0 + 1e-4), times, t_end)


# ---------------------------------------------------------------------------
# PaperHelix against the paper's formulas
# ---------------------------------------------------------------------------


def _paper_reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shi et al. Example 1 written out by hand with the chain rule."""
    tau = -0.025 * t**2 + 2.0 * t
    th = math.pi / 40.0 * tau
    th1 = math.pi / 40.0 * (-0.05 * t + 2.0)
    th2 = math.pi / 40.0 * -0.05
    pos = np.array([math.cos(th), math.sin(th), 2.0 * t])
    vel = np.array([-math.sin(th) * th1, math.cos(th) * th1, 2.0])
    acc = np.array(
        [
            -math.cos(th) * th1**2 - math.sin(th) * th2,
            -math.sin(th) * th1**2 + math.cos(th) * th2,
            0.0,
        ]
    )
    return pos, vel, acc


def test_paper_helix_initial_value_is_the_papers() -> None:
    out = PaperHelix().update(0.0)
    np.testing.assert_allclose(out.position_m, [1.0, 0.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        out.velocity_m_s, [0.0, 2 * math.pi / 40, 2.0], rtol=1e-15, atol=1e-15
    )
    np.testing.assert_allclose(
        out.acceleration_m_s2, [-((math.pi / 20) ** 2), -math.pi / 800, 0.0], rtol=1e-14, atol=1e-15
    )
    assert out.yaw_rad == 0.0
    assert PaperHelix().duration_s == 40.0


@pytest.mark.parametrize("t", [0.0, 3.3, 7.5, 20.0, 31.0, 40.0])
def test_paper_helix_matches_formulas(t: float) -> None:
    out = PaperHelix().update(t)
    pos, vel, acc = _paper_reference(t)
    np.testing.assert_allclose(out.position_m, pos, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(out.velocity_m_s, vel, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(out.acceleration_m_s2, acc, rtol=1e-13, atol=1e-13)


def test_paper_helix_end_of_half_turn_and_scaling() -> None:
    end = PaperHelix().update(40.0)
    np.testing.assert_allclose(end.position_m, [-1.0, 0.0, 80.0], atol=1e-12)
    np.testing.assert_allclose(end.velocity_m_s, [0.0, 0.0, 2.0], atol=1e-15)
    scaled = PaperHelix(radius_m=3.0, climb_rate_m_s=0.5, duration_s=20.0).update(20.0)
    np.testing.assert_allclose(scaled.position_m, [-3.0, 0.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(scaled.velocity_m_s, [0.0, 0.0, 0.5], atol=1e-15)


# ---------------------------------------------------------------------------
# Hover, Circle, FigureEight geometry
# ---------------------------------------------------------------------------


def test_hover_is_stationary() -> None:
    traj = Hover(position_m=(1.0, -2.0, 3.0), yaw_rad=0.7)
    assert traj.duration_s is None
    for t in (0.0, 1.0, 1e6):
        out = traj.update(t)
        np.testing.assert_array_equal(out.position_m, [1.0, -2.0, 3.0])
        for v in _chains(out)[0][1:]:
            np.testing.assert_array_equal(v, np.zeros(3))
        assert (out.yaw_rad, out.yaw_rate_rad_s, out.yaw_accel_rad_s2) == (0.7, 0.0, 0.0)
    np.testing.assert_array_equal(Hover().update(0.0).position_m, [0.0, 0.0, 2.0])


def test_circle_geometry_ramp_and_speed() -> None:
    r, period, ramp = 1.5, 8.0, 3.0
    center = np.array([1.0, 2.0, 3.0])
    traj = Circle(radius_m=r, period_s=period, center_m=tuple(center), yaw_rad=0.4, ramp_s=ramp)
    start = traj.update(0.0)
    np.testing.assert_array_equal(start.position_m, center + [r, 0.0, 0.0])
    for v in _chains(start)[0][1:]:
        np.testing.assert_array_equal(v, np.zeros(3))
    omega = 2 * math.pi / period
    for t in np.linspace(0.0, 40.0, 401):
        out = traj.update(float(t))
        rel = out.position_m - center
        assert math.hypot(rel[0], rel[1]) == pytest.approx(r, rel=1e-13)
        assert rel[2] == 0.0
        assert out.yaw_rad == 0.4
        if t >= ramp:
            assert np.linalg.norm(out.velocity_m_s) == pytest.approx(r * omega, rel=1e-12)
            assert np.linalg.norm(out.acceleration_m_s2) == pytest.approx(r * omega**2, rel=1e-12)
    # After the ramp the phase lags constant speed by ramp/2: back at the start
    # point at t = ramp/2 + period, i.e. the ramp integral is right.
    np.testing.assert_allclose(
        traj.update(ramp / 2 + period).position_m, center + [r, 0.0, 0.0], atol=1e-12
    )
    # Snap is continuous at the end of the ramp.
    lo, hi = traj.update(ramp - 1e-9), traj.update(ramp + 1e-9)
    np.testing.assert_allclose(lo.snap_m_s4, hi.snap_m_s4, atol=1e-7)


def test_circle_without_ramp_starts_at_full_speed() -> None:
    out = Circle(radius_m=2.0, period_s=4.0, ramp_s=0.0).update(0.0)
    np.testing.assert_allclose(out.velocity_m_s, [0.0, 2.0 * 2 * math.pi / 4.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(out.position_m, [2.0, 0.0, 2.0], atol=1e-15)


def test_figure_eight_geometry() -> None:
    ax, ay, period, ramp = 2.0, 0.75, 12.0, 3.0
    center = np.array([0.5, -1.0, 4.0])
    traj = FigureEight(
        amplitude_x_m=ax,
        amplitude_y_m=ay,
        period_s=period,
        center_m=tuple(center),
        yaw_rad=-0.2,
        ramp_s=ramp,
    )
    start = traj.update(0.0)
    np.testing.assert_array_equal(start.position_m, center)
    np.testing.assert_array_equal(start.velocity_m_s, np.zeros(3))
    ts = np.linspace(ramp, ramp + period, 4801)
    rel = np.array([traj.update(float(t)).position_m - center for t in ts])
    assert np.max(np.abs(rel[:, 0])) == pytest.approx(ax, rel=1e-6)
    assert np.max(np.abs(rel[:, 1])) == pytest.approx(ay, rel=1e-6)
    assert np.max(np.abs(rel[:, 0])) <= ax
    np.testing.assert_array_equal(rel[:, 2], 0.0)
    # Crossing point after half a figure, and periodic after the ramp.
    np.testing.assert_allclose(traj.update(ramp / 2 + period / 2).position_m, center, atol=1e-12)
    for t in (ramp, 5.0, 9.1):
        np.testing.assert_allclose(
            traj.update(t + period).position_m, traj.update(t).position_m, atol=1e-12
        )
    assert traj.update(7.0).yaw_rad == -0.2


# ---------------------------------------------------------------------------
# Waypoints schedule, peak speed and continuity
# ---------------------------------------------------------------------------


def _expected_schedule(points: Sequence[Sequence[float]], speed: float, hold: float) -> list[float]:
    arrivals = [0.0]
    for a, b in zip(points[:-1], points[1:], strict=True):
        arrivals.append(arrivals[-1] + hold + 35.0 / 16.0 * math.dist(a, b) / speed)
    return arrivals


def test_waypoints_schedule_and_rest_at_each_waypoint() -> None:
    traj = _waypoints(hold_s=0.5)
    expected = _expected_schedule(WAYPOINT_POINTS, 1.5, 0.5)
    np.testing.assert_allclose(traj.arrival_times_s, expected, rtol=1e-15)
    assert traj.duration_s == pytest.approx(expected[-1], rel=1e-15)
    for t_arr, point, yaw in zip(expected, WAYPOINT_POINTS, WAYPOINT_YAWS, strict=True):
        for t in (t_arr, t_arr + 0.25):  # arrival and mid-hold
            out = traj.update(t)
            np.testing.assert_allclose(out.position_m, point, atol=1e-12)
            for v in (out.velocity_m_s, out.acceleration_m_s2, out.jerk_m_s3):
                np.testing.assert_allclose(v, np.zeros(3), atol=1e-12)
            assert out.yaw_rad == pytest.approx(yaw, abs=1e-12)
            assert out.yaw_rate_rad_s == pytest.approx(0.0, abs=1e-12)
    # Holds forever after the last waypoint.
    late = traj.update(traj.duration_s + 1e4)
    np.testing.assert_array_equal(late.position_m, WAYPOINT_POINTS[-1])
    np.testing.assert_array_equal(late.velocity_m_s, np.zeros(3))
    assert late.yaw_rad == WAYPOINT_YAWS[-1]


def test_waypoints_peak_speed_equals_speed() -> None:
    speed = 1.5
    traj = _waypoints(hold_s=0.5)
    for k, seg_t in enumerate(traj.segment_times_s):
        t0 = traj.departure_times_s[k]
        mid = np.linalg.norm(traj.update(t0 + seg_t / 2).velocity_m_s)
        assert mid == pytest.approx(speed, rel=1e-9)
        dense = max(
            np.linalg.norm(traj.update(float(t)).velocity_m_s)
            for t in np.linspace(t0, t0 + seg_t, 1001)
        )
        assert dense <= speed * (1 + 1e-12)
        assert dense == pytest.approx(speed, rel=1e-9)


def test_waypoints_continuity_across_boundaries() -> None:
    for hold in (0.0, 0.5):
        traj = _waypoints(hold_s=hold)
        boundaries = sorted({t for t in traj.arrival_times_s + traj.departure_times_s if t > 0.0})
        assert len(boundaries) == (3 if hold == 0.0 else 6)
        eps = 1e-9
        max_snap_jump = 0.0
        for b in boundaries:
            lo, _ = _chains(traj.update(b - eps))
            hi, _ = _chains(traj.update(b + eps))
            for k, atol in enumerate((1e-12, 1e-12, 1e-9, 1e-6)):
                np.testing.assert_allclose(
                    lo[k], hi[k], rtol=0, atol=atol, err_msg=f"order {k} at {b}"
                )
            max_snap_jump = max(max_snap_jump, float(np.linalg.norm(hi[4] - lo[4])))
        # The check above has resolving power: snap (not required continuous) does jump.
        assert max_snap_jump > 1.0


def test_waypoints_segment_durations_and_single_point() -> None:
    traj = Waypoints(
        [(0, 0, 1), (0, 0, 1), (2, 0, 1)], segment_durations_s=[2.0, 4.0], yaw_rad=[0, 1.5, 1.5]
    )
    assert traj.duration_s == 6.0
    assert traj.arrival_times_s == (0.0, 2.0, 6.0)
    mid = traj.update(1.0)  # stationary segment that only turns
    np.testing.assert_array_equal(mid.position_m, [0.0, 0.0, 1.0])
    assert mid.yaw_rad == pytest.approx(0.75, abs=1e-15)
    assert mid.yaw_rate_rad_s == pytest.approx(35 / 16 * 1.5 / 2.0, rel=1e-14)
    assert traj.update(4.0).velocity_m_s[0] == pytest.approx(35 / 16 * 2.0 / 4.0, rel=1e-14)
    single = Waypoints([(1.0, 2.0, 3.0)])
    assert single.duration_s == 0.0
    np.testing.assert_array_equal(single.update(5.0).position_m, [1.0, 2.0, 3.0])


# ---------------------------------------------------------------------------
# Shared contract: t < 0, non-finite t, immutability
# ---------------------------------------------------------------------------

ALL_TRAJECTORIES: list[Trajectory] = [
    Hover(),
    PaperHelix(),
    Circle(),
    FigureEight(),
    _waypoints(),
]


@pytest.mark.parametrize("traj", ALL_TRAJECTORIES, ids=lambda tr: type(tr).__name__)
def test_negative_time_holds_initial_value(traj: Trajectory) -> None:
    assert isinstance(traj, Trajectory)
    ref = traj.update(0.0)
    for t in (-1e-9, -3.0, -1e9):
        out = traj.update(t)
        assert out == ref
        np.testing.assert_array_equal(out.velocity_m_s, ref.velocity_m_s)


@pytest.mark.parametrize("traj", ALL_TRAJECTORIES, ids=lambda tr: type(tr).__name__)
@pytest.mark.parametrize("bad_t", [math.nan, math.inf, -math.inf])
def test_non_finite_time_rejected(traj: Trajectory, bad_t: float) -> None:
    with pytest.raises(ValueError, match="t_s must be a finite time"):
        traj.update(bad_t)


@pytest.mark.parametrize("traj", ALL_TRAJECTORIES, ids=lambda tr: type(tr).__name__)
def test_flat_output_is_really_frozen(traj: Trajectory) -> None:
    out = traj.update(1.7)
    vec, yaw = _chains(out)
    for arr in vec:
        assert arr.dtype == np.float64
        assert arr.shape == (3,)
        assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    assert all(type(y) is float for y in yaw)
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.yaw_rad = 1.0  # type: ignore[misc]


def test_flat_output_copies_writeable_input_and_validates() -> None:
    pos = np.array([1.0, 2.0, 3.0])
    zero = [0, 0, 0]
    out = FlatOutput(pos, zero, zero, zero, zero, 0, 0, 0)
    pos[0] = 99.0
    assert out.position_m[0] == 1.0
    assert pos.flags.writeable
    assert out.velocity_m_s.dtype == np.float64
    with pytest.raises(ValueError, match=r"jerk_m_s3 must have shape \(3,\)"):
        FlatOutput(pos, zero, zero, [0, 0], zero, 0, 0, 0)
    with pytest.raises(ValueError, match="snap_m_s4 must contain only finite"):
        FlatOutput(pos, zero, zero, zero, [0, math.nan, 0], 0, 0, 0)
    with pytest.raises(ValueError, match="yaw_rate_rad_s must be a finite"):
        FlatOutput(pos, zero, zero, zero, zero, 0, math.inf, 0)



@pytest.mark.parametrize("traj", ALL_TRAJECTORIES, ids=lambda tr: type(tr).__name__)
def test_fast_constructor_equals_the_checking_one(traj: Trajectory) -> None:
    """update() builds its FlatOutput without the checking constructor: the same
    fields, values and types as FlatOutput(...) gives for the same numbers."""
    for t in (0.0, 1.7, 12.3):
        out = traj.update(t)
        checked = FlatOutput(*(np.array(getattr(out, n)) for n in _VECTORS),
                             out.yaw_rad, out.yaw_rate_rad_s, out.yaw_accel_rad_s2)
        assert out == checked
        assert all(type(getattr(out, n)) is float for n in _SCALARS)


def test_fast_constructor_rejects_non_finite_values() -> None:
    from fosmc_link.control.trajectories.base import _flat

    good = [0.5] * 18
    assert _flat(*good) == tuple(good)
    assert flat_output(_flat(*good)).yaw_accel_rad_s2 == 0.5
    for i, name in ((2, "position_m"), (13, "snap_m_s4"), (16, "yaw_rate_rad_s")):
        for bad in (math.nan, math.inf):
            values = list(good)
            values[i] = bad
            with pytest.raises(ValueError, match=f"{name} must"):
                _flat(*values)

# ---------------------------------------------------------------------------
# Factory
# ---------------------------------------------------------------------------

FACTORY_CASES: list[tuple[str, type[Any], dict[str, Any]]] = [
    ("hover", Hover, {"position_m": (1.0, 2.0, 3.0), "yaw_rad": 0.5}),
    ("paper_helix", PaperHelix, {"radius_m": 2.0, "climb_rate_m_s": 1.0}),
    ("circle", Circle, {"radius_m": 2.0, "period_s": 6.0, "ramp_s": 1.0}),
    ("figure8", FigureEight, {"amplitude_x_m": 3.0, "amplitude_y_m": 1.0, "period_s": 9.0}),
    (
        "waypoints",
        Waypoints,
        {
            "points_m": [(0, 0, 1), (1, 1, 2)],
            "speed_m_s": 0.5,
            "hold_s": 1.0,
            "yaw_rad": [0.0, 1.0],
        },
    ),
]


def test_factory_covers_every_kind() -> None:
    assert sorted(TRAJECTORY_KINDS) == sorted(kind for kind, _, _ in FACTORY_CASES)


@pytest.mark.parametrize(
    ("kind", "cls", "params"), FACTORY_CASES, ids=[c[0] for c in FACTORY_CASES]
)
def test_factory_round_trip(kind: str, cls: type[Any], params: dict[str, Any]) -> None:
    traj = make_trajectory(kind, **params)
    direct = cls(**params)
    assert type(traj) is cls
    assert traj == direct
    for t in (0.0, 0.3, 2.0, 7.7):
        assert traj.update(t) == direct.update(t)
    rebuilt = make_trajectory(
        kind, **{f.name: getattr(traj, f.name) for f in dataclasses.fields(traj) if f.init}
    )
    assert rebuilt == traj
    assert rebuilt.update(2.0) == traj.update(2.0)


@pytest.mark.parametrize(
    ("kind", "params", "match"),
    [
        ("spiral", {}, r"unknown trajectory kind 'spiral'; allowed kinds: hover, paper_helix"),
        (
            "circle",
            {"radiuss": 1.0},
            r"unknown parameter\(s\) radiuss .*allowed parameters: radius_m",
        ),
        ("circle", {"radius_m": -1.0}, r"radius_m must be > 0"),
        ("circle", {"period_s": 0.0}, r"period_s must be > 0"),
        ("circle", {"ramp_s": -1.0}, r"ramp_s must be >= 0"),
        ("circle", {"center_m": (0.0, 0.0)}, r"center_m must have shape \(3,\), got shape \(2,\)"),
        ("circle", {"radius_m": "1"}, r"radius_m must be a finite real number"),
        ("hover", {"position_m": (0.0, math.nan, 1.0)}, r"position_m must contain only finite"),
        ("figure8", {"amplitude_y_m": math.inf}, r"amplitude_y_m must be a finite real number"),
        ("paper_helix", {"duration_s": -40.0}, r"duration_s must be > 0"),
        ("waypoints", {}, r"requires parameter points_m"),
        ("waypoints", {"points_m": []}, r"points_m must contain at least 1 waypoint"),
        (
            "waypoints",
            {"points_m": [(0, 0), (1, 1)], "speed_m_s": 1.0},
            r"points_m must have shape \(N, 3\)",
        ),
        ("waypoints", {"points_m": (0, 0, 1), "speed_m_s": 1.0}, r"wrap a single point"),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)], "speed_m_s": 0.0},
            r"speed_m_s must be > 0",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)]},
            r"give speed_m_s \(> 0\) or segment_durations_s",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)], "speed_m_s": 1.0, "segment_durations_s": [1.0]},
            r"exactly one of speed_m_s or segment_durations_s",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (0, 0, 0)], "speed_m_s": 1.0},
            r"points_m\[0\] and points_m\[1\] coincide",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)], "segment_durations_s": [1.0, 2.0]},
            r"segment_durations_s must have len\(points_m\) - 1 = 1 entries, got 2",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)], "segment_durations_s": [-1.0]},
            r"segment_durations_s\[0\] must be > 0",
        ),
        (
            "waypoints",
            {"points_m": [(0, 0, 0), (1, 0, 0)], "speed_m_s": 1.0, "yaw_rad": [0.0, 1.0, 2.0]},
            r"yaw_rad must be one number or one yaw per waypoint \(2 values\), got 3",
        ),
        ("waypoints", {"points_m": [(0, 0, 0)], "hold_s": -0.1}, r"hold_s must be >= 0"),
    ],
)
def test_factory_rejects_bad_input(kind: str, params: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_trajectory(kind, **params)


def test_factory_rejects_non_string_kind() -> None:
    with pytest.raises(ValueError, match="unknown trajectory kind 3; allowed kinds"):
        make_trajectory(3)  # type: ignore[arg-type]
