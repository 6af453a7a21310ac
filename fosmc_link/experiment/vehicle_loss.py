"""Whether a flight lost its vehicle, from its time series (the report's side of
fosmc_link.protocol.loss), and whether it spun.

The report runs the same `LossMonitor` over the logged rows that the controller ran
online, so a report rebuilt from the logs gives the same record; the flight's meta adds
what the logs cannot show (the link's envelope: a state that was refused has no row).
Logs that keep every n-th tick only (n > 1, experiment/spec_log.py) are too thin for the
monitor's rules: the report then takes the online record, made at every tick, alone
(summary.json's "vehicle_lost_from" says which).
A spin is not a loss: a vehicle may spin and hold its position.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import Mission
from fosmc_link.protocol.loss import monitor_from_config

#: rows the monitor gets as Python floats at a time (450,000 at once took some 250 MB)
CHUNK_ROWS = 10_000


def monitored_loss(result: FlightResult, mission: Mission) -> dict[str, Any] | None:
    """The first loss record the mission's monitor finds in the rows (None: none)."""
    monitor = monitor_from_config(mission.loss.monitor_settings(
        mission.world.terrain_below_home_m, mission.truth()), mission.source)
    if monitor is None:
        return None
    d = result.data
    keys = ("t_s", "position_m", "velocity_m_s", "euler_rad", "ref_position_m")
    for start in range(0, len(d["t_s"]), CHUNK_ROWS):  # Python floats a block at a time
        block = [d[k][start:start + CHUNK_ROWS].tolist() for k in keys]
        for row in zip(*block, strict=True):
            lost = monitor.update(*row)
            if lost is not None:
                return lost
    return None


def vehicle_loss(result: FlightResult, mission: Mission) -> dict[str, Any] | None:
    """summary.json's "vehicle_lost": the earlier of the monitor's record over the rows and
    the flight's own (meta["vehicle_lost"]: the link's envelope, or the online monitor's,
    which is the same record)."""
    if thinned(result):  # the online monitor saw every tick; the rows are a sample
        return result.meta.get("vehicle_lost")
    found = [r for r in (result.meta.get("vehicle_lost"), monitored_loss(result, mission))
             if r is not None]
    return min(found, key=lambda r: r["t_s"]) if found else None


def thinned(result: FlightResult) -> bool:
    """Whether the flight's logs keep fewer ticks than it flew (flight.json's
    log_every_n_ticks > 1)."""
    return result.meta.get("log_every_n_ticks", 1) > 1


def spin(result: FlightResult, yaw_rate_rad_s: float, hold_s: float) -> dict[str, Any] | None:
    """summary.json's "spin": from when |yaw rate| stayed beyond `yaw_rate_rad_s` for
    `hold_s` (s), and the largest |yaw rate| from then on (rad/s); None if it never did.
    The yaw rate is the difference of the unwrapped logged yaw (the log has no body
    rates), so it is dpsi/dt, which is r only when level."""
    t = result.t_s
    if len(t) < 2:
        return None
    rate = np.abs(np.diff(np.unwrap(result.euler_rad[:, 2])) / np.diff(t))
    above = np.concatenate(([False], rate > yaw_rate_rad_s, [False]))
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):  # runs of rate[start:stop]
        if t[stop] - t[start] >= hold_s - 1e-9:
            return {"max_yaw_rate_rad_s": float(np.max(rate[start:])),
                    "from_s": float(t[start])}
    return None


def loss_figures(result: FlightResult, mission: Mission) -> dict[str, Any]:
    """The two summary fields: "vehicle_lost" and "spin"."""
    spec = mission.loss
    return {"vehicle_lost": vehicle_loss(result, mission),
            "vehicle_lost_from": "online" if thinned(result) else "logs and online",
            "spin": spin(result, spec.spin_yaw_rate_rad_s, spec.spin_s)}
