"""Benchmark of campaigns (fosmc_link.experiment.campaign): throughput and overhead.

Usage: python benchmarks/bench_campaign.py [--rounds N] [--duration S] [--json out.json]

The campaign: `hover-motor-loss` cut to `--duration` s (default 4), the fault at 1 s, over
4 values of rho and the 4 motors: 16 in-process flights. Each round flies it six ways, the
order reversed every other round:

* bare: `fly_mission(..., transport="in-process", figures=False, logs=False)`, as a
  campaign flies a flight whose logs it does not keep, for each of the 16 missions, one
  after another, in this process (beside both clusters' schedulers);
* 1 process, 2 processes: the same bare flights in one plain process, or split between two
  flying at once: the machine's own ceiling without Dask;
* serial: `run_campaign(workers=0)` (the campaign's plans, rows, journal and merge, without
  Dask), in this process;
* 1 worker, 2 workers: `run_campaign(client=...)` on a LocalCluster of that many
  one-thread worker processes, started (and warmed by one flight each) before the clock, so
  the figure is the campaign's, not the cluster's start-up or a connection's (printed
  apart).

Everything that flies alone flies on the first core: the bare and serial ways in this
thread, pinned for them; process k and worker k on core k. This machine's two cores do not
run at one speed (benchmarks/core_speed.py), so a way on the other core is not the same
way.

The figures: each ratio of the ways' medians over rounds, and each round's own pair's
ratio, then their median. Then, for the 1- and 2-worker campaigns, where the wall time went
(Dask's task stream: before the first task, after the last, between tasks, a worker waiting
at the end, a task's time outside its flights), the CPU seconds beside the flying threads'
(the workers' other threads; this process's scheduler and client), and with two workers
the ratio of their seconds per flight: over 1, their cores ran at unequal speeds, and no
engine's two workers reach twice one worker's throughput then.

Targets: 2 workers / 1 worker throughput >= 1.8x on 2 cores; campaign overhead per flight
(serial against bare, and 1 worker against bare) <= 5 %. The load average is printed first
and last, as the machine may be shared. benchmarks/campaign_instructions.py counts the
overhead in instructions, which do not drift.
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

from core_speed import cores  # benchmarks/, beside this script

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


def warm_campaign(flights: int):
    """A few 0.5-s flights that warm a worker (imports, JSBSim's first load)."""
    return campaign_from_dict({"name": "warm", "mission": "hover-motor-loss",
                               "set": {"duration_s": 0.5},
                               "axes": {"seed": list(range(1, flights + 1))}},
                              Path("warm.toml"))


def time_bare(campaign, tmp: Path) -> dict:
    with on_core(0):
        return {"s": time_bare_plans(campaign.plans, tmp)}


class on_core:  # noqa: N801 - used as `with on_core(k):`
    """The calling thread pinned to the k-th core this process may run on, for the block."""

    def __init__(self, k: int) -> None:
        self.core = cores()[k]

    def __enter__(self) -> None:
        if hasattr(os, "sched_setaffinity"):
            self.old = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {self.core})

    def __exit__(self, *exc) -> None:
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, self.old)


