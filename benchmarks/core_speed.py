"""Each core's speed right now, read by a fixed pure-Python loop pinned to it.

Usage: python benchmarks/core_speed.py [--seconds 30]   (a trace: each core's loop time, per second)

This machine's two cores do not run at one speed. Each one runs the same Python loop in its
fast time or in about twice that (up to 2.5x), and changes on its own, independently of the
other, every second to some tens of seconds. The cause is outside this VM: nothing in it
shows one (no steal time, no other load). A benchmark that compares two ways of flying by wall
time, one after the other or one core against two, compares the cores' speeds as much as the
ways. `core_times` reads each core's speed: the calling thread pinned to each core in turn,
the loop's best of a few short runs (about 0.4 ms each at the fast speed), the thread's own
affinity given back after. The trace shows the machine's state before a benchmark; it does
not correct one (a reading before and after a way did not predict the way's time well
enough: a core's speed can change within a second).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

#: iterations of the probe loop: about 0.4 ms at this machine's fast speed
PROBE_N = 10_000
#: a reading this much over the fastest seen on its core is that core's slow speed (the two
#: speeds are about 2x apart)
SLOW_OVER_FAST = 1.35


def _loop(n: int) -> int:
    s = 0
    for i in range(n):
        s += i * i % 7
    return s


def _best_s(n: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        _loop(n)
        best = min(best, time.perf_counter() - start)
    return best


def cores() -> list[int]:
    """The cores this process may run on ([0] where the OS cannot pin)."""
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]


def core_times(n: int = PROBE_N, repeat: int = 3) -> dict[int, float]:
    """{core: the probe loop's best seconds there}. Without CPU affinity (not Linux): the
    calling thread's own core, whichever it is, as core 0."""
    if not hasattr(os, "sched_setaffinity"):
        return {0: _best_s(n, repeat)}
    old = os.sched_getaffinity(0)  # 0: the calling thread, on Linux
    out: dict[int, float] = {}
    try:
        for core in cores():
            os.sched_setaffinity(0, {core})
            out[core] = _best_s(n, repeat)
    finally:
        os.sched_setaffinity(0, old)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    readings: list[dict[int, float]] = []
    per_second: list[dict[int, float]] = []
    for _ in range(max(1, int(args.seconds))):
        start = len(readings)
        deadline = time.perf_counter() + 1.0
        while time.perf_counter() < deadline:
            readings.append(core_times())
        got = readings[start:]
        per_second.append({c: statistics.median(r[c] for r in got) for c in got[0]})
    best = {c: min(r[c] for r in readings) for c in readings[0]}
    for c in best:
        trace = " ".join(f"{s[c] / best[c]:.2f}" for s in per_second)
        print(f"core {c}: fastest {best[c] * 1e3:.3f} ms; each second's median over it: {trace}")
    print(f"share of readings within {SLOW_OVER_FAST}x of the core's fastest: " + ", ".join(
        f"core {c} {sum(r[c] <= SLOW_OVER_FAST * best[c] for r in readings) / len(readings):.0%}"
        for c in best))
    return 0


if __name__ == "__main__":
    sys.exit(main())
