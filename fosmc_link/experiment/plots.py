"""Figures of one flight (the paper's Figs. 6-12) and of several controllers on one
mission (Figs. 4-5).

Matplotlib's object-oriented API on the Agg canvas: no pyplot state, no window, and
every figure is released once written. Long flights are decimated per line (min/max
per bucket, so spikes and chatter envelopes survive) to at most `MAX_POINTS` points.

Frames and units follow `fosmc_link.experiment.result`: paper frame (x north, y west, z up);
U_1 in N, U_2..U_4 in N*m; motor commands normalised to [0, 1].
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import threading
import traceback
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from fosmc_link.experiment.result import FlightResult

log = logging.getLogger(__name__)

DPI = 150
#: how long write_figures waits for its drawing child after drawing its own share
CHILD_TIMEOUT_S = 120.0
#: at most this many points per plotted line
MAX_POINTS = 20_000

ACTUAL = "tab:blue"
REFERENCE = "black"
ESTIMATE = "tab:red"
ONSET = "0.55"
ROTOR_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
ROTOR_NAMES = ("front", "right", "rear", "left")

_POS_LABELS = ("x (m)", "y (m)", "z (m)")
_U_LABELS = ("$U_1$ (N)", "$U_2$ (N·m)", "$U_3$ (N·m)", "$U_4$ (N·m)")
_ANGLE_NAMES = (r"$\phi$", r"$\theta$", r"$\psi$")


# -- data helpers -----------------------------------------------------------------
def _series(result: FlightResult, key: str, width: int | None = None) -> np.ndarray | None:
    """`result.data[key]` as float, or None if missing or of the wrong shape."""
    arr = result.data.get(key)
    if arr is None:
        return None
    arr = np.asarray(arr, dtype=float)
    n = len(result.data.get("t_s", ()))
    if len(arr) != n:
        return None
    if width is not None and width > 1 and (arr.ndim != 2 or arr.shape[1] < width):
        return None
    return arr


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """(t, y) with at most ~max_points samples: the min and the max of each bucket."""
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    size = math.ceil(n / buckets)
    pad = buckets * size - n
    yy = np.concatenate([y, np.full(pad, np.nan)]) if pad else y
    grid = yy.reshape(buckets, size)
    lo = np.argmin(np.where(np.isnan(grid), np.inf, grid), axis=1)
    hi = np.argmax(np.where(np.isnan(grid), -np.inf, grid), axis=1)
    base = np.arange(buckets) * size
    idx = np.unique(np.concatenate([base + lo, base + hi, [0, n - 1]]))
    idx = idx[idx < n]
    return t[idx], y[idx]


def _line(ax: Axes, t: np.ndarray, y: np.ndarray, **kw: Any) -> Line2D:
    td, yd = _decimate(t, y)
    return ax.plot(td, yd, **kw)[0]


def _finite(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float).ravel()
    return a[np.isfinite(a)]


def _onsets(results: Iterable[FlightResult]) -> list[float]:
    out: set[float] = set()
    for r in results:
        for v in r.meta.get("fault_onsets_s") or ():
            try:
                fv = float(v)
            except (TypeError, ValueError):
                continue
            if math.isfinite(fv):
                out.add(fv)
    return sorted(out)


def _mark_onsets(axes: Iterable[Axes], onsets: Sequence[float]) -> Line2D | None:
    """Dashed vertical line at each fault onset on every axes; returns a legend handle."""
    if not onsets:
        return None
    for ax in axes:
        for t0 in onsets:
            ax.axvline(t0, color=ONSET, linestyle="--", linewidth=1.2, zorder=0.5)
    return Line2D([], [], color=ONSET, linestyle="--", linewidth=1.2, label="fault onset")


def _title(meta: dict[str, Any], what: str) -> str:
    parts = [str(meta[k]) for k in ("mission", "controller", "preset") if meta.get(k)]
    return f"{what} — {' / '.join(parts)}" if parts else what


def _comparison_title(results: Sequence[FlightResult], what: str) -> str:
    missions = sorted({str(r.meta["mission"]) for r in results if r.meta.get("mission")})
    return f"{what} — {', '.join(missions)}" if missions else what


def _figure(rows: int, cols: int = 1, *, size: tuple[float, float], sharex: bool = True):
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes


def _finish_time_axes(fig: Figure, axes: np.ndarray, t: np.ndarray,
                      min_span: float = 1e-6) -> None:
    """Grid, time limits, x label on the bottom row, and a floor of `min_span` on each
    linear y range (so round-off noise on a zero signal is not blown up to full scale)."""
    flat = list(np.ravel(axes))
    tf = _finite(t)
    for ax in flat:
        ax.grid(True, alpha=0.3)
        if len(tf) >= 2 and tf.max() > tf.min():
            ax.set_xlim(tf.min(), tf.max())
        if ax.get_yscale() == "linear":
            lo, hi = ax.get_ylim()
            if hi - lo < min_span:
                mid = 0.5 * (lo + hi)
                ax.set_ylim(mid - 0.5 * min_span, mid + 0.5 * min_span)
    for ax in np.atleast_2d(axes)[-1]:
        ax.set_xlabel("t (s)")


def _fig_legend(fig: Figure, handles: Sequence[Any], ncol: int | None = None) -> None:
    handles = [h for h in handles if h is not None]
    if handles:
        fig.legend(handles=handles, loc="outside lower center",
                   ncol=ncol or len(handles), fontsize="small", frameon=False)


def _no_data(ax: Axes, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center",
            color="0.5", fontsize="small")


def _save(fig: Figure, path: Path) -> Path:
    try:
        fig.savefig(path, dpi=DPI)
    finally:
        fig.clear()
    return path


def _unwrap(a: np.ndarray) -> np.ndarray:
    """np.unwrap over the finite samples only (NaNs stay NaN)."""
    out = np.array(a, dtype=float)
    ok = np.isfinite(out)
    if ok.any():
        out[ok] = np.unwrap(out[ok])
    return out


def _aligned_yaw(psi: np.ndarray, psi_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped yaw and reference, the reference shifted by 2*pi*k to sit on psi's branch."""
    p, r = _unwrap(psi), _unwrap(psi_ref)
    both = np.isfinite(p) & np.isfinite(r)
    if both.any():
        i = int(np.argmax(both))
        r = r + math.tau * round((p[i] - r[i]) / math.tau)
    return p, r


