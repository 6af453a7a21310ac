"""Benchmark of campaigns (fosmc_link.experiment.campaign): throughput and overhead.

Usage: python benchmarks/bench_campaign.py [--rounds N] [--duration S] [--json out.json]

The campaign: `hover-motor-loss` cut to `--duration` s (default 4), the fault at 1 s, over
4 values of rho and the 4 motors: 16 in-process flights. Each round flies it four ways,
interleaved so that a slow spell of the machine touches all four alike:

* bare: `fly_mission(..., transport="in-process", figures=False, logs=False)`, as a
  campaign flies a flight whose logs it does not keep, for each of the 16 missions, one
  after another, in this process (no campaign machinery at all);
* serial: `run_campaign(workers=0)` (the campaign's plans, rows, Parquet parts and merge,
  without Dask);
* 1 worker and 2 workers: `run_campaign` against a LocalCluster of that many one-thread
  worker processes, started (and warmed by one flight each) before the clock starts, so the
  figure is the campaign's, not the cluster's start-up (printed apart);
* (the ways in the reverse order every other round, so a drift of the machine's speed
  within a round weighs on all alike)
* the machine's own ceiling, without Dask: the same bare flights split between two plain
  processes (started and warmed before the clock) against all of them in one. What keeps
  this under 2x is the machine (two flights beside each other on its two cores), and it
  bounds what any engine could reach here.

Beside each campaign's time: the flights' own wall time summed, over workers x the
campaign's wall time (1.0: every worker flew all the time, no time lost to the machinery).
With 2 workers and a ratio near 1 but no 2x throughput, the flights themselves ran slower:
the second core was not free (another process on it).

Targets: 2 workers / 1 worker throughput >= 1.8x on 2 cores; campaign overhead per flight
(serial against bare, and 1 worker against bare) <= 5 %. Each figure is the median over
rounds; the load average is printed first and last, as the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fosmc_link.experiment.campaign import local_cluster, run_campaign
from fosmc_link.experiment.campaign_spec import campaign_from_dict
from fosmc_link.experiment.campaign_table import read_rows
from fosmc_link.experiment.flight import fly_mission
from fosmc_link.experiment.spec import mission_from_dict

TARGET_RATIO = 1.8
TARGET_OVERHEAD = 0.05


def make_campaign(duration_s: float):
    data = {"name": "bench", "mission": "hover-motor-loss",
            "set": {"duration_s": duration_s, "faults[0].start_s": 1.0,
                    "expect.metrics_from_s": 0.5},
            "axes": {"faults[0].rho": [0.9, 0.8, 0.7, 0.6],
                     "faults[0].target": ["motor1", "motor2", "motor3", "motor4"]}}
    return campaign_from_dict(data, Path("bench.toml"))


def time_bare(campaign, tmp: Path) -> float:
    return time_bare_plans(campaign.plans, tmp)


def time_campaign(campaign, out: Path, busy: list[float], **kwargs) -> float:
    """The campaign's wall time; appends to `busy` the flights' summed wall time (their
    rows' wall_time_s) per worker and second: 1 when every worker flew all the time."""
    start = time.perf_counter()
    r = run_campaign(campaign, out, **kwargs)
    elapsed = time.perf_counter() - start
    assert r.flown == len(campaign) and r.errors == 0, r
    rows = read_rows(r.table)
    busy.append(sum(row["wall_time_s"] for row in rows) /
                (len({row["worker"] for row in rows}) * elapsed))
    return elapsed


def fly_bare_plans(plans, out: str) -> float:
    """In a plain process: fly these plans bare, one after another; their wall time."""
    return time_bare_plans(plans, Path(out))


def time_bare_plans(plans, tmp: Path) -> float:
    start = time.perf_counter()
    for plan in plans:
        fly_mission(mission_from_dict(plan.mission, plan.source), tmp / f"bare-{plan.index}",
                    transport="in-process", figures=False, logs=False)
    return time.perf_counter() - start


def time_processes(pool, campaign, tmp: Path, n: int) -> float:
    """The bare flights dealt out to `n` of the pool's processes, flown at once."""
    plans = list(campaign.plans)
    start = time.perf_counter()
    pool.starmap(fly_bare_plans, [(plans[i::n], str(tmp / f"p{n}-{i}")) for i in range(n)])
    return time.perf_counter() - start


def start_cluster(n: int, campaign, tmp: Path):
    start = time.perf_counter()
    # the cluster run_campaign starts (its flights all in process: pinned), kept across rounds
    cluster = local_cluster(n, pin_cores=True)
    up_s = time.perf_counter() - start
    warm = campaign_from_dict({"name": "warm", "mission": "hover-motor-loss",
                               "set": {"duration_s": 0.5},
                               "axes": {"seed": list(range(1, n + 1))}}, Path("warm.toml"))
    run_campaign(warm, tmp / f"warm-{n}", scheduler=cluster.scheduler_address)
    return cluster, up_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=4.0, help="each flight's seconds")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {os.cpu_count()} cores; "
          f"Python {sys.version.split()[0]}")
    campaign = make_campaign(args.duration)
    times: dict[str, list[float]] = {"bare": [], "serial": [], "1 worker": [], "2 workers": [],
                                     "1 process": [], "2 processes": []}
    busy: dict[str, list[float]] = {k: [] for k in ("serial", "1 worker", "2 workers")}
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp_name, \
            multiprocessing.get_context("spawn").Pool(2) as pool:
        tmp = Path(tmp_name)
        clusters = {n: start_cluster(n, campaign, tmp) for n in (1, 2)}
        pool.starmap(fly_bare_plans, [(campaign.plans[:1], str(tmp / f"warm-p{i}"))
                                      for i in range(2)])
        try:
            for r in range(args.rounds):
                ways = [
                    ("bare", lambda r=r: time_bare(campaign, tmp / f"r{r}")),
                    ("1 process", lambda r=r: time_processes(pool, campaign, tmp / f"r{r}", 1)),
                    ("2 processes", lambda r=r: time_processes(pool, campaign, tmp / f"r{r}",
                                                               2)),
                    ("serial", lambda r=r: time_campaign(campaign, tmp / f"serial-{r}",
                                                         busy["serial"], workers=0)),
                ] + [(f"{n} worker" + ("s" if n > 1 else ""),
                      lambda r=r, n=n, c=c: time_campaign(
                          campaign, tmp / f"w{n}-{r}", busy[f"{n} worker" + ("s" if n > 1
                                                                              else "")],
                          scheduler=c.scheduler_address))
                     for n, (c, _) in clusters.items()]
                # every other round in the reverse order: a machine that drifts over a
                # round's minute slows the first and the last ways alike
                for key, way in (ways if r % 2 == 0 else ways[::-1]):
                    times[key].append(way())
        finally:
            for cluster, _ in clusters.values():
                cluster.close()
    med = {k: statistics.median(v) for k, v in times.items()}
    n = len(campaign)
    for k, v in times.items():
        print(f"{k:>10}: {n} flights in {med[k]:.2f} s (median of {len(v)}: "
              f"{', '.join(f'{x:.2f}' for x in v)}), {n / med[k]:.2f} flights/s" +
              (f"; flights' time / (workers x wall) {statistics.median(busy[k]):.2f}"
               if k in busy else ""))
    ratio = med["1 worker"] / med["2 workers"]
    ceiling = med["1 process"] / med["2 processes"]
    over_serial = med["serial"] / med["bare"] - 1
    over_one = med["1 worker"] / med["bare"] - 1
    print(f"throughput 2 workers / 1 worker: {ratio:.2f}x (target >= {TARGET_RATIO}x; ratio "
          f"{ratio / TARGET_RATIO:.2f})")
    print(f"the machine's ceiling, bare flights in 2 processes / in 1: {ceiling:.2f}x; "
          f"2 workers reach {ratio / ceiling:.0%} of it")
    for label, over in (("serial", over_serial), ("1 worker", over_one)):
        print(f"overhead per flight, {label} vs bare: {over:+.1%} (target <= "
              f"{TARGET_OVERHEAD:.0%}; {(med[label] - med['bare']) / n * 1e3:+.1f} ms/flight)")
    # bare flights here share this process with both clusters' schedulers and nannies;
    # a plain process of their own is the stricter baseline
    over_plain = med["1 worker"] / med["1 process"] - 1
    print(f"overhead per flight, 1 worker vs the same flights in a plain process: "
          f"{over_plain:+.1%} ({(med['1 worker'] - med['1 process']) / n * 1e3:+.1f} ms/flight)")
    print("cluster start-up (not in the figures): " + ", ".join(
        f"{k} worker(s) {up:.2f} s" for k, (_, up) in clusters.items()))
    end = os.getloadavg()
    print(f"load average at the end {end[0]:.2f} {end[1]:.2f} {end[2]:.2f}")
    if args.json:
        args.json.write_text(json.dumps({
            "benchmark": "campaign", "loadavg": load, "loadavg_end": end, "times_s": times,
            "ratio_2_over_1": ratio, "ceiling_2_over_1": ceiling, "overhead_serial": over_serial,
            "overhead_1_worker": over_one, "overhead_1_worker_vs_plain": over_plain,
            "flight_duration_s": args.duration}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
