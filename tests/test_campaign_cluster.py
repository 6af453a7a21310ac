"""A campaign on a real `distributed` cluster: a scheduler and two workers as processes on
127.0.0.1, against a LocalCluster and a serial run, and a resume after a kill."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from patience import patience_s

from fosmc_link.experiment.campaign import run_campaign
from fosmc_link.experiment.campaign_flight import same_metrics
from fosmc_link.experiment.campaign_spec import load_campaign
from fosmc_link.experiment.campaign_table import JOURNAL, TABLE, read_rows

pytestmark = pytest.mark.slow

CAMPAIGN = """name = "cluster"
mission = "hover-motor-loss"
[set]
duration_s = 2.0
"faults[0].start_s" = 1.0
"expect.metrics_from_s" = 0.5
[axes]
"faults[0].rho" = [1.0, 0.5, 0.0]
"faults[0].target" = ["motor1", "motor2"]
controller = ["fosmc:tuned", "pid"]
"""


def _start(args: list[str], log: Path) -> subprocess.Popen:
    with log.open("w") as fh:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh,
                                stderr=subprocess.STDOUT, process_group=0)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=patience_s(20))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """tcp://127.0.0.1:PORT of a scheduler process with two one-thread worker processes."""
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    file = tmp / "scheduler.json"
    procs = [_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                     "--scheduler-file", str(file)], tmp / "scheduler.log")]
    try:
        for _ in range(600):  # bounded by count: up to 60 s on a busy machine
            if file.is_file() and file.stat().st_size:
                break
            assert procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            procs.append(_start(["distributed.cli.dask_worker", address, "--nthreads", "1",
                                 "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard",
                                 "--dashboard-address", "127.0.0.1:0",
                                 "--local-directory", str(tmp / f"w{i}")],
                                tmp / f"worker{i}.log"))
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=patience_s(120))
        yield address
    finally:
        _stop(procs[::-1])


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("campaign") / "cluster.toml"
    path.write_text(CAMPAIGN)
    return path


def _flown_now(stdout: str) -> int:
    line = next(ln for ln in stdout.splitlines() if "flown now" in ln)
    return int(line.split("(")[1].split()[0])


def test_a_scheduler_and_two_workers_fly_the_table_a_local_cluster_and_a_serial_run_fly(
        scheduler, campaign_file, tmp_path):
    campaign = load_campaign(campaign_file)
    remote = run_campaign(campaign, tmp_path / "remote", scheduler=scheduler)
    rows = read_rows(remote.table)
    assert (remote.flights, remote.flown, remote.errors) == (12, 12, 0)
    assert [r["index"] for r in rows] == list(range(12))
    assert [(r["faults[0].rho"], r["faults[0].target"], r["controller"]) for r in rows] == [
        (rho, m, c) for rho in (1.0, 0.5, 0.0) for m in ("motor1", "motor2")
        for c in ("fosmc:tuned", "pid")]
    assert [r["controller_kind"] for r in rows[:2]] == ["fosmc", "pid"]
    assert len({r["worker"] for r in rows}) == 2  # both workers flew
    # the axes act on the flights: a dead motor is worse than no fault, for both
    for healthy, dead in zip(rows[:4], rows[8:], strict=True):
        assert healthy["max_position_error_m"] < dead["max_position_error_m"]
    local = read_rows(run_campaign(campaign, tmp_path / "local", workers=2).table)
    serial = read_rows(run_campaign(campaign, tmp_path / "serial", workers=0).table)
    for r, lc, s in zip(rows, local, serial, strict=True):
        assert same_metrics(r, lc) and same_metrics(r, s), r["index"]
    assert {r["worker"] for r in serial} == {"local"}


def test_campaigns_on_a_client_of_the_callers_share_it_and_leave_it_open(
        scheduler, campaign_file, tmp_path):
    from distributed import Client

    campaign = load_campaign(campaign_file)
    with Client(scheduler, timeout="60s") as client:
        first = run_campaign(campaign, tmp_path / "a", client=client)
        assert client.status == "running"  # not closed by the campaign
        again = run_campaign(campaign, tmp_path / "a", client=client)  # all rows there
        other = run_campaign(campaign, tmp_path / "b", client=client)
        assert client.status == "running"
    assert (first.flown, again.flown, other.flown) == (12, 0, 12)
    rows = read_rows(first.table)
    assert len({r["worker"] for r in rows}) == 2  # the client's cluster flew them
    for a, b in zip(rows, read_rows(other.table), strict=True):
        assert same_metrics(a, b)
    with pytest.raises(ValueError, match="a client, or a scheduler"):
        run_campaign(campaign, tmp_path / "c", client=client, scheduler=scheduler)


def _journal_lines(out: Path) -> int:
    """Whole lines in a campaign folder's journal (a kill may leave a last one cut short)."""
    path = out / JOURNAL
    return path.read_text().count("\n") if path.is_file() else 0


def test_a_rerun_flies_only_the_rows_a_kill_lost(scheduler, campaign_file, tmp_path):
    campaign = load_campaign(campaign_file)
    out = tmp_path / "resumed"
    full = read_rows(run_campaign(campaign, out, scheduler=scheduler).table)
    # what a kill leaves: the journal's whole lines for some rows, the last line cut short,
    # no merged table
    (out / TABLE).unlink()
    kept = [r for r in full if r["index"] % 3 != 1]
    cut = json.dumps(full[1])[:40]  # a row being written when the kill came
    (out / JOURNAL).write_text("".join(json.dumps(r) + "\n" for r in kept) + cut)
    again = run_campaign(campaign, out, scheduler=scheduler)
    assert (again.flights, again.flown) == (12, 12 - len(kept))
    for a, b in zip(read_rows(again.table), full, strict=True):
        assert same_metrics(a, b)


def test_the_command_killed_mid_way_then_run_again_flies_the_rest(scheduler, campaign_file,
                                                                  tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "fosmc_link.cli", "campaign", str(campaign_file), "--quiet",
           "--scheduler", scheduler, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(1200):  # bounded by count: kill once the first flight is written
            if _journal_lines(out) or proc.poll() is not None:
                break
            time.sleep(0.05)
        proc.kill()
    finally:
        proc.wait()
    had = _journal_lines(out) if not (out / TABLE).exists() else 12
    assert had >= 1
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=patience_s(600))
    assert rerun.returncode == 0, rerun.stderr
    assert _flown_now(rerun.stdout) == 12 - had
    rows = read_rows(out / TABLE)
    assert [r["index"] for r in rows] == list(range(12))
    assert all(r["error"] is None for r in rows)