def _spans_decades(values: np.ndarray, decades: float = 3.0) -> float | None:
    """A symlog linthresh if |values| spans more than `decades` decades, else None."""
    a = np.abs(_finite(values))
    a = a[a > 0]
    if len(a) < 2:
        return None
    lo = float(np.percentile(a, 10))
    if lo <= 0 or a.max() / lo < 10**decades:
        return None
    return 10.0 ** math.floor(math.log10(float(np.percentile(a, 50))))


def _symlog_ticks(values: np.ndarray, linthresh: float, max_per_side: int = 3) -> list[float]:
    """0 and +-10^k decades for a symlog axis, thinned to at most `max_per_side` a side."""
    a = _finite(values)
    k0 = round(math.log10(linthresh))
    ticks = [0.0]
    for sign, peak in ((1.0, a.max(initial=0.0)), (-1.0, -a.min(initial=0.0))):
        if peak <= linthresh:
            continue
        k1 = math.floor(math.log10(peak))
        step = max(1, math.ceil((k1 - k0 + 1) / max_per_side))
        ticks += [sign * 10.0**k for k in range(k0, k1 + 1, step)]
    return sorted(ticks)


def _use_log(values: np.ndarray, decades: float = 2.0) -> bool:
    a = _finite(values)
    a = a[a > 0]
    return len(a) >= 2 and a.max() / max(float(np.percentile(a, 5)), 1e-300) > 10**decades