def time_campaign(campaign, out: Path, **kwargs) -> dict:
    """Fly the campaign (`run_campaign(campaign, out, **kwargs)`): its wall time, and where
    the workers' time went. On a `client` (a Client of the cluster), Dask's task stream
    gives each task's start and end on its worker, and so the time no flight flew:

    * pre: from the call to the first task's start (plans, the first dispatch);
    * post: from the last task's end to the return (results, journal, merge);
    * gaps: a worker's time between its tasks, summed over the workers;
    * tail: a worker's wait from its last task's end to the campaign's last;
    * in_task: the tasks' time outside the rows' own flights (fly_plan's wall_time_s):
      the task's unpickling and fly_plan's folder and row.

    `per_worker` is each worker's flights and their summed seconds: two workers on equal
    cores fly the same flights in the same time, and their per-flight times' ratio is the
    cores' speed ratio over that campaign.

    And the CPU seconds of it all (psutil, which distributed needs): each worker's thread
    that flew (the one whose CPU time grew the most), the worker's other threads (its event
    loop, comms), and this process (the scheduler and the client; also the other cluster's
    idle scheduler, so an upper bound). Shares of the same seconds on the same cores, they
    hold where wall-time figures drift with the machine's speed."""
    import psutil
    from distributed import get_task_stream

    tasks: list = []
    stream = kwargs.get("client")
    workers = [psutil.Process(pid) for pid in stream.run(os.getpid).values()] if stream \
        else []
    here = psutil.Process()
    cpu_before = (_cpu_s(here), [_thread_cpu_s(w) for w in workers])
    start_wall = time.time()
    start = time.perf_counter()
    if stream is None:
        r = run_campaign(campaign, out, **kwargs)
        elapsed = time.perf_counter() - start
    else:
        with get_task_stream(stream) as ts:
            r = run_campaign(campaign, out, **kwargs)
            elapsed = time.perf_counter() - start  # not the stream's own fetch, on exit
        tasks = ts.data
    cpu_after = (_cpu_s(here), [_thread_cpu_s(w) for w in workers])
    end_wall = start_wall + elapsed
    assert r.flown == len(campaign) and r.errors == 0, r
    rows = read_rows(r.table)
    per_worker: dict[str, list[float]] = {}
    for row in rows:
        w = per_worker.setdefault(row["worker"], [0, 0.0])
        w[0] += 1
        w[1] += row["wall_time_s"]
    got = {"s": elapsed, "busy": sum(w[1] for w in per_worker.values()) /
           (len(per_worker) * elapsed), "per_worker": sorted(per_worker.values())}
    if workers:
        grown = [{tid: t - old.get(tid, 0.0) for tid, t in new.items()}
                 for old, new in zip(cpu_before[1], cpu_after[1], strict=True)]
        got["cpu_flying_s"] = sum(max(g.values()) for g in grown)
        got["cpu_worker_rest_s"] = sum(sum(g.values()) - max(g.values()) for g in grown)
        got["cpu_here_s"] = cpu_after[0] - cpu_before[0]
    spans: dict[str, list[tuple[float, float]]] = {}
    for task in tasks:
        for ss in task["startstops"]:
            if ss["action"] == "compute":
                spans.setdefault(task["worker"], []).append((ss["start"], ss["stop"]))
    if spans:
        first = min(a for v in spans.values() for a, _ in v)
        last = max(b for v in spans.values() for _, b in v)
        for v in spans.values():
            v.sort()
        got.update(pre=first - start_wall, post=end_wall - last,
                   gaps=sum(b[0] - a[1] for v in spans.values() for a, b in
                            zip(v, v[1:], strict=False)),
                   tail=sum(last - v[-1][1] for v in spans.values()),
                   in_task=sum(b - a for v in spans.values() for a, b in v) -
                   sum(w[1] for w in per_worker.values()),
                   tasks=sorted(len(v) for v in spans.values()))
    return got


def _cpu_s(p) -> float:
    t = p.cpu_times()
    return t.user + t.system


def _thread_cpu_s(p) -> dict[int, float]:
    return {t.id: t.user_time + t.system_time for t in p.threads()}


def time_serial(campaign, out: Path) -> dict:
    with on_core(0):
        return time_campaign(campaign, out, workers=0)


def fly_bare_plans(plans, out: str) -> float:
    """In a plain process: fly these plans bare, one after another; their wall time."""
    return time_bare_plans(plans, Path(out))


def time_bare_plans(plans, tmp: Path) -> float:
    start = time.perf_counter()
    for plan in plans:
        fly_mission(mission_from_dict(plan.mission, plan.source), tmp / f"bare-{plan.index}",
                    transport="in-process", figures=False, logs=False)
    return time.perf_counter() - start


