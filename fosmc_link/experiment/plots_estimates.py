"""The figures of a flight's adaptive estimates: f_hat and d_hat against the truth
(estimates.png) and the thrust channel's observable sum (thrust_channel_estimate.png).

A flight's meta["estimates"] (`fosmc_link.control.fosmc.estimates`) says which estimates
adapt and where their projection clips them: an estimate that is off is labelled so, and
the ticks an estimate spends at its bound (|estimate| >= bound) are shaded. Without it
(a controller with no estimates, an older result) the estimates are drawn unmarked.

Units: f_1 in N, f_2..f_4 in N*m, d_z in m/s^2, d_phi..d_psi in rad/s^2; the paper frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from fosmc_link.experiment.plots_common import (
    _NOTE_BOX,
    ESTIMATE,
    REFERENCE,
    _fault_window_start,
    _fig_legend,
    _figure,
    _finish_time_axes,
    _finite,
    _line,
    _mark_onsets,
    _no_data,
    _save,
    _scale_from,
    _series,
    _title,
)
from fosmc_link.experiment.result import FlightResult

CLIPPED = "tab:purple"
#: at most this many stretches at a bound are marked with a triangle (all are shaded)
MAX_CLIP_MARKS = 50
OFF = "0.6"

_F_UNITS = ("N", "N·m", "N·m", "N·m")
_D_NAMES = ("z", r"\phi", r"\theta", r"\psi")
_D_UNITS = ("m/s²", "rad/s²", "rad/s²", "rad/s²")
_D_TRUE_COLUMN = (2, 3, 4, 5)  # d_z, d_phi, d_theta, d_psi of dist_true's six


def _estimates_meta(meta: dict[str, Any]) -> dict[str, Any] | None:
    """meta["estimates"] if it has the four f_hat and four d_hat, else None (unmarked)."""
    d = meta.get("estimates")
    if not isinstance(d, dict):
        return None
    if not all(isinstance(d.get(k), list) and len(d[k]) == 4 for k in ("fault_hat", "dist_hat")):
        return None
    return d


def _gain_tex(gain_name: str) -> str:
    """"l_21" -> "$l_{21}$"."""
    head, _, tail = gain_name.partition("_")
    return f"${head}_{{{tail}}}$" if tail else gain_name


def _draw_estimate(ax: Axes, t: np.ndarray, hat: np.ndarray | None, true: np.ndarray | None,
                   info: dict[str, Any] | None, tex: str) -> bool:
    """One panel: the truth, the estimate, and what meta["estimates"] says of it (`info`):
    off (labelled, drawn grey), or the ticks at its bound shaded. True if any tick was."""
    shown = False
    if true is not None and len(_finite(true)):
        _line(ax, t, true, color=REFERENCE, lw=1.0, ls="--", label="true")
        shown = True
    if info is not None and not info.get("enabled", True):
        why = info.get("off_because") or "off"
        why = f"gain {_gain_tex(str(info.get('gain_name', '')))} = 0" if why == "gain 0" else why
        ax.text(0.01, 0.95, f"{tex}: off ({why})", transform=ax.transAxes, ha="left",
                va="top", fontsize="small", color="0.3", bbox=_NOTE_BOX)
        if hat is not None and len(_finite(hat)):
            _line(ax, t, hat, color=OFF, lw=1.0, ls=":", label="estimate (off)")
        return False
    if hat is None or not len(_finite(hat)):
        if not shown:
            _no_data(ax)
        return False
    _line(ax, t, hat, color=ESTIMATE, lw=1.1, label="estimate")
    bound = info.get("bound") if info is not None else None
    if bound is None:
        return False
    at_bound = np.abs(np.nan_to_num(hat)) >= float(bound)
    if not at_bound.any():
        return False
    ax.fill_between(t, 0.0, 1.0, where=at_bound, transform=ax.get_xaxis_transform(),
                    color=CLIPPED, alpha=0.2, linewidth=0.0, label="at bound")
    # a mark where each stretch at the bound begins: visible however short it is
    starts = np.flatnonzero(at_bound & ~np.concatenate([[False], at_bound[:-1]]))
    ax.plot(t[starts[:MAX_CLIP_MARKS]], np.ones(min(len(starts), MAX_CLIP_MARKS)), ls="none",
            marker="v", color=CLIPPED, ms=5, clip_on=False, transform=ax.get_xaxis_transform())
    for sign in (-1.0, 1.0):
        if np.any(at_bound & (np.sign(hat) == sign)):
            ax.axhline(sign * float(bound), color=CLIPPED, lw=0.8, ls=":")
    return True


def _fig_estimates(r: FlightResult, t, onsets, out_dir: Path) -> Path:
    fh, ft = _series(r, "fault_hat", 4), _series(r, "fault_true", 4)
    dh, dt = _series(r, "dist_hat", 4), _series(r, "dist_true", 6)
    desc = _estimates_meta(r.meta)
    fig, axes = _figure(4, 2, size=(11.0, 8.0))
    clipped = False
    for i in range(4):
        clipped |= _draw_estimate(
            axes[i, 0], t, None if fh is None else fh[:, i], None if ft is None else ft[:, i],
            desc["fault_hat"][i] if desc else None, f"$\\hat f_{i + 1}$")
        axes[i, 0].set_ylabel(f"$f_{i + 1}$ ({_F_UNITS[i]})")
        clipped |= _draw_estimate(
            axes[i, 1], t, None if dh is None else dh[:, i],
            None if dt is None else dt[:, _D_TRUE_COLUMN[i]],
            desc["dist_hat"][i] if desc else None, f"$\\hat d_{{{_D_NAMES[i]}}}$")
        axes[i, 1].set_ylabel(f"$d_{{{_D_NAMES[i]}}}$ ({_D_UNITS[i]})")
    axes[0, 0].set_title("actuator faults: $\\hat f$ vs $f$", fontsize="medium")
    axes[0, 1].set_title("disturbances: $\\hat d$ vs $d$", fontsize="medium")
    _scale_from(np.ravel(axes), _fault_window_start(t, onsets))
    h_on = _mark_onsets(np.ravel(axes), onsets)
    _finish_time_axes(fig, axes, t, min_span=1e-2)
    handles = [Line2D([], [], color=ESTIMATE, lw=1.1, label="estimate"),
               Line2D([], [], color=REFERENCE, lw=1.0, ls="--", label="true"), h_on]
    if clipped:
        handles.append(Patch(color=CLIPPED, alpha=0.2,
                             label="▼ at its projection bound (|estimate| ≥ bound)"))
    _fig_legend(fig, handles)
    fig.suptitle(_title(r.meta, "Fault and disturbance estimates"))
    return _save(fig, out_dir / "estimates.png")


def thrust_channel_sum(r: FlightResult) -> tuple[np.ndarray, np.ndarray] | None:
    """(f_hat_1/m_believed + d_hat_z, f_1/m_true + d_z) per tick, m/s^2, as
    `evaluate.fault_estimate_figures` forms them; None without both masses in the meta
    (meta["estimates"]["believed_mass_kg"], meta["true_mass_kg"]) or the series."""
    desc = _estimates_meta(r.meta)
    m_true = r.meta.get("true_mass_kg")
    fh, ft = _series(r, "fault_hat", 4), _series(r, "fault_true", 4)
    dh, dt = _series(r, "dist_hat", 4), _series(r, "dist_true", 6)
    if desc is None or m_true is None or any(a is None for a in (fh, ft, dh, dt)):
        return None
    m_hat = float(desc["believed_mass_kg"])
    return fh[:, 0] / m_hat + dh[:, 0], ft[:, 0] / float(m_true) + dt[:, 2]


def _fig_thrust_channel(r: FlightResult, t, onsets, out_dir: Path) -> Path | None:
    """f_1 and d_z both enter z'' and both estimates integrate s_z: only their sum is
    observable from the z channel (docs/controller.md). Its estimate against its truth."""
    pair = thrust_channel_sum(r)
    if pair is None:
        return None
    lumped_hat, lumped_true = pair
    desc = _estimates_meta(r.meta)
    fig, axes = _figure(2, size=(7.5, 5.5))
    ax0, ax1 = axes[:, 0]
    _line(ax0, t, lumped_true, color=REFERENCE, lw=1.0, ls="--",
          label=r"$f_1/m + d_z$ (true mass)")
    _line(ax0, t, lumped_hat, color=ESTIMATE, lw=1.1,
          label=r"$\hat f_1/\hat m + \hat d_z$ (believed mass)")
    off = [e["name"] for e in (desc["fault_hat"][0], desc["dist_hat"][0])
           if not e.get("enabled", True)]
    if off:
        ax0.text(0.01, 0.95, "off: " + ", ".join(off), transform=ax0.transAxes, ha="left",
                 va="top", fontsize="small", color="0.3", bbox=_NOTE_BOX)
    ax0.set_ylabel("z acceleration (m/s²)")
    _line(ax1, t, lumped_hat - lumped_true, color="black", lw=1.0, label="estimate − true")
    ax1.axhline(0.0, color="0.6", lw=0.6)
    ax1.set_ylabel("error (m/s²)")
    _scale_from(axes[:, 0], _fault_window_start(t, onsets))
    h_on = _mark_onsets(axes[:, 0], onsets)
    _finish_time_axes(fig, axes, t, min_span=1e-2)
    _fig_legend(fig, [*ax0.get_lines()[:2], ax1.get_lines()[0], h_on], ncol=2)
    fig.suptitle(_title(r.meta, "Thrust channel: the observable sum"))
    return _save(fig, out_dir / "thrust_channel_estimate.png")
