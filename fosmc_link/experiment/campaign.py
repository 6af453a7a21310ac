"""Fly a campaign on Dask (the Python API behind `fosmc-link campaign`).

    from fosmc_link.experiment.campaign import run_campaign
    from fosmc_link.experiment.campaign_spec import load_campaign
    result = run_campaign(load_campaign("campaigns/fault-envelope.toml"), "runs/envelope")
    result.table   # DIR/results.parquet: one row per flight, sorted by index

The engine is `distributed`: a LocalCluster by default (one worker process per core, one
thread each), or the scheduler at `scheduler` ("tcp://host:8786"), or the caller's own
`client` (left open for the next campaign); `workers=0` flies every flight here, one after
another, without Dask. A Dask task flies a few short flights
(`batches`), so that Dask's own cost per task is a small part of it. Each finished flight
is appended at once to the folder's journal, so a rerun into the same folder flies only
the missing rows.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fosmc_link.experiment.campaign_flight import fly_plan
from fosmc_link.experiment.campaign_spec import Campaign, FlightPlan
from fosmc_link.experiment.campaign_table import Journal, finished_rows, merge


@dataclass
class CampaignResult:
    table: Path
    flights: int  # rows in the table
    flown: int  # flown by this run (the rest were in the folder already)
    errors: int  # rows whose flight raised
    lost: int  # rows whose vehicle was lost
    passed: int


def local_workers(campaign: Campaign, requested: int | None) -> int:
    """A LocalCluster's worker count: one per core, and at most one MAVLink flight (two
    processes of its own) per two cores."""
    cores = os.cpu_count() or 1
    limit = max(1, cores // 2) if any(p.transport == "mavlink" for p in campaign.plans) \
        else cores
    return min(requested or limit, limit)


class _Bar:
    """Counts, errors, lost vehicles and an ETA on stderr (tqdm); silent when disabled or
    when stderr is not a terminal, as the other commands' bars are."""

    def __init__(self, total: int, name: str, enabled: bool) -> None:
        self.errors = self.lost = 0
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=name, unit="flight", file=sys.stderr,
                            dynamic_ncols=True, disable=None)

    def update(self, row: dict[str, Any]) -> None:
        self.errors += row.get("error") is not None
        self.lost += row.get("vehicle_lost_reason") is not None
        if self.bar is not None:
            self.bar.set_postfix(errors=self.errors, lost=self.lost, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _error_row(plan: FlightPlan, exc: BaseException) -> dict[str, Any]:
    """A flight whose worker failed (not the flight: fly_plan catches those)."""
    return {"index": plan.index, "flight_id": plan.flight_id, **plan.values,
            "passed": False, "error": f"{type(exc).__name__}: {exc}"}


def _fly_serial(plans: list[FlightPlan], keep: str | None,
                done: Callable[[dict[str, Any]], None]) -> None:
    for plan in plans:
        done(fly_plan(plan, keep))


#: a Dask task costs some milliseconds of its own (its scheduling, its result's trip, the
#: worker's bookkeeping): 5-15 ms on two cores, 4-11 % of a 4-s flight that flies in
#: 0.13 s. So a task flies several short in-process flights, about this long in all ...
TASK_FLYING_S = 1.0
#: ... by this estimate of an in-process flight's time per control tick (BENCHMARKS.md)
TICK_S = 1.0e-4
#: but every worker gets this many tasks at least, so that the load balances at the end
#: and the bar moves; a MAVLink flight (its own processes, seconds) is a task alone
TASKS_PER_WORKER = 4


def _flying_s(plan: FlightPlan) -> float:
    sim = plan.mission.get("sim") or {}
    return float(plan.mission["duration_s"]) * float(sim.get("control_hz") or 250) * TICK_S


def batches(plans: list[FlightPlan], workers: int) -> list[list[FlightPlan]]:
    """The flights of each Dask task, in the campaign's order."""
    local = [p for p in plans if p.transport == "in-process"]
    per_task = 1
    if local:
        mean_s = sum(_flying_s(p) for p in local) / len(local)
        per_task = max(1, min(int(TASK_FLYING_S // max(mean_s, 1e-9)),
                              math.ceil(len(local) / (TASKS_PER_WORKER * max(workers, 1)))))
    out: list[list[FlightPlan]] = []
    for plan in plans:
        if plan.transport == "in-process" and out and len(out[-1]) < per_task and \
                out[-1][-1].transport == "in-process":
            out[-1].append(plan)
        else:
            out.append([plan])
    return out


def fly_plans(plans: list[FlightPlan], keep_dir: str | None = None) -> list[dict[str, Any]]:
    """A Dask task: these flights, one after another, a row each."""
    return [fly_plan(plan, keep_dir) for plan in plans]


def _fly_dask(plans: list[FlightPlan], keep: str | None, done: Callable[[dict[str, Any]], None],
              client: Any) -> None:
    from distributed import as_completed

    workers = sum(client.nthreads().values())
    futures = {client.submit(fly_plans, batch, keep, key=f"flights-{batch[0].index:06d}-"
                             f"{len(batch)}-{batch[0].flight_id}", pure=False): batch
               for batch in batches(plans, workers)}
    for future in as_completed(futures):
        batch = futures.pop(future)
        try:
            rows = future.result()
        except Exception as exc:  # noqa: BLE001 - a lost worker is its flights' error
            rows = [_error_row(plan, exc) for plan in batch]
        future.release()
        for row in rows:
            done(row)


#: Dask's own periodic work that a flight's worker pays for under the GIL, turned down for
#: the LocalCluster a campaign starts: the statistical profiler samples every thread's stack
#: 100 times a second and the event loop's health check runs 50 times a second; with them
#: the worker's other threads took 7-10 % of its CPU beside the flight, without them 1 %.
#: And no MALLOC_TRIM_THRESHOLD_ of 64 KiB in the workers' environment (Dask sets it to
#: give memory back to the system sooner): it made flights 5-10 % slower, five times the
#: page faults. A cluster started by hand takes the same settings from the environment
#: (README).
QUIET_WORKERS = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s",
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


def local_cluster(n_workers: int, *, pin_cores: bool = False) -> Any:
    """The LocalCluster a campaign flies on: `n_workers` one-thread worker processes on
    127.0.0.1, with QUIET_WORKERS; with `pin_cores` (a campaign of in-process flights
    only), each worker on a core of its own (`pin_workers`)."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(QUIET_WORKERS):  # read as the cluster and its workers start
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1",
                               # no dashboard on a fixed port: its HTTP routes on a free one
                               dashboard_address="127.0.0.1:0",
                               worker_dashboard_address="127.0.0.1:0")
    if pin_cores:
        with Client(cluster) as client:
            pin_workers(client)
    return cluster


def pin_workers(client: Any) -> dict[str, int]:
    """Pin the worker named k (a LocalCluster's names are 0, 1, ...) to the k-th core this
    process may run on: all its threads, so the threads it starts later too. Unpinned, the
    same in-process flight flew 4-16 % slower in a worker than in a plain process (its event
    loop wakes beside the flight: most likely the flight's thread then moves to the other
    core and its cold caches), pinned 1 % (benchmarks/worker_vs_process.py). Nothing is
    pinned where the workers outnumber the cores or the OS cannot pin (no
    `os.sched_setaffinity`). Returns {address: core}."""
    if not hasattr(os, "sched_setaffinity"):
        return {}
    cores = sorted(os.sched_getaffinity(0))
    names = {address: w.get("name") for address, w in client.scheduler_info()["workers"].items()}
    if len(names) > len(cores) or not all(isinstance(n, int) and 0 <= n < len(cores)
                                          for n in names.values()):
        return {}
    for address, name in names.items():
        client.run(_pin_process, cores[name], workers=[address])
    return {address: cores[name] for address, name in names.items()}


def _pin_process(core: int) -> None:
    """In a worker: every thread of this process on `core`."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), {core})
        except ProcessLookupError:  # a thread that ended meanwhile
            pass


def _client(campaign: Campaign, scheduler: str | None, workers: int | None) -> Any:
    from distributed import Client

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    in_process = all(p.transport == "in-process" for p in campaign.plans)
    cluster = local_cluster(local_workers(campaign, workers), pin_cores=in_process)
    return Client(cluster), cluster


def run_campaign(campaign: Campaign, out_dir: Path | str, *, scheduler: str | None = None,
                 workers: int | None = None, client: Any = None, keep_logs: bool = False,
                 progress: bool = False, retry_errors: bool = False) -> CampaignResult:
    """Fly every flight not yet in `out_dir` (and, with `retry_errors`, again every one
    whose row holds an error: a worker lost, a port refused) and write
    out_dir/results.parquet. `client`, a `distributed.Client` of the caller's, flies them
    on its cluster and is left open, so that many campaigns share one connection (a
    connection costs some 25 ms to open and close: a part of a short campaign)."""
    if client is not None and (scheduler or workers is not None):
        raise ValueError("run_campaign: give a client, or a scheduler or a worker count, "
                         "not both")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    have = finished_rows(out, campaign)  # refuses another campaign's folder before flying
    if retry_errors:  # their new rows replace them (the journal's rows win)
        have = {i: row for i, row in have.items() if row.get("error") is None}
    (out / "campaign.json").write_text(json.dumps(
        {"name": campaign.name, "source": campaign.source, "flights": len(campaign),
         "transport": campaign.transport, "axes": list(campaign.axes)}, indent=2))
    todo = [p for p in campaign.plans if p.index not in have]
    keep = str(out / "runs") if keep_logs else None
    bar = _Bar(len(todo), campaign.name, progress)
    journal = Journal(out)
    flown: list[dict[str, Any]] = []

    def done(row: dict[str, Any]) -> None:
        journal.append(row)
        flown.append(row)
        bar.update(row)

    try:
        if not todo:
            pass
        elif client is not None:
            _fly_dask(todo, keep, done, client)
        elif workers == 0 and not scheduler:
            _fly_serial(todo, keep, done)
        else:
            own, cluster = _client(campaign, scheduler, workers)
            try:
                _fly_dask(todo, keep, done, own)
            finally:
                own.close()
                if cluster is not None:
                    cluster.close()
    finally:
        journal.close()
        bar.close()
    table, merged = merge(out, campaign)
    rows = list(merged.values())
    return CampaignResult(table, len(rows), len(flown),
                          sum(r.get("error") is not None for r in rows),
                          sum(r.get("vehicle_lost_reason") is not None for r in rows),
                          sum(bool(r.get("passed")) for r in rows))