def _pin_here(k: int) -> None:
    """A pool process's initializer: the process on the k-th core."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cores()[k]})


def time_processes(pools, campaign, tmp: Path, n: int) -> dict:
    """The bare flights dealt out to the first `n` pools' processes (process k pinned to the
    k-th core, as worker k is), flown at once."""
    plans = list(campaign.plans)
    start = time.perf_counter()
    jobs = [pools[i].apply_async(fly_bare_plans, (plans[i::n], str(tmp / f"p{n}-{i}")))
            for i in range(n)]
    for job in jobs:
        job.get()
    return {"s": time.perf_counter() - start}


def start_cluster(n: int, campaign, tmp: Path):
    """The cluster run_campaign starts for in-process flights (pinned), warmed by a flight
    per worker, kept across rounds; its start-up time; the Client the campaigns fly on
    (and whose task stream times them); a connection's open and close, in seconds."""
    from distributed import Client

    start = time.perf_counter()
    cluster = local_cluster(n, pin_cores=True)
    up_s = time.perf_counter() - start
    run_campaign(warm_campaign(n), tmp / f"warm-{n}", scheduler=cluster.scheduler_address)
    connect = []
    for _ in range(3):  # what a campaign given a scheduler's address, not a client, pays
        start = time.perf_counter()
        Client(cluster.scheduler_address).close()
        connect.append(time.perf_counter() - start)
    return cluster, up_s, Client(cluster), statistics.median(connect)


WAYS = ("bare", "1 process", "2 processes", "serial", "1 worker", "2 workers")
#: (label, numerator way, denominator way, as a speed-up): each round's pair, then the median
PAIRS = (("throughput 2 workers / 1 worker", "1 worker", "2 workers", True),
         ("ceiling: 2 plain processes / 1", "1 process", "2 processes", True),
         ("cost per flight, serial vs bare", "serial", "bare", False),
         ("cost per flight, 1 worker vs bare", "1 worker", "bare", False),
         ("cost per flight, 1 worker vs a plain process", "1 worker", "1 process", False))


#: three workers' seconds per flight this close (max / min) make a round of even speeds
EVEN = 1.10


def even_rounds(record: dict[str, list[dict]]) -> list[int]:
    """The rounds in which the 1-worker campaign's worker and both of the 2-worker
    campaign's flew at one speed: the round's 2 / 1 ratio is then the engine's, not the
    cores' difference (each worker's seconds per flight from the rows' wall_time_s)."""
    out = []
    for r, (one, two) in enumerate(zip(record["1 worker"], record["2 workers"], strict=True)):
        per_flight = _per_flight(one) + _per_flight(two)
        if len(per_flight) == 3 and max(per_flight) / min(per_flight) <= EVEN:
            out.append(r)
    return out


def _per_flight(way: dict) -> list[float]:
    """Each worker's seconds per flight in one campaign (from its rows)."""
    return [s / n for n, s in way["per_worker"]]


