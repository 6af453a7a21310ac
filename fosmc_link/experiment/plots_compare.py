"""Figures of several flights of one mission overlaid (the paper's Figs. 4-5): compare_*.png.

The reference is taken from the first flight; frames and units follow
`fosmc_link.experiment.result` (paper frame, x north, y west, z up).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fosmc_link.experiment.plots_common import (
    _ANGLE_NAMES,
    _POS_LABELS,
    _U_LABELS,
    DPI,
    REFERENCE,
    _comparison_title,
    _fault_window_start,
    _fig_legend,
    _figure,
    _finish_time_axes,
    _first_finite_row,
    _line,
    _line3d,
    _mark_onsets,
    _onsets,
    _save,
    _scale_from,
    _series,
    _setup_3d,
    _unwrap,
    _write_all,
)
from fosmc_link.experiment.result import FlightResult

log = logging.getLogger(__name__)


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
    onsets = _onsets(p[0] for p in pairs)
    span = _cmp_time_span(pairs)
    _scale_from(onset_axes, _fault_window_start(span, onsets))  # the start off scale
    h_on = _mark_onsets(onset_axes, onsets)
    _finish_time_axes(fig, axes, span)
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