# -- single flight ----------------------------------------------------------------
def write_figures(result: FlightResult, out_dir: Path, *, workers: int | None = None
                  ) -> list[Path]:
    """Write the single-flight figures into `out_dir`; returns the paths written.

    With `workers` = 2 (the default where processes can fork and there are two CPUs) a
    forked child draws every other figure while this process draws the rest: the same
    files, in about 60 % of the time (the figures are most of `fosmc-link run`'s time
    after the flight). A result with fewer than two ticks writes nothing (and returns [])."""
    t = _series(result, "t_s")
    if t is None or len(t) < 2:
        log.warning("plots: %d rows, no figures written", 0 if t is None else len(t))
        return []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return _write_all(_SINGLE_FIGURES, (result, t, _onsets([result]), out_dir), workers)


def _write_all(figures: Sequence[Any], job: tuple, workers: int | None) -> list[Path]:
    """Each figure function called with `job`, in one process or two (write_figures);
    the paths written, in the figures' order. A figure that raises is logged and skipped:
    one broken figure must not lose the others."""
    if (workers if workers is not None else _default_workers()) < 2:
        drawn = _draw(figures, job)
    else:
        drawn = _draw_with_a_child(figures[1::2], figures[0::2], job)
    by_name = {name: (path, error) for name, path, error in drawn}
    written: list[Path] = []
    for fn in figures:  # in the figures' order, whichever process drew them
        path, error = by_name[fn.__name__]
        if error:
            log.error("plots: %s failed\n%s", fn.__name__, error)
        elif path is not None:
            written.append(Path(path))
    return written


def _default_workers() -> int:
    """2 where a child can be forked safely (the start method exists, and this process has
    no other thread, whose locks a fork could copy held: Jupyter, a GUI), with 2 CPUs."""
    can_fork = ("fork" in multiprocessing.get_all_start_methods()
                and threading.active_count() == 1)
    return 2 if can_fork and (os.cpu_count() or 1) >= 2 else 1


def _draw(figures: Sequence[Any], job: tuple) -> list[tuple[str, str | None, str]]:
    """Draw each figure of `figures`: (name, path or None, traceback text or "")."""
    out = []
    for fn in figures:
        try:
            path = fn(*job)
        except Exception:
            out.append((fn.__name__, None, traceback.format_exc()))
            continue
        out.append((fn.__name__, None if path is None else str(path), ""))
    return out


def _draw_in_child(figures: Sequence[Any], job: tuple, conn: Any) -> None:
    conn.send(_draw(figures, job))
    conn.close()


def _draw_with_a_child(theirs: Sequence[Any], ours: Sequence[Any], job: tuple
                       ) -> list[tuple[str, str | None, str]]:
    """`theirs` drawn by a forked child (it shares this process's memory: nothing is
    pickled but the paths it sends back), `ours` here meanwhile. If the child dies, its
    figures are drawn here."""
    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_draw_in_child, args=(theirs, job, send), daemon=True)
    child.start()
    send.close()
    try:
        drawn = _draw(ours, job)
        try:
            if not receive.poll(CHILD_TIMEOUT_S):
                raise EOFError
            drawn += receive.recv()
        except EOFError:  # the child died (or hung) without an answer
            child.terminate()
            child.join()
            log.warning("plots: the drawing process gave no answer (exit code %s); drawing "
                        "its figures here", child.exitcode)
            drawn += _draw(theirs, job)
    finally:
        receive.close()
        child.join()
    return drawn


def _fig_position(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    pos, ref = _series(r, "position_m", 3), _series(r, "ref_position_m", 3)
    fig, axes = _figure(3, size=(7.5, 6.5))
    for i, ax in enumerate(axes[:, 0]):
        if pos is not None:
            _line(ax, t, pos[:, i], color=ACTUAL, lw=1.2, label="actual")
        if ref is not None:
            _line(ax, t, ref[:, i], color=REFERENCE, lw=1.0, ls="--", label="reference")
        ax.set_ylabel(_POS_LABELS[i])
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [*axes[0, 0].get_lines()[:2], h_on])
    fig.suptitle(_title(r.meta, "Position tracking"))
    return _save(fig, out_dir / "position.png")


