"""A flight ended by a signal says so: the bridge exits 130 with `end: interrupted` in its
summary and tells the controller, which exits 130 too; never "flight complete"."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mavlink_helpers import Processes
from patience import patience_s

pytestmark = pytest.mark.slow

HOVER = {"controller": {"kind": "fosmc", "preset": "tuned"},
         "trajectory": {"kind": "hover", "position_m": [0, 0, 20]}, "control_hz": 250}


def _rows(path) -> int:
    return max(0, path.read_text().count("\n") - 1) if path.is_file() else 0


@pytest.mark.parametrize("sim", [
    {"mode": "realtime", "initial": {"position_ned_m": [0, 0, -20]}},  # no duration: forever
    {"mode": "lockstep", "duration_s": 3600.0, "initial": {"position_ned_m": [0, 0, -20]}},
], ids=["realtime", "lockstep"])
def test_sigint_to_the_bridge_is_an_interrupted_flight_for_both_processes(tmp_path, sim):
    procs = Processes(tmp_path, sim, HOVER, peer_timeout_s=30.0)
    try:
        for _ in range(1200):  # bounded by count: until it has flown a few hundred ticks
            if _rows(tmp_path / "bridge.csv") >= 300 or procs.bridge.poll() is not None:
                break
            time.sleep(0.05)
        assert procs.bridge.poll() is None, (tmp_path / "bridge.log").read_text()
        procs.bridge.send_signal(signal.SIGINT)
        assert procs.bridge.wait(patience_s(60)) == 130
        assert procs.controller.wait(patience_s(60)) == 130
    finally:
        procs.close()
    summary = json.loads((tmp_path / "bridge.json").read_text())
    assert summary["end"] == "interrupted"
    assert any("flight interrupted" in e for e in summary["events"])
    assert not any("complete" in e for e in summary["events"])
    log = (tmp_path / "controller.log").read_text()
    assert "interrupted" in log and "flight complete" not in log


def _running(pid: int) -> bool:
    """Alive and not a zombie (an orphan's reaper may be slow to reap it)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads /proc")
def test_a_run_killed_with_sigkill_takes_both_of_its_processes_with_it(tmp_path):
    mission = tmp_path / "long.toml"
    mission.write_text('name = "long"\nduration_s = 3600.0\n[trajectory]\nkind = "hover"\n'
                       'position_m = [0.0, 0.0, 2.0]\n[initial]\n'
                       'position_ned_m = [0.0, 0.0, -2.0]\n')
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "fosmc_link.cli", "run", str(mission),
                            "--no-figures", "--quiet", "--out", str(out)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for _ in range(1200):  # bounded by count: until the flight is under way
            if _rows(out / "bridge.csv") >= 300 or run.poll() is not None:
                break
            time.sleep(0.05)
        assert run.poll() is None, run.stderr.read()
        children = [int(p) for p in
                    Path(f"/proc/{run.pid}/task/{run.pid}/children").read_text().split()]
        assert len(children) == 2  # the bridge and the controller
    finally:
        run.kill()
        run.wait()
    for _ in range(1200):
        alive = [pid for pid in children if _running(pid)]
        if not alive:
            break
        time.sleep(0.05)
    assert not alive, "orphans fly on"
    summary = json.loads((out / "bridge_summary.json").read_text())
    assert summary["end"] == "interrupted"  # stopped as a signal stops it: logs and summary
    assert _rows(out / "bridge.csv") < 3600 * 250


def test_the_controller_obeys_sigterm_while_it_waits_for_the_bridge(tmp_path):
    from fosmc_link.protocol.mavlink_udp import free_udp_port

    summary = tmp_path / "controller.json"
    ctl = subprocess.Popen([sys.executable, "-m", "fosmc_link.cli", "control", "--bridge",
                            f"127.0.0.1:{free_udp_port()}", "--peer-timeout", "60",
                            "--summary", str(summary)],
                           stderr=subprocess.PIPE, text=True)
    try:
        line = ctl.stderr.readline()  # it says it waits before it waits
        assert "waiting for the bridge" in line, line
        ctl.send_signal(signal.SIGTERM)
        # ignored, it would give up after its 60 s peer timeout with exit 3 (link lost)
        assert ctl.wait(patience_s(120)) == 130
    finally:
        if ctl.poll() is None:
            ctl.kill()
            ctl.wait()
    assert json.loads(summary.read_text())["exit"] == "interrupted while waiting for the bridge"
