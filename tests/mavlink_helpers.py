"""Helpers for tests that start the bridge and the controller as real processes."""

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from patience import patience_s

from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint, free_udp_port


def wait_for_ports(ports_file: Path, bridge: subprocess.Popen, log: Path,
                   timeout_s: float = 20.0) -> dict[str, int]:
    """The ports the bridge bound, from its --ports-file (fosmc-link run no longer waits
    for them: its controller reads them itself, `offboard.bridge_port_from_file`)."""
    timeout_s = patience_s(timeout_s)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if ports_file.exists():
            return json.loads(ports_file.read_text())
        if bridge.poll() is not None:
            raise RuntimeError(f"the bridge exited with code {bridge.returncode} before it "
                               f"bound its ports: {log.read_text()[-500:]}")
        time.sleep(0.02)
    raise RuntimeError(f"the bridge did not bind its ports within {timeout_s:g} s")


def wait_until_flying(controller_csv: Path, timeout_s: float = 20.0) -> None:
    """Return once the controller's log has its first block on disk: the flight has begun
    (a test that disturbs a flight starts then, not after a guessed delay)."""
    deadline = time.monotonic() + patience_s(timeout_s)
    while not (controller_csv.exists() and controller_csv.stat().st_size) \
            and time.monotonic() < deadline:
        time.sleep(0.002)


def read_bridge_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


class Processes:
    def __init__(self, tmp: Path, sim: dict, controller: dict | None, key: bytes | None = None,
                 controller_key: bytes | None = None, peer_timeout_s: float = 3.0):
        self.tmp = tmp
        self.gcs_target = free_udp_port()
        sim = {**sim, "sim_bind": ["127.0.0.1", 0], "gcs_bind": ["127.0.0.1", 0],
               "gcs_target": ["127.0.0.1", self.gcs_target]}
        (tmp / "sim.json").write_text(json.dumps(sim))
        env = dict(os.environ)
        env.pop("FOSMC_MAVLINK_KEY", None)
        bridge_env = dict(env, **({"FOSMC_MAVLINK_KEY": key.hex()} if key else {}))
        ctl_key = key if controller_key is None else controller_key
        ctl_env = dict(env, **({"FOSMC_MAVLINK_KEY": ctl_key.hex()} if ctl_key else {}))
        self.bridge = subprocess.Popen(
            [sys.executable, "-m", "sitl.bridge", "--config", str(tmp / "sim.json"),
             "--csv", str(tmp / "bridge.csv"), "--summary", str(tmp / "bridge.json"),
             "--ports-file", str(tmp / "ports.json")],
            stderr=(tmp / "bridge.log").open("w"), env=bridge_env)
        ports = wait_for_ports(tmp / "ports.json", self.bridge, tmp / "bridge.log")
        self.sim_port, self.gcs_port = ports["sim"], ports["gcs"]
        self.controller = None
        if controller is not None:
            (tmp / "ctl.json").write_text(json.dumps(controller))
            self.controller = subprocess.Popen(
                [sys.executable, "-m", "fosmc_link.cli", "control", "--config",
                 str(tmp / "ctl.json"), "--bridge", f"127.0.0.1:{self.sim_port}",
                 "--log", str(tmp / "controller.csv"), "--peer-timeout", str(peer_timeout_s)],
                stderr=(tmp / "controller.log").open("w"), env=ctl_env)

    def close(self):
        for p in (self.controller, self.bridge):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()


class GroundStation:
    """A pymavlink ground-station client on the port the bridge sends telemetry to."""

    def __init__(self, port: int, bridge_port: int, key: bytes | None = None):
        self.ep = MavlinkEndpoint(("127.0.0.1", port), system_id=255, component_id=190,
                                  remote=("127.0.0.1", bridge_port), signing_key=key)
        self.seen: dict[str, list] = {}

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msgs, _ = self.ep.receive(0.05)
            for m in msgs:
                self.seen.setdefault(m.get_type(), []).append((time.monotonic(), m))

    def wait_for(self, kind: str, seconds: float, pred=lambda m: True):
        """The first `kind` message (that `pred` accepts) within `seconds`, scaled by
        the machine's load (patience_s)."""
        seconds = patience_s(seconds)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msgs, _ = self.ep.receive(0.05)
            for m in msgs:
                self.seen.setdefault(m.get_type(), []).append((time.monotonic(), m))
                if m.get_type() == kind and pred(m):
                    return m
        raise AssertionError(f"no {kind} within {seconds} s")

    def send(self, msg) -> None:
        self.ep.send([msg])