def _fig_attitude(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    eul, ref = _series(r, "euler_rad", 3), _series(r, "attitude_ref_rad", 3)
    fig, axes = _figure(3, size=(7.5, 6.5))
    if eul is not None and ref is not None:
        psi, psi_ref = _aligned_yaw(eul[:, 2], ref[:, 2])
        eul, ref = eul.copy(), ref.copy()
        eul[:, 2], ref[:, 2] = psi, psi_ref
    elif eul is not None:
        eul = eul.copy()
        eul[:, 2] = _unwrap(eul[:, 2])
    for i, ax in enumerate(axes[:, 0]):
        if eul is not None:
            _line(ax, t, np.degrees(eul[:, i]), color=ACTUAL, lw=1.2, label="actual")
        if ref is not None:
            _line(ax, t, np.degrees(ref[:, i]), color=REFERENCE, lw=1.0, ls="--",
                  label="inner-loop reference")
        ax.set_ylabel(f"{_ANGLE_NAMES[i]} (deg)")
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [*axes[0, 0].get_lines()[:2], h_on])
    fig.suptitle(_title(r.meta, "Attitude"))
    return _save(fig, out_dir / "attitude.png")


def _setup_3d(fig: Figure):
    ax = fig.add_subplot(projection="3d")
    ax.set_xlabel("x (m, north)")
    ax.set_ylabel("y (m, west)")
    ax.set_zlabel("z (m, up)")
    ax.view_init(elev=25, azim=-60)
    return ax


def _line3d(ax, xyz: np.ndarray, **kw: Any):
    n = len(xyz)
    step = max(1, math.ceil(n / MAX_POINTS))
    d = xyz[::step]
    if step > 1 and (n - 1) % step:
        d = np.vstack([d, xyz[-1:]])
    return ax.plot(d[:, 0], d[:, 1], d[:, 2], **kw)[0]


def _first_finite_row(xyz: np.ndarray) -> np.ndarray | None:
    ok = np.all(np.isfinite(xyz), axis=1)
    return xyz[int(np.argmax(ok))] if ok.any() else None


