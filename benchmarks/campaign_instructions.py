"""What a campaign's machinery costs per flight, in instructions (callgrind), not seconds.

Usage: python benchmarks/campaign_instructions.py [--duration 4] [--json F]   (needs valgrind)

Wall-clock figures on this machine drift with its cores' speeds (benchmarks/core_speed.py);
an instruction count does not. The same 16 in-process flights as bench_campaign.py
(`hover-motor-loss` cut to `--duration` s, rho 0.9-0.6 x the four motors), counted two ways,
every process under `valgrind --tool=callgrind --separate-threads=yes`, its count started
after the imports and a warm flight (`callgrind_control -i on`, then `-z`, `-d`):

* bare: one plain process flies them one after another (`fly_mission(..., logs=False)`);
* campaign: `run_campaign(..., client=)` from a client process, connected once, to a
  scheduler and one worker (`dask worker --nthreads 1 --no-nanny`, with the campaign's
  quiet settings), each a process of its own.

It prints instructions per flight: the bare flights; the worker's thread that flew (the
flights, fly_plan's folder and row, the task's call); the worker's other threads (its event
loop: tasks in, rows out, heartbeats); the scheduler; the client (plans, results, journal,
Parquet merge). Each process's instructions per second while idle
are printed too: that part of a figure is periodic (heartbeats, monitors), and under
valgrind a flight takes some 60 times its wall time, so those figures are upper bounds many
times over. The last line takes off each process's idle rate times the campaign's time under
valgrind: what is left is the work done per task, flight or campaign. The flying thread's
figure has no periodic part.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_campaign import make_campaign, time_bare_plans, warm_campaign  # beside this script

VALGRIND = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--separate-threads=yes"]
IDLE_S = 10.0


def serve_bare(duration_s: float) -> None:
    """A plain process: warm one flight, READY, then per stdin line the 16 bare, DONE."""
    campaign = make_campaign(duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="campaign-instructions-"))
    time_bare_plans(campaign.plans[:1], tmp / "warm")
    print("READY", flush=True)
    for i, _ in enumerate(sys.stdin):
        time_bare_plans(campaign.plans, tmp / f"r{i}")
        print("DONE", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)


def serve_client(duration_s: float, address: str) -> None:
    """The client: connect, a warm campaign, READY, then per stdin line the campaign on
    that same connection (`run_campaign(client=)`: a connection is per script, not per
    flight), DONE."""
    from distributed import Client

    from fosmc_link.experiment.campaign import run_campaign

    campaign = make_campaign(duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="campaign-instructions-"))
    with Client(address, timeout="600s") as client:
        run_campaign(warm_campaign(1), tmp / "warm", client=client)
        print("READY", flush=True)
        for i, _ in enumerate(sys.stdin):
            r = run_campaign(campaign, tmp / f"r{i}", client=client)
            assert r.flown == len(campaign) and r.errors == 0, r
            print("DONE", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)


def quiet_env() -> dict[str, str]:
    """The campaign's QUIET_WORKERS as DASK_ environment variables, for a worker started by
    hand (the nanny's malloc setting aside: no nanny here)."""
    from fosmc_link.experiment.campaign import QUIET_WORKERS

    env = {}
    for key, value in QUIET_WORKERS.items():
        if value is None or "pre-spawn-environ" in key:
            continue
        env["DASK_" + "__".join(part.replace("-", "_").upper() for part in key.split("."))] = \
            str(value)
    return env


def _ctl(pid: int, *args: str) -> None:
    subprocess.run(["callgrind_control", *args, str(pid)], check=True, capture_output=True)


def _threads(out: Path, role: str, pid: int, dump: int) -> list[int]:
    """Each thread's instructions in dump number `dump` of that process."""
    counts = []
    for f in sorted(out.glob(f"{role}.{pid}.{dump}-*")):
        for line in f.read_text().splitlines():
            if line.startswith(("summary:", "totals:")):
                counts.append(int(line.split()[1]))
                break
    if not counts:
        raise RuntimeError(f"no callgrind dump {dump} of {role} ({pid}) in {out}")
    return counts


def _start(role: str, out: Path, args: list[str], env: dict[str, str], **kw):
    return subprocess.Popen(VALGRIND + [f"--callgrind-out-file={out}/{role}.%p", sys.executable,
                                        *args], env=env, **kw)


def _wait_ready(p: subprocess.Popen) -> None:
    assert p.stdout is not None
    line = p.stdout.readline().strip()
    if line != "READY":
        raise RuntimeError(f"a process under valgrind did not start: {line!r}")


def count_bare(duration_s: float, out: Path, env: dict[str, str]) -> int:
    p = _start("bare", out, [__file__, "--serve-bare", "--duration", str(duration_s)], env,
               stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
               text=True)
    try:
        _wait_ready(p)
        _ctl(p.pid, "-i", "on")
        assert p.stdin is not None and p.stdout is not None
        p.stdin.write("go\n")
        p.stdin.flush()
        assert p.stdout.readline().strip() == "DONE"
        _ctl(p.pid, "-d")
        return sum(_threads(out, "bare", p.pid, 1))
    finally:
        if p.stdin:
            p.stdin.close()
        p.wait(timeout=600)


def count_campaign(duration_s: float, out: Path, env: dict[str, str]) -> dict:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    env = {**env, **quiet_env()}
    log = open(out / "dask.log", "w")  # noqa: SIM115 - closed below
    procs = {"scheduler": _start("scheduler", out, [
        "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
        "--no-dashboard"], env, stdout=subprocess.DEVNULL, stderr=log)}
    try:
        procs["worker"] = _start("worker", out, [
            "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
            "--name", "0", "--death-timeout", "900", "--no-dashboard"], env,
            stdout=subprocess.DEVNULL, stderr=log)
        client = procs["client"] = _start(
            "client", out, [__file__, "--serve-client", address, "--duration", str(duration_s)],
            env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True)
        _wait_ready(client)
        for p in procs.values():
            _ctl(p.pid, "-i", "on")
        time.sleep(IDLE_S)
        for p in procs.values():
            _ctl(p.pid, "-d")  # dump 1: idle
        for p in procs.values():
            _ctl(p.pid, "-z")
        start = time.perf_counter()
        assert client.stdin is not None and client.stdout is not None
        client.stdin.write("go\n")
        client.stdin.flush()
        assert client.stdout.readline().strip() == "DONE"
        valgrind_s = time.perf_counter() - start
        for p in procs.values():
            _ctl(p.pid, "-d")  # dump 2: the campaign
        got = {"valgrind_s": valgrind_s}
        for role, p in procs.items():
            got[role] = {"idle_per_s": sum(_threads(out, role, p.pid, 1)) / IDLE_S,
                         "threads": sorted(_threads(out, role, p.pid, 2), reverse=True)}
        return got
    finally:
        client = procs.pop("client", None)
        if client is not None:  # its stdin closed, it closes its connection and its folder
            if client.stdin:
                client.stdin.close()
            try:
                client.wait(timeout=600)
            except subprocess.TimeoutExpired:
                client.kill()
                client.wait()
        for p in reversed(list(procs.values())):
            p.terminate()
            p.wait(timeout=600)
        log.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="each flight's seconds")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--serve-bare", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--serve-client", metavar="ADDRESS", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve_bare:
        serve_bare(args.duration)
        return 0
    if args.serve_client:
        serve_client(args.duration, args.serve_client)
        return 0
    if not shutil.which("valgrind") or not shutil.which("callgrind_control"):
        print("needs valgrind (callgrind and callgrind_control) on PATH", file=sys.stderr)
        return 2
    n = len(make_campaign(args.duration))
    # the same hash seed in every process: a dict's order, and so its work, is the same
    env = dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = Path(tempfile.mkdtemp(prefix="campaign-instructions-"))
    try:
        bare = count_bare(args.duration, out, env)
        camp = count_campaign(args.duration, out, env)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    worker = camp["worker"]["threads"]
    flying, rest = worker[0], sum(worker[1:])
    per = lambda x: x / n / 1e6  # noqa: E731 - millions of instructions per flight
    print(f"{n} flights of {args.duration:g} s; the campaign took {camp['valgrind_s']:.0f} s "
          "under valgrind")
    print(f"bare flights:                      {per(bare):9.2f} M instructions per flight")
    print(f"the worker's flying thread:        {per(flying):9.2f} M  ({flying / bare - 1:+.2%} "
          "over bare)")
    for label, value, role in (("the worker's other threads", rest, "worker"),
                               ("the scheduler", sum(camp["scheduler"]["threads"]), "scheduler"),
                               ("the client", sum(camp["client"]["threads"]), "client")):
        print(f"{label + ':':<34} {per(value):9.2f} M  ({value / bare:+.2%} of bare; idle, "
              f"{camp[role]['idle_per_s'] / 1e6:.2f} M per second)")
    others = {"worker": rest, "scheduler": sum(camp["scheduler"]["threads"]),
              "client": sum(camp["client"]["threads"])}
    total = flying + sum(others.values())
    # each process's idle rate over the campaign's time under valgrind: its periodic work
    # there, were it as busy as idle; what is left is work per task, per flight, per campaign
    beyond = flying + sum(max(0.0, v - camp[k]["idle_per_s"] * camp["valgrind_s"])
                          for k, v in others.items())
    print(f"all of the campaign's processes:   {per(total):9.2f} M  ({total / bare - 1:+.2%} "
          "over bare: an upper bound, periodic work counted at valgrind's pace)")
    print(f"  less each one's idle rate x time: {per(beyond):9.2f} M  ({beyond / bare - 1:+.2%} "
          "over bare: the work that is not periodic)")
    if args.json:
        args.json.write_text(json.dumps({"benchmark": "campaign_instructions", "flights": n,
                                         "flight_duration_s": args.duration, "bare": bare,
                                         "campaign": camp}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
