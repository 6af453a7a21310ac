"""Figures of one flight (the paper's Figs. 6-12), `write_figures`, and of several
controllers on one mission (Figs. 4-5), `write_comparison` (drawn in `plots_compare`).

Matplotlib's object-oriented API on the Agg canvas: no pyplot state, no window, and
every figure is released once written. Long flights are decimated per line (min/max
per bucket, so spikes and chatter envelopes survive) to at most `MAX_POINTS` points.

For a flight with faults, the y axes of the attitude, tracking-error, control-input and
estimate figures are scaled from shortly before the first onset (`plots_common._scale_from`)
so the start transient does not flatten the fault's response; the estimates' figures are
drawn in `plots_estimates`.

Frames and units follow `fosmc_link.experiment.result`: paper frame (x north, y west, z up);
U_1 in N, U_2..U_4 in N*m; motor commands normalised to [0, 1].
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from fosmc_link.experiment.plots_common import (
    _ANGLE_NAMES,
    _POS_LABELS,
    _U_LABELS,
    ACTUAL,
    DPI,
    REFERENCE,
    ROTOR_COLOURS,
    ROTOR_NAMES,
    _aligned_yaw,
    _fault_window_start,
    _fig_legend,
    _figure,
    _finish_time_axes,
    _finite,
    _first_finite_row,
    _line,
    _line3d,
    _mark_onsets,
    _no_data,
    _onsets,
    _save,
    _scale_from,
    _series,
    _setup_3d,
    _spans_decades,
    _symlog_ticks,
    _title,
    _unwrap,
    _use_log,
    _write_all,
)
from fosmc_link.experiment.plots_compare import write_comparison
from fosmc_link.experiment.plots_estimates import _fig_estimates, _fig_thrust_channel
from fosmc_link.experiment.result import FlightResult

__all__ = ["write_comparison", "write_figures"]

log = logging.getLogger(__name__)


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


# -- one flight -------------------------------------------------------------------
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
    _scale_from(axes[:, 0], _fault_window_start(t, onsets))
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t)
    _fig_legend(fig, [*axes[0, 0].get_lines()[:2], h_on])
    fig.suptitle(_title(r.meta, "Attitude"))
    return _save(fig, out_dir / "attitude.png")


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
    _scale_from(axes[:, 0], _fault_window_start(t, onsets))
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
    _scale_from(axes[:, 0], _fault_window_start(t, onsets))  # the log axis keeps its range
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
                   _fig_tracking_error, _fig_motor_commands, _fig_estimates, _fig_sliding,
                   _fig_thrust_channel)
