"""The telemetry log's clock: what each record's 8-byte stamp says.

pymavlink's tools (mavutil, mavlogdump, mavflighttime, MAVExplorer) read a tlog's stamps
as the wall clock, µs since 1970. Both processes stamp a record with the flight's start
on the wall clock plus the sim time it belongs to, so the stamps move on with the flight
(never back, in lockstep as in real time) and a log reads as the flight's own hours. The
start is given (the run's, from run.json) or taken once, when the process starts; it is
the only wall-clock number in any log (docs/mavlink.md, "tlogs").
"""

from __future__ import annotations

import time
from collections.abc import Callable


def tlog_clock(start_unix_us: int | None,
               sim_usec: Callable[[], int]) -> tuple[int, Callable[[], int]]:
    """The start (µs since 1970: `start_unix_us`, or now when None) and the stamp clock:
    that start plus `sim_usec()`, the sim time in µs."""
    start = time.time_ns() // 1000 if start_unix_us is None else int(start_unix_us)
    return start, lambda: start + sim_usec()
