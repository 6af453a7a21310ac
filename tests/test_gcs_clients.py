"""Real ground stations against a bridge process: MAVSDK (the native `mavsdk` package) reads
every stream its examples use, health all OK, integer parameters and failure injection;
MAVProxy runs the README's recipe as pasted. Each is skipped, saying why, when that client
is not installed (`pip install 'fosmc-link[gcs]'`)."""

import importlib.util
import json
import re
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mavlink_helpers import Processes

ROOT = Path(__file__).resolve().parents[1]
HOVER = {"controller": {"kind": "fosmc", "preset": "tuned"},
         "trajectory": {"kind": "hover", "position_m": [0, 0, 2]}, "control_hz": 250}
WAIT_S = 60.0  # generous: other test processes share the two cores


def _native_mavsdk() -> bool:
    """The native mavsdk (4.x, with its plugins package), not the gRPC one (mavsdk<4)."""
    return importlib.util.find_spec("mavsdk") is not None \
        and importlib.util.find_spec("mavsdk.plugins") is not None


@pytest.mark.slow
@pytest.mark.skipif(not _native_mavsdk(),
                    reason="the native mavsdk 4.x is not installed (pip install 'fosmc-link[gcs]')")
def test_mavsdk_sees_a_healthy_vehicle_and_injects_a_failure(tmp_path):
    sim = {"mode": "realtime", "duration_s": 120.0, "initial": {"position_ned_m": [0, 0, -2]}}
    procs = Processes(tmp_path, sim, HOVER, peer_timeout_s=30.0)
    try:
        run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "mavsdk_check.py"),
                              "--port", str(procs.gcs_target), "--wait", "30",
                              "--json", str(tmp_path / "mavsdk.json")],
                             capture_output=True, text=True, timeout=180)
    finally:
        procs.close()
    assert (tmp_path / "mavsdk.json").exists(), run.stderr[-2000:]
    out = json.loads((tmp_path / "mavsdk.json").read_text())
    assert all(v is not None for v in out["first_value_s"].values()), out["first_value_s"]
    assert all(out["health"].values()), out["health"]
    assert out["flight_mode"] == "OFFBOARD"
    assert all(c["ok"] for c in out["params"]), out["params"]
    assert [c["result"] for c in out["params"][:3]] == ["0", "1", "1"]  # SYS_FAILURE_EN, INT32
    assert "DOES_NOT_EXIST" in out["unknown_param"]["result"]
    assert out["inject"]["ok"], out["inject"]
    assert run.returncode == 0
    assert "INJECT_FAILURE motor 1: slow" in (tmp_path / "bridge.log").read_text()


def _readme_recipe() -> tuple[list[str], list[str], str]:
    """The README's MAVProxy command, the lines typed at its prompt, and what it prints
    before they may be typed."""
    text = (ROOT / "README.md").read_text()
    (cmd,) = re.findall(r"^mavproxy\.py --master=udpin:127\.0\.0\.1:14550 --default-modules=\S+$",
                        text, re.M)
    m = re.search(r"once it says `(Received \d+ parameters)`:\n\n```text\n(.*?)```", text, re.S)
    assert m, "the README's MAVProxy prompt lines"
    return cmd.split(), m.group(2).strip().splitlines(), m.group(1)


class Lines:
    """A process's stdout, line by line, read without blocking for longer than asked."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.text = proc, ""

    def wait_for(self, needle: str, seconds: float) -> re.Match:
        """The first match of the pattern `needle` in the output, once there."""
        for _ in range(round(seconds / 0.1)):  # bounded by count
            found = re.search(needle, self.text)
            if found:
                return found
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                chunk = self.proc.stdout.read1(65536).decode(errors="replace")
                if not chunk and self.proc.poll() is not None:
                    break
                self.text += chunk
        raise AssertionError(f"MAVProxy never said {needle!r}: {self.text[-2000:]}")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("mavproxy.py") is None,
                    reason="MAVProxy is not installed (pip install 'fosmc-link[gcs]')")
def test_the_readmes_mavproxy_recipe_works_when_pasted(tmp_path):
    cmd, typed, ready = _readme_recipe()
    sim = {"mode": "realtime", "duration_s": 120.0, "failure_injection_enabled": True}
    procs = Processes(tmp_path, sim, HOVER, peer_timeout_s=30.0)  # as --failure-injection
    cmd = [c.replace("14550", str(procs.gcs_target)) for c in cmd]
    cmd = [re.sub(r'^(--default-modules=)"(.*)"$', r"\1\2", c) for c in cmd]  # as a shell reads
    mp = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, cwd=tmp_path)
    out = Lines(mp)
    try:
        out.wait_for(re.escape(ready), WAIT_S)
        for line in typed:
            mp.stdin.write(line.split("#")[0].strip().encode() + b"\n")
            mp.stdin.flush()
        out.wait_for("INJECT_FAILURE: ACCEPTED", WAIT_S)
        shown = out.wait_for(r"SYS_FAILURE_EN +(\S+) *\r?\n", WAIT_S).group(1)
        assert shown == "1", shown  # an INT32 read back bytewise (a REAL32 shows as 1.0...)
        log = tmp_path / "bridge.log"
        for _ in range(round(WAIT_S / 0.1)):
            if "PARAM_SET FLT_M2_RHO = 0.7" in log.read_text():
                break
            time.sleep(0.1)
    finally:
        if mp.poll() is None:
            mp.stdin.write(b"exit\n")
            mp.stdin.close()
            try:
                mp.wait(10)
            except subprocess.TimeoutExpired:
                mp.kill()
        procs.close()
    text = (tmp_path / "bridge.log").read_text()
    assert "INJECT_FAILURE motor 1: slow" in text
    assert "PARAM_SET FLT_M2_RHO = 0.7" in text