def _share(ws: list[dict], key: str) -> str:
    """The median over rounds of `key`'s CPU seconds over the flying threads' seconds."""
    return f"{statistics.median(w[key] / w['cpu_flying_s'] for w in ws):+.1%}"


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
    record: dict[str, list[dict]] = {k: [] for k in WAYS}
    spawn = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp_name, \
            spawn.Pool(1, _pin_here, (0,)) as pool0, spawn.Pool(1, _pin_here, (1,)) as pool1:
        tmp = Path(tmp_name)
        pools = (pool0, pool1)
        clusters = {n: start_cluster(n, campaign, tmp) for n in (1, 2)}
        for i, pool in enumerate(pools):
            pool.apply(fly_bare_plans, (campaign.plans[:1], str(tmp / f"warm-p{i}")))
        try:
            for r in range(args.rounds):
                ways = {
                    "bare": lambda r=r: time_bare(campaign, tmp / f"r{r}"),
                    "1 process": lambda r=r: time_processes(pools, campaign, tmp / f"r{r}", 1),
                    "2 processes": lambda r=r: time_processes(pools, campaign, tmp / f"r{r}",
                                                              2),
                    "serial": lambda r=r: time_serial(campaign, tmp / f"serial-{r}"),
                    "1 worker": lambda r=r: time_campaign(campaign, tmp / f"w1-{r}",
                                                          client=clusters[1][2]),
                    "2 workers": lambda r=r: time_campaign(campaign, tmp / f"w2-{r}",
                                                           client=clusters[2][2])}
                # every other round in the reverse order: a machine that drifts over a
                # round's minute slows the first and the last ways alike
                for key in (WAYS if r % 2 == 0 else WAYS[::-1]):
                    record[key].append(ways[key]())
        finally:
            for cluster, _, client, _ in clusters.values():
                client.close()
                cluster.close()
    n = len(campaign)
    times = {k: [w["s"] for w in v] for k, v in record.items()}
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k:>11}: {n} flights in {med[k]:.2f} s (median of {len(v)}: "
              f"{', '.join(f'{x:.2f}' for x in v)}), {n / med[k]:.2f} flights/s")
    figures = {}
    print(f"{'':46} medians' ratio | each round's pair, median")
    for label, a, b, speedup in PAIRS:
        of_medians = med[a] / med[b]
        paired = statistics.median(x / y for x, y in zip(times[a], times[b], strict=True))
        figures[label] = {"of_medians": of_medians if speedup else of_medians - 1,
                          "paired": paired if speedup else paired - 1}
        fmt = (lambda v: f"{v:.2f}x") if speedup else (lambda v: f"{v - 1:+.1%}")
        target = f">= {TARGET_RATIO}x" if speedup and "workers" in label else \
            "" if speedup else f"<= {TARGET_OVERHEAD:.0%}"
        print(f"{label:<46} {fmt(of_medians):>14} | {fmt(paired):>10}" +
              (f"   (target {target})" if target else ""))
    print("where each campaign's wall time went (medians over rounds, ms; a flight is "
          f"{med['bare'] / n * 1e3:.0f} ms bare):")
    for k in ("1 worker", "2 workers"):
        ws = record[k]
        part = {p: statistics.median(w[p] for w in ws) * 1e3
                for p in ("s", "pre", "post", "gaps", "tail", "in_task")}
        speeds = [max(_per_flight(w)) / min(_per_flight(w)) for w in ws]
        print(f"  {k}: wall {part['s']:.0f}; before the first task {part['pre']:.0f}, after "
              f"the last {part['post']:.0f}; between tasks {part['gaps']:.0f}, waiting at the "
              f"end {part['tail']:.0f}, in tasks outside flights {part['in_task']:.0f}; "
              f"flights / (workers x wall) {statistics.median(w['busy'] for w in ws):.2f}; "
              f"tasks per worker {ws[len(ws) // 2]['tasks']}; CPU beside the flying threads' "
              f"(their {statistics.median(w['cpu_flying_s'] for w in ws):.2f} s): the workers' "
              f"other threads {_share(ws, 'cpu_worker_rest_s')}, this process (scheduler, "
              f"client) {_share(ws, 'cpu_here_s')}" +
              (f"; the slower worker's seconds per flight over the faster's: median "
               f"{statistics.median(speeds):.2f} ({', '.join(f'{x:.2f}' for x in speeds)})"
               if k == "2 workers" else ""))
    even = even_rounds(record)
    if even:
        ratios = [record["1 worker"][r]["s"] / record["2 workers"][r]["s"] for r in even]
        figures["throughput at even speeds"] = statistics.median(ratios)
        print(f"throughput 2 workers / 1 worker in the {len(even)} of {args.rounds} rounds whose "
              f"three workers' flights took the same time within {EVEN - 1:.0%} (each worker's "
              f"seconds per flight, from the rows): median {statistics.median(ratios):.2f}x "
              f"({', '.join(f'{x:.2f}' for x in ratios)})")
    else:
        print(f"no round whose three workers' flights took the same time within {EVEN - 1:.0%}")
    print("not in the figures: cluster start-up " + ", ".join(
        f"{k} worker(s) {up:.2f} s" for k, (_, up, _, _) in clusters.items()) +
        "; a connection's open and close, which a campaign given an address and not a "
        "client pays once: " + ", ".join(
            f"{c * 1e3:.0f} ms" for (_, _, _, c) in clusters.values()))
    end = os.getloadavg()
    print(f"load average at the end {end[0]:.2f} {end[1]:.2f} {end[2]:.2f}")
    if args.json:
        args.json.write_text(json.dumps({
            "benchmark": "campaign", "loadavg": load, "loadavg_end": end,
            "flight_duration_s": args.duration, "flights": n, "ways": record,
            "figures": figures}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
