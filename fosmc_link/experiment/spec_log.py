"""The mission's [log] table: which control ticks the flight's logs keep. Part of the typed
spec (`fosmc_link.experiment.spec.Mission.log`); README ("Mission files") and docs/logs.md
give the policy.

Every log of a flight (controller.csv, bridge.csv, timeseries.csv, the sim link's traffic in
flight.tlog) keeps the same ticks: tick k (k = 0, 1, ... from the flight's start) when
k % every_n_ticks == 0. Without `every_n_ticks` a flight keeps every tick while its ticks
fit in `row_budget` rows, and a longer one every k-th, k = ceil(ticks / row_budget), so a
30-minute flight's folder stays small; `every_n_ticks = 1` keeps every tick whatever the
length (`fosmc-link run --full-rate-logs`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from fosmc_link.experiment import spec_check as check

#: rows a log keeps by default: 100 s at 250 Hz, a run folder of about 75 MB (about 2.9 kB a
#: tick in its four logs, and the figures)
ROW_BUDGET = 25_000


@dataclass(frozen=True)
class LogSpec:
    """every_n_ticks: keep every n-th control tick (1: all; None: from the row budget);
    row_budget: the rows a log may hold before the default thins it."""

    every_n_ticks: int | None = None
    row_budget: int = ROW_BUDGET

    def every_n(self, duration_s: float, control_hz: int) -> int:
        """The n of a flight of `duration_s` at `control_hz`: every_n_ticks if given, else 1
        while its ticks fit in the budget, else ceil(ticks / row_budget)."""
        if self.every_n_ticks is not None:
            return self.every_n_ticks
        return max(1, math.ceil(round(duration_s * control_hz) / self.row_budget))

    def to_dict(self) -> dict[str, Any]:
        """The keys given (TOML has no null: every_n_ticks None is left out)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


def log_spec(d: dict[str, Any], path: str) -> LogSpec:
    """[log]: every_n_ticks and row_budget, integers >= 1."""
    out = {k: check.number(v, path, f"log.{k}", low=1, integer=True) for k, v in d.items()}
    return LogSpec(**out)


def describe(every_n: int, ticks: int, control_hz: int, spec: LogSpec) -> str:
    """The line `fosmc-link run` prints for a flight whose logs are thinned."""
    why = (f"[log] every_n_ticks = {every_n}" if spec.every_n_ticks is not None
           else f"{ticks:,} ticks > the row budget of {spec.row_budget:,}")
    return (f"logs keep one control tick in {every_n} ({control_hz / every_n:.4g} Hz of "
            f"{control_hz} Hz; {why}); the vehicle-loss check stays online at every tick; "
            "--full-rate-logs keeps every tick")