def _fig_trajectory(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    pos, ref = _series(r, "position_m", 3), _series(r, "ref_position_m", 3)
    fig = Figure(figsize=(7.0, 6.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = _setup_3d(fig)
    if ref is not None:
        _line3d(ax, ref, color=REFERENCE, lw=1.0, ls="--", label="reference")
    if pos is not None:
        _line3d(ax, pos, color=ACTUAL, lw=1.3, label="actual")
        p0 = _first_finite_row(pos)
        if p0 is not None:
            ax.scatter(*p0, color="tab:green", marker="o", s=40, depthshade=False, label="start")
        for k, t0 in enumerate(onsets):
            i = int(np.searchsorted(t, t0))
            if i < len(t) and np.all(np.isfinite(pos[i])):
                ax.scatter(*pos[i], color="tab:red", marker="x", s=50, depthshade=False,
                           label="fault onset" if k == 0 else None)
    ax.legend(loc="upper left", fontsize="small")
    fig.suptitle(_title(r.meta, "3-D trajectory"))
    return _save(fig, out_dir / "trajectory_3d.png")


def _fig_control_inputs(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    dem, ach = _series(r, "u_demand", 4), _series(r, "u_achieved", 4)
    fig, axes = _figure(4, size=(7.5, 8.0))
    for i, ax in enumerate(axes[:, 0]):
        if dem is not None:
            _line(ax, t, dem[:, i], color="tab:orange", lw=1.0, label="demanded")
        if ach is not None:
            _line(ax, t, ach[:, i], color=ACTUAL, lw=1.0, ls="--", label="achieved")
        ax.set_ylabel(_U_LABELS[i])
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [*axes[0, 0].get_lines()[:2], h_on])
    fig.suptitle(_title(r.meta, "Control inputs"))
    return _save(fig, out_dir / "control_inputs.png")


def _fig_tracking_error(r: FlightResult, t, onsets, out_dir: Path) -> Path | None:
    pos, ref = _series(r, "position_m", 3), _series(r, "ref_position_m", 3)
    if pos is None or ref is None:
        return None
    e = pos - ref
    norm = np.linalg.norm(e, axis=1)
    fig, axes = _figure(2, size=(7.5, 5.5))
    ax0, ax1 = axes[:, 0]
    for i, (name, c) in enumerate(zip("xyz", ("tab:blue", "tab:orange", "tab:green"),
                                      strict=True)):
        _line(ax0, t, e[:, i], color=c, lw=1.0, label=f"$e_{name}$")
    ax0.axhline(0.0, color="0.6", lw=0.6)
    ax0.set_ylabel("error (m)")
    _line(ax1, t, norm, color="black", lw=1.0, label=r"$\|e\|$")
    if _use_log(norm):
        ax1.set_yscale("log")
    ax1.set_ylabel(r"$\|e\|$ (m)")
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [*ax0.get_lines()[:3], *ax1.get_lines()[:1], h_on])
    fig.suptitle(_title(r.meta, "Position tracking error"))
    return _save(fig, out_dir / "tracking_error.png")


def _fig_motor_commands(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    cmd, app = _series(r, "motor_cmd", 4), _series(r, "motor_cmd_applied", 4)
    fig, axes = _figure(4, size=(7.5, 8.0))
    for i, ax in enumerate(axes[:, 0]):
        c = ROTOR_COLOURS[i]
        if cmd is not None:
            _line(ax, t, cmd[:, i], color=c, lw=1.1, label="commanded")
        if app is not None:
            _line(ax, t, app[:, i], color="black", lw=0.9, ls="--",
                  label="applied (after faults)")
        ax.set_ylabel(f"$u_{i + 1}$ ({ROTOR_NAMES[i]})\n(0–1)")
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    handles = [Line2D([], [], color="0.3", lw=1.1, label="commanded"),
               Line2D([], [], color="black", lw=0.9, ls="--", label="applied (after faults)"),
               h_on]
    _fig_legend(fig, handles)
    fig.suptitle(_title(r.meta, "Motor commands (normalised)"))
    return _save(fig, out_dir / "motor_commands.png")


def _fig_estimates(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    fh, ft = _series(r, "fault_hat", 4), _series(r, "fault_true", 4)
    dh, dt = _series(r, "dist_hat", 4), _series(r, "dist_true", 6)
    fig, axes = _figure(4, 2, size=(11.0, 8.0))
    f_units = ("N", "N·m", "N·m", "N·m")
    d_names = ("z", r"\phi", r"\theta", r"\psi")
    d_units = ("m/s²", "rad/s²", "rad/s²", "rad/s²")
    d_true_col = (2, 3, 4, 5)
    for i in range(4):
        ax = axes[i, 0]
        shown = False
        if ft is not None and len(_finite(ft[:, i])):
            _line(ax, t, ft[:, i], color=REFERENCE, lw=1.0, ls="--", label="true")
            shown = True
        if fh is not None and len(_finite(fh[:, i])):
            _line(ax, t, fh[:, i], color=ESTIMATE, lw=1.1, label="estimate")
            shown = True
        if not shown:
            _no_data(ax)
        ax.set_ylabel(f"$f_{i + 1}$ ({f_units[i]})")
        ax = axes[i, 1]
        shown = False
        if dt is not None and len(_finite(dt[:, d_true_col[i]])):
            _line(ax, t, dt[:, d_true_col[i]], color=REFERENCE, lw=1.0, ls="--", label="true")
            shown = True
        if dh is not None and len(_finite(dh[:, i])):
            _line(ax, t, dh[:, i], color=ESTIMATE, lw=1.1, label="estimate")
            shown = True
        if not shown:
            _no_data(ax)
        ax.set_ylabel(f"$d_{{{d_names[i]}}}$ ({d_units[i]})")
    axes[0, 0].set_title("actuator faults: $\\hat f$ vs $f$", fontsize="medium")
    axes[0, 1].set_title("disturbances: $\\hat d$ vs $d$", fontsize="medium")
    h_on = _mark_onsets(np.ravel(axes), onsets)
    _finish_time_axes(fig, axes, t, min_span=1e-2)
    handles = [Line2D([], [], color=ESTIMATE, lw=1.1, label="estimate"),
               Line2D([], [], color=REFERENCE, lw=1.0, ls="--", label="true"), h_on]
    _fig_legend(fig, handles)
    fig.suptitle(_title(r.meta, "Fault and disturbance estimates"))
    return _save(fig, out_dir / "estimates.png")


def _fig_sliding(r: FlightResult, t, onsets, out_dir: Path) -> Path | None:
    s = _series(r, "s", 4)
    if s is None:
        return None
    fig, axes = _figure(4, size=(7.5, 8.0))
    names = ("z", r"\phi", r"\theta", r"\psi")
    units = ("m/s", "rad/s", "rad/s", "rad/s")
    for i, ax in enumerate(axes[:, 0]):
        if len(_finite(s[:, i])):
            _line(ax, t, s[:, i], color=ACTUAL, lw=0.9, label="$s$")
            lt = _spans_decades(s[:, i])
            if lt is not None:
                ax.set_yscale("symlog", linthresh=lt)
                lim = ax.get_ylim()
                ax.set_yticks(_symlog_ticks(s[:, i], lt))
                ax.set_ylim(lim)
        else:
            _no_data(ax)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylabel(f"$s_{{{names[i]}}}$ ({units[i]})")
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [Line2D([], [], color=ACTUAL, lw=0.9, label="sliding variable $s$"), h_on])
    fig.suptitle(_title(r.meta, "Sliding variables"))
    return _save(fig, out_dir / "sliding_variables.png")


_SINGLE_FIGURES = (_fig_position, _fig_attitude, _fig_trajectory, _fig_control_inputs,
                   _fig_tracking_error, _fig_motor_commands, _fig_estimates, _fig_sliding)


# -- several controllers ----------------------------------------------------------
def write_comparison(results: Sequence[FlightResult], labels: Sequence[str],
                     out_dir: Path, *, workers: int | None = None) -> list[Path]:
    """Overlay several flights of one mission (the paper's Figs. 4-5).

    Writes compare_position.png, compare_attitude.png, compare_trajectory_3d.png,
    compare_position_error.png and compare_control_inputs.png; the reference is taken
    from the first flight. Flights with fewer than two ticks are skipped. `workers` as
    in write_figures."""
    labels = list(labels) + [f"flight {i + 1}" for i in range(len(labels), len(results))]
    pairs = []
    for r, lab in zip(results, labels, strict=False):
        t = _series(r, "t_s")
        if t is not None and len(t) >= 2:
            pairs.append((r, str(lab), t))
    if not pairs:
        log.warning("plots: no flight with data to compare")
        return []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return _write_all((_cmp_position, _cmp_attitude, _cmp_trajectory, _cmp_error,
                       _cmp_inputs), (pairs, out_dir), workers)


def _colours(n: int) -> list[str]:
    base = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown",
            "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
    return [base[i % len(base)] for i in range(n)]


def _finish_comparison(fig: Figure, axes: np.ndarray, onset_axes, pairs, handles: list,
                       what: str, path: Path) -> Path:
    """What every time-series comparison figure ends with: fault onsets, the shared time
    axis, one legend, the title, the file."""
    h_on = _mark_onsets(onset_axes, _onsets(p[0] for p in pairs))
    _finish_time_axes(fig, axes, _cmp_time_span(pairs))
    _fig_legend(fig, [*handles, h_on], ncol=min(len(handles) + 1, 5))
    fig.suptitle(_comparison_title([p[0] for p in pairs], what))
    return _save(fig, path)


def _cmp_time_span(pairs) -> np.ndarray:
    lo = min(float(np.nanmin(t)) for _, _, t in pairs)
    hi = max(float(np.nanmax(t)) for _, _, t in pairs)
    return np.array([lo, hi])


def _cmp_position(pairs, out_dir: Path) -> Path:
    fig, axes = _figure(3, size=(7.5, 6.5))
    r0, _, t0 = pairs[0]
    ref = _series(r0, "ref_position_m", 3)
    handles = []
    for (r, lab, t), c in zip(pairs, _colours(len(pairs)), strict=True):
        pos = _series(r, "position_m", 3)
        if pos is None:
            continue
        for i, ax in enumerate(axes[:, 0]):
            h = _line(ax, t, pos[:, i], color=c, lw=1.1, label=lab)
        handles.append(h)
    if ref is not None:
        for i, ax in enumerate(axes[:, 0]):
            h = _line(ax, t0, ref[:, i], color=REFERENCE, lw=1.0, ls="--", label="reference",
                      zorder=3)
        handles.append(h)
    for i, ax in enumerate(axes[:, 0]):
        ax.set_ylabel(_POS_LABELS[i])
    return _finish_comparison(fig, axes, axes[:, 0], pairs, handles, "Position tracking",
                              out_dir / "compare_position.png")


def _cmp_attitude(pairs, out_dir: Path) -> Path:
    fig, axes = _figure(3, size=(7.5, 6.5))
    handles = []
    for (r, lab, t), c in zip(pairs, _colours(len(pairs)), strict=True):
        eul = _series(r, "euler_rad", 3)
        if eul is None:
            continue
        eul = eul.copy()
        eul[:, 2] = _unwrap(eul[:, 2])
        for i, ax in enumerate(axes[:, 0]):
            h = _line(ax, t, np.degrees(eul[:, i]), color=c, lw=1.0, label=lab)
        handles.append(h)
    for i, ax in enumerate(axes[:, 0]):
        ax.set_ylabel(f"{_ANGLE_NAMES[i]} (deg)")
    return _finish_comparison(fig, axes, axes[:, 0], pairs, handles, "Attitude",
                              out_dir / "compare_attitude.png")


def _cmp_trajectory(pairs, out_dir: Path) -> Path:
    fig = Figure(figsize=(7.0, 6.0), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = _setup_3d(fig)
    ref = _series(pairs[0][0], "ref_position_m", 3)
    if ref is not None:
        _line3d(ax, ref, color=REFERENCE, lw=1.0, ls="--", label="reference")
    start = None
    for (r, lab, _), c in zip(pairs, _colours(len(pairs)), strict=True):
        pos = _series(r, "position_m", 3)
        if pos is None:
            continue
        _line3d(ax, pos, color=c, lw=1.1, label=lab)
        if start is None:
            start = _first_finite_row(pos)
    if start is not None:
        ax.scatter(*start, color="black", marker="o", s=40, depthshade=False, label="start")
    ax.legend(loc="upper left", fontsize="small")
    fig.suptitle(_comparison_title([p[0] for p in pairs], "3-D trajectory"))
    return _save(fig, out_dir / "compare_trajectory_3d.png")


def _cmp_error(pairs, out_dir: Path) -> Path:
    fig, axes = _figure(1, size=(7.5, 4.0))
    ax = axes[0, 0]
    handles = []
    for (r, lab, t), c in zip(pairs, _colours(len(pairs)), strict=True):
        pos, ref = _series(r, "position_m", 3), _series(r, "ref_position_m", 3)
        if pos is None or ref is None:
            continue
        e = np.linalg.norm(pos - ref, axis=1)
        e = np.where(e > 0, e, np.nan)  # log axis
        handles.append(_line(ax, t, e, color=c, lw=1.0, label=lab))
    if handles:
        ax.set_yscale("log")
    ax.set_ylabel(r"$\|p - p_r\|$ (m)")
    return _finish_comparison(fig, axes, [ax], pairs, handles, "Position error norm",
                              out_dir / "compare_position_error.png")


def _cmp_inputs(pairs, out_dir: Path) -> Path:
    fig, axes = _figure(4, size=(7.5, 8.0))
    handles = []
    for (r, lab, t), c in zip(pairs, _colours(len(pairs)), strict=True):
        u = _series(r, "u_achieved", 4)
        if u is None:
            continue
        for i, ax in enumerate(axes[:, 0]):
            h = _line(ax, t, u[:, i], color=c, lw=0.9, alpha=0.85, label=lab)
        handles.append(h)
    for i, ax in enumerate(axes[:, 0]):
        ax.set_ylabel(_U_LABELS[i])
    return _finish_comparison(fig, axes, axes[:, 0], pairs, handles, "Control inputs (achieved)",
                              out_dir / "compare_control_inputs.png")
