"""A fault campaign's envelope (`fosmc-link envelope TABLE`): where each controller holds.

From a campaign table with a rho axis (`faults[N].rho`) and a target axis
(`faults[N].target`): per group of the other axes (a trajectory, a mass; the controller
aside), a heatmap of the max position error after the fault over (target, rho), one panel
per controller, lost vehicles and failed flights marked; and a line of the smallest rho
each controller survived (the vehicle kept, the flight flown) per target. The same figures
as text: envelope.md.
"""

from __future__ import annotations

import json
import math
import re
import textwrap
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import LogNorm

from fosmc_link.experiment.campaign_table import axis_keys_of, read_rows
from fosmc_link.experiment.plots_common import _figure, _save

METRIC = "max_position_error_after_fault_m"
SKIP = {"index", "flight_id", "wall_time_s", "worker"}


class EnvelopeError(ValueError):
    """A table the envelope cannot be drawn from; the message says what it lacks."""


def _axis(rows: list[dict[str, Any]], pattern: str, path: Path) -> str:
    names = [k for k in rows[0] if re.fullmatch(pattern, k)]
    if not names:
        raise EnvelopeError(f"{path}: no column matches {pattern!r}: the envelope needs a "
                            "campaign over faults[N].rho and faults[N].target")
    return names[0]


def _controller(row: dict[str, Any]) -> str:
    value = row.get("controller")
    return str(value) if value is not None else \
        f"{row['controller_kind']}:{row['controller_preset']}"


def _hashable(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, (list, dict)) else value


def survived(row: dict[str, Any]) -> bool:
    return row.get("error") is None and row.get("vehicle_lost_reason") is None


def envelope(rows: list[dict[str, Any]], rho_key: str, target_key: str,
             group_keys: list[str]) -> dict[tuple, dict[str, dict[tuple, dict[str, Any]]]]:
    """{group values: {controller: {(target, rho): row}}}."""
    out: dict[tuple, dict[str, dict[tuple, dict[str, Any]]]] = defaultdict(
        lambda: defaultdict(dict))
    for r in rows:
        group = tuple(_hashable(r.get(k)) for k in group_keys)
        out[group][_controller(r)][(r[target_key], r[rho_key])] = r
    return out


def smallest_rho_survived(cells: dict[tuple, dict[str, Any]], target: str) -> float | None:
    """The smallest rho at which the vehicle was kept, for one target (None: never)."""
    kept = [rho for (t, rho), r in cells.items() if t == target and survived(r)]
    return min(kept) if kept else None


def _group_title(group_keys: list[str], group: tuple) -> str:
    return ", ".join(f"{k} = {v}" for k, v in zip(group_keys, group, strict=True)) or "all"


def _heatmaps(per_ctl, targets, rhos, title: str, path: Path) -> Path:
    n = len(per_ctl)
    fig, axes = _figure(1, n, size=(3.2 * n + 1.2, 3.6), sharex=False)
    values = [r.get(METRIC) for cells in per_ctl.values() for r in cells.values()]
    finite = [v for v in values if v is not None and math.isfinite(v) and v > 0]
    norm = LogNorm(min(finite), max(finite)) if finite and min(finite) < max(finite) else None
    image = None
    for ax, (ctl, cells) in zip(axes[0], per_ctl.items(), strict=True):
        grid = np.full((len(rhos), len(targets)), np.nan)
        for (t, rho), r in cells.items():
            v = r.get(METRIC)
            grid[rhos.index(rho), targets.index(t)] = np.nan if v is None else v
            if not survived(r):
                ax.text(targets.index(t), rhos.index(rho), "x" if r.get("error") is None
                        else "E", ha="center", va="center", color="white", fontsize="small")
        image = ax.imshow(grid, origin="lower", aspect="auto", norm=norm, cmap="viridis")
        ax.set_xticks(range(len(targets)), targets, fontsize="small")
        ax.set_yticks(range(len(rhos)), [f"{r:g}" for r in rhos], fontsize="small")
        ax.set_title(ctl, fontsize="small")
        ax.set_xlabel("fault target")
    axes[0][0].set_ylabel("rho (effectiveness kept)")
    if image is not None:
        fig.colorbar(image, ax=list(axes[0]), label="max position error after the fault (m)")
    fig.suptitle(f"{title}  (x: vehicle lost, E: flight raised)", fontsize="small")
    return _save(fig, path)


def _survival_lines(per_ctl, targets, title: str, path: Path) -> Path:
    fig, axes = _figure(1, 1, size=(7.0, 3.6))
    ax = axes[0][0]
    # each controller a little to the side of its target, so that equal values stay visible
    shifts = np.linspace(-0.15, 0.15, len(per_ctl)) if len(per_ctl) > 1 else [0.0]
    for (ctl, cells), dx in zip(per_ctl.items(), shifts, strict=True):
        ys = [smallest_rho_survived(cells, t) for t in targets]
        ax.plot(np.arange(len(targets)) + dx, [np.nan if y is None else y for y in ys],
                marker="o", label=ctl)
    ax.set_xticks(range(len(targets)), targets)
    ax.set_xlabel("fault target")
    ax.set_ylabel("smallest rho survived")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="center left", bbox_to_anchor=(1.01, 0.5))  # off the data
    ax.set_title(textwrap.fill(title, 70), fontsize="x-small")
    return _save(fig, path)


def write_envelope(table: Path | str, out_dir: Path | str | None = None) -> list[Path]:
    """envelope-<k>.png, survival-<k>.png per group of the other axes, and envelope.md."""
    table = Path(table)
    rows = read_rows(table)
    if not rows:
        raise EnvelopeError(f"{table}: no rows")
    rho_key = _axis(rows, r"faults\[\d+\]\.rho", table)
    target_key = _axis(rows, r"faults\[\d+\]\.target", table)
    group_keys = [k for k in axis_keys_of(table)
                  if k not in (rho_key, target_key, "controller") and k not in SKIP]
    out = Path(out_dir) if out_dir is not None else table.parent
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    lines = [f"# Fault envelope of {table}", ""]
    for k, (group, per_ctl) in enumerate(envelope(rows, rho_key, target_key,
                                                  group_keys).items()):
        targets = sorted({t for cells in per_ctl.values() for t, _ in cells})
        rhos = sorted({rho for cells in per_ctl.values() for _, rho in cells})
        title = _group_title(group_keys, group)
        paths.append(_heatmaps(per_ctl, targets, rhos, title, out / f"envelope-{k}.png"))
        paths.append(_survival_lines(per_ctl, targets, title, out / f"survival-{k}.png"))
        lines += [f"## {title}", "", "smallest rho survived:", "",
                  "| controller | " + " | ".join(targets) + " |",
                  "|---|" + "---|" * len(targets)]
        for ctl, cells in per_ctl.items():
            ys = [smallest_rho_survived(cells, t) for t in targets]
            lines.append(f"| {ctl} | " + " | ".join("never" if y is None else f"{y:g}"
                                                    for y in ys) + " |")
        lines.append("")
    md = out / "envelope.md"
    md.write_text("\n".join(lines))
    return [*paths, md]
