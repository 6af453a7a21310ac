"""One flight of a campaign, as one row of its table (what a Dask worker runs).

`fly_plan` flies a FlightPlan with `fly_mission`, into a temporary folder it deletes
(or into `keep_dir`), and returns a flat dict: the flight's index and id, its axis
values, every summary metric flattened (chattering_index.U1, final_fault_hat[0]), the
vehicle loss, the spin, the verdict, and the error, wall time and worker. A flight that
raises becomes a row with its error and no metrics: it never stops the campaign.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from fosmc_link.experiment.campaign_spec import FlightPlan

#: summary.json keys that are not the flight's figures (the mission, the machine), or
#: that get their own columns below; real_time_factor depends on the machine's load
NOT_METRICS = {"mission", "source", "controller", "preset", "transport", "duration_s", "seed",
               "expect", "expect_not_applicable", "faults", "disturbance", "provenance",
               "bridge", "controller_process", "vehicle_lost", "spin", "passed", "failures",
               "real_time_factor"}

#: the columns every row has, in this order, before the axis values and the metrics
ROW_KEYS = ("index", "flight_id", "controller_kind", "controller_preset", "passed", "failures",
            "vehicle_lost_reason", "vehicle_lost_t_s", "vehicle_lost_detail", "spin",
            "spin_from_s", "spin_max_yaw_rate_rad_s", "error", "wall_time_s", "worker")


def flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    """Nested tables as "a.b" and lists as "a[i]"; ints as floats (one type per column)."""
    if isinstance(value, dict):
        for k, v in value.items():
            flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            flatten(v, f"{prefix}[{i}]", out)
    elif isinstance(value, bool) or value is None or isinstance(value, str):
        out[prefix] = value
    elif isinstance(value, (int, float)):
        out[prefix] = float(value)
    else:
        out[prefix] = str(value)


def summary_row(summary: dict[str, Any]) -> dict[str, Any]:
    """A summary.json as the table's columns."""
    row: dict[str, Any] = {"controller_kind": summary["controller"],
                           "controller_preset": summary["preset"],
                           "passed": bool(summary["passed"]),
                           "failures": "; ".join(summary["failures"])}
    lost = summary.get("vehicle_lost") or {}
    row["vehicle_lost_reason"] = lost.get("reason")
    row["vehicle_lost_t_s"] = float(lost["t_s"]) if "t_s" in lost else None
    row["vehicle_lost_detail"] = lost.get("detail")
    spin = summary.get("spin")
    row["spin"] = spin is not None
    row["spin_from_s"] = float(spin["from_s"]) if spin and "from_s" in spin else None
    row["spin_max_yaw_rate_rad_s"] = float(spin["max_yaw_rate_rad_s"]) \
        if spin and "max_yaw_rate_rad_s" in spin else None
    metrics: dict[str, Any] = {}
    for key, value in summary.items():
        if key not in NOT_METRICS:
            flatten(value, key, metrics)
    row.update(metrics)
    return row


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "local"


def fly_plan(plan: FlightPlan, keep_dir: str | None = None) -> dict[str, Any]:
    """Fly one plan and return its row; an exception becomes the row's `error`."""
    from fosmc_link.experiment.flight import fly_mission
    from fosmc_link.experiment.spec import mission_from_dict

    row: dict[str, Any] = {"index": plan.index, "flight_id": plan.flight_id,
                           **{k: None for k in ROW_KEYS[2:]}}
    row.update(plan.values)
    out = Path(keep_dir) / f"{plan.index:06d}-{plan.flight_id}" if keep_dir else \
        Path(tempfile.mkdtemp(prefix=f"fosmc-campaign-{plan.index:06d}-"))
    if keep_dir:  # what an earlier, killed run of this same flight left: flown again
        shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    try:
        mission = mission_from_dict(plan.mission, plan.source)
        result = fly_mission(mission, out, transport=plan.transport, figures=False,
                             logs=keep_dir is not None)
        row.update(summary_row(result.summary))
        row.update(plan.values)  # the axis values win over a metric of the same name
    except Exception as exc:  # noqa: BLE001 - a failing flight is a row, not the end
        last = traceback.extract_tb(exc.__traceback__)[-1:] or None
        where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        row["error"] = f"{type(exc).__name__}: {exc}{where}"
        row["passed"] = False
    finally:
        if not keep_dir:
            shutil.rmtree(out, ignore_errors=True)
    row["wall_time_s"] = time.perf_counter() - start
    row["worker"] = _worker_name()
    return row


def same_metrics(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Two rows with equal figures (wall time and worker aside); NaN equals NaN."""
    skip = {"wall_time_s", "worker"}
    keys = (set(a) | set(b)) - skip
    for k in keys:
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True
