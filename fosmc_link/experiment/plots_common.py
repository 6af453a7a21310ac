"""What the figures of `fosmc_link.experiment.plots` and `plots_compare` share: style,
data helpers (decimation, onsets, unwrapping, log scales), the 3-D axes, and drawing the
figures in one process or two.

Matplotlib's object-oriented API on the Agg canvas: no pyplot state, no window, and every
figure is released once written. Frames and units follow `fosmc_link.experiment.result`.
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

#: a flight with faults scales its y axes from this long before the first onset (at most a
#: fifth of the time before it), so the start transient does not set the scale
PRE_ONSET_S = 2.0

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


#: behind a note written over the data
_NOTE_BOX = {"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 1.5}


def _fault_window_start(t: np.ndarray, onsets: Sequence[float]) -> float | None:
    """Where a flight with faults starts its y limits: PRE_ONSET_S before the first onset
    (at most a fifth of the time before it). None without faults, or for a fault at the
    first sample."""
    tf = _finite(t)
    if not onsets or len(tf) < 2:
        return None
    t_start, t0 = float(tf.min()), float(onsets[0])
    start = t0 - min(PRE_ONSET_S, 0.2 * (t0 - t_start))
    return start if start > t_start else None


def _data_lines(ax: Axes) -> list[Line2D]:
    """The lines drawn in data coordinates (not the onset or bound lines across the axes)."""
    return [ln for ln in ax.get_lines() if ln.get_transform() is ax.transData]


def _scale_from(axes: Iterable[Axes], t_from: float | None, margin: float = 0.05) -> int:
    """Y limits of each linear axes from its data at t >= `t_from` (the fault's window),
    where the data before would widen them by more than a quarter (the start transient);
    those axes say "start off scale". Returns how many axes were rescaled."""
    if t_from is None:
        return 0
    rescaled = 0
    for ax in axes:
        if ax.get_yscale() != "linear":
            continue
        inside, every = [], []
        for ln in _data_lines(ax):
            x = np.asarray(ln.get_xdata(), dtype=float)
            y = np.asarray(ln.get_ydata(), dtype=float)
            ok = np.isfinite(x) & np.isfinite(y)
            every.append(y[ok])
            inside.append(y[ok & (x >= t_from)])
        window, full = np.concatenate(inside or [[]]), np.concatenate(every or [[]])
        if not len(window):
            continue
        lo, hi = float(window.min()), float(window.max())
        span = hi - lo
        if full.max() - full.min() <= 1.25 * span:
            continue  # the start does not dominate: autoscale as without faults
        pad = margin * span if span > 0 else max(abs(hi), 1e-9) * margin
        ax.set_ylim(lo - pad, hi + pad)
        _note_off_scale(ax, f"scaled from t = {t_from:g} s; start off scale")
        rescaled += 1
    return rescaled


def _note_off_scale(ax: Axes, text: str) -> None:
    """The note of a rescaled axes in a right-hand corner its curves leave free: the top,
    else the bottom, else the top with the y range widened to make room under it. The
    corner is judged on the right 40 % of the x range (the note is narrower)."""
    (x_lo, x_hi), (y_lo, y_hi) = ax.get_xlim(), ax.get_ylim()
    right = []
    for ln in _data_lines(ax):
        x = np.asarray(ln.get_xdata(), dtype=float)
        y = np.asarray(ln.get_ydata(), dtype=float)
        ok = np.isfinite(x) & np.isfinite(y) & (x >= x_hi - 0.4 * (x_hi - x_lo))
        right.append((y[ok] - y_lo) / (y_hi - y_lo))
    level = np.concatenate(right or [[]])
    level = level[(level >= 0.0) & (level <= 1.0)]  # what is drawn
    room = 0.22  # of the height: the note's box and its offset in a panel of about 90 pt
    top, bottom = (not len(level) or level.max() < 1.0 - room,
                   not len(level) or level.min() > room)
    if not top and not bottom:  # both corners taken: room above the curves
        ax.set_ylim(y_lo, y_lo + (y_hi - y_lo) / (1.0 - room))
    at_top = top or not bottom  # a few points in from that corner: the box stays inside
    ax.annotate(text, xy=(1.0, 1.0 if at_top else 0.0), xycoords="axes fraction",
                xytext=(-6, -5 if at_top else 5), textcoords="offset points", ha="right",
                va="top" if at_top else "bottom", fontsize="x-small", color="0.35",
                bbox=_NOTE_BOX)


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
# -- drawing, in one process or two ---------------------------------------------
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


# -- 3-D axes ---------------------------------------------------------------------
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
