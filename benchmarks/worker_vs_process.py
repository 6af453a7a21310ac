"""One in-process flight in a campaign's Dask worker against the same flight in a plain
process, paired flight by flight.

Usage:
    python benchmarks/worker_vs_process.py [--flights 12] [--mission paper-example-2] [--json F]

Three ways to fly the mission (`fly_mission(..., transport="in-process", figures=False,
logs=False)`, as a campaign flies a flight whose logs it does not keep; `--logs` keeps them),
each in a process started and warmed (one flight) before the clock:

* worker - a one-worker LocalCluster as a campaign starts it (`local_cluster(1)`), unpinned;
* worker pinned - the same with `pin_cores=True`: the worker's threads on the first core, as
  a campaign of in-process flights runs them;
* process - a plain Python process reading "fly" lines on its stdin, pinned to that same
  core: this machine's two cores run at unequal speeds that change by the second
  (benchmarks/core_speed.py), so a flight on the other core is not the same flight.

Each round flies one flight each way, in reverse order every other round. Per flight: the
loop's time (the flight's summary: duration / real-time factor) and `fly_mission`'s wall
time. The ratios are each round's worker flight over that round's process flight, and
their median over the rounds: this machine's speed drifts by 2x within minutes, and a ratio
of flights a second apart cancels it. Nothing here is pass/fail.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def fly(mission: str, logs: bool) -> tuple[float, float]:
    """One flight: (the loop's seconds, fly_mission's seconds)."""
    from fosmc_link.experiment.flight import fly_mission

    out = Path(tempfile.mkdtemp(prefix="worker-vs-process-"))
    try:
        start = time.perf_counter()
        r = fly_mission(mission, out / "run", transport="in-process", figures=False,
                        logs=logs)
        wall = time.perf_counter() - start
        return r.summary["duration_s"] / r.summary["real_time_factor"], wall
    finally:
        shutil.rmtree(out, ignore_errors=True)


def serve(mission: str, logs: bool) -> None:
    """The plain process, on the first core: one flight per line on stdin, its figures as a
    JSON line."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    for _ in sys.stdin:
        print(json.dumps(fly(mission, logs)), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--flights", type=int, default=12, help="rounds, one flight each way")
    ap.add_argument("--mission", default="paper-example-2")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--logs", action="store_true", help="flights that write their logs")
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.mission, args.logs)
        return
    from distributed import Client

    from fosmc_link.experiment.campaign import local_cluster

    print(f"load average {os.getloadavg()}")
    plain = subprocess.Popen([sys.executable, __file__, "--serve", "--mission", args.mission] +
                             (["--logs"] if args.logs else []),
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def in_process() -> tuple[float, float]:
        assert plain.stdin is not None and plain.stdout is not None
        plain.stdin.write("fly\n")
        plain.stdin.flush()
        return tuple(json.loads(plain.stdout.readline()))  # type: ignore[return-value]

    with local_cluster(1) as loose, Client(loose) as a, \
            local_cluster(1, pin_cores=True) as pinned, Client(pinned) as b:
        ways = {"worker": lambda: a.submit(fly, args.mission, args.logs, pure=False).result(),
                "worker pinned": lambda: b.submit(fly, args.mission, args.logs,
                                                  pure=False).result(),
                "process": in_process}
        for way in ways.values():  # warm: imports, JSBSim's first load
            way()
        got: dict[str, list[tuple[float, float]]] = {k: [] for k in ways}
        for i in range(args.flights):
            for name, way in (list(ways.items()) if i % 2 == 0 else
                              list(reversed(ways.items()))):
                got[name].append(way())
    assert plain.stdin is not None
    plain.stdin.close()
    plain.wait()
    base = got["process"]
    report = {}
    print(f"{args.mission}, {args.flights} rounds")
    for name, flights in got.items():
        loop = statistics.median(x[0] / b[0] for x, b in zip(flights, base, strict=True))
        wall = statistics.median(x[1] / b[1] for x, b in zip(flights, base, strict=True))
        report[name] = {"loop_s": [x[0] for x in flights], "wall_s": [x[1] for x in flights],
                        "loop_over_process": loop, "wall_over_process": wall}
        print(f"{name:14s} loop median {statistics.median(x[0] for x in flights):.3f} s, "
              f"fly_mission {statistics.median(x[1] for x in flights):.3f} s; "
              f"over the process, paired: loop {loop:.3f}, fly_mission {wall:.3f}")
    print(f"load average {os.getloadavg()}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
