"""The two child processes of a flight over MAVLink (the bridge and the controller): how
they are started, stopped, and what their exits mean (`FlightError` and its reason)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from fosmc_link.protocol.ids import EXIT_INTERRUPTED, EXIT_VEHICLE_LOST
from fosmc_link.protocol.lifetime import ParentPipe


class FlightError(RuntimeError):
    """A flight that could not be completed; the message says which process and why.
    `reason` is the short cause a partial report gives (e.g. "controller killed by
    SIGKILL"); None when no child's exit was the cause."""

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason


def exit_reason(name: str, code: int) -> str:
    """How the process `name` ended with return code `code`: "controller killed by SIGKILL"
    for a signal (a negative code), "bridge exited with code 2" otherwise."""
    if code < 0:
        try:
            how = signal.Signals(-code).name
        except ValueError:
            how = f"signal {-code}"
        return f"{name} killed by {how}"
    return f"{name} exited with code {code}"


def child_failed(name: str, code: int, out_dir: Path) -> FlightError:
    """The FlightError of a child `name` that ended with `code`, with its log's last lines."""
    return FlightError(f"the {name} exited with code {code}: {tail(out_dir / (name + '.log'))}",
                       exit_reason(name, code))


def spawn(args: list[str], log: Path, parent: ParentPipe,
          signing_key: bytes | None = None) -> subprocess.Popen:
    """A child that dies with this process (protocol.lifetime), its output in `log`."""
    env, fds = parent.child_pass(dict(os.environ, PYTHONUNBUFFERED="1"))
    if signing_key is not None:  # through the environment, never the command line
        env["FOSMC_MAVLINK_KEY"] = signing_key.hex()
    fh = log.open("w")
    try:
        return subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, env=env,
                                pass_fds=fds)
    finally:
        fh.close()


def stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM to those still running; SIGKILL to any that has not ended 3 s later."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 3.0
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def tail(path: Path, lines: int = 5) -> str:
    try:
        return " | ".join(path.read_text().strip().splitlines()[-lines:])
    except OSError:
        return ""


def raise_if_failed(bridge: subprocess.Popen, ctl: subprocess.Popen, out_dir: Path) -> None:
    """A FlightError for a process that ended in error while the flight is running."""
    for p, name in ((bridge, "bridge"), (ctl, "controller")):
        code = p.poll()
        if p is bridge and code == EXIT_VEHICLE_LOST:
            continue  # told by the controller, which exits 5 in a moment
        if code not in (None, 0):
            raise child_failed(name, code, out_dir)


def check_exits(procs: list[subprocess.Popen], out_dir: Path) -> bool:
    """Whether the vehicle was lost; FlightError if a process ended otherwise than OK or
    as a lost vehicle lets it."""
    lost = procs[1].returncode == EXIT_VEHICLE_LOST
    # after a lost vehicle, how each may end: the controller with its code, the bridge
    # told to end the flight, or stopped by stop() if the parent came first
    ends_when_lost = {"bridge": (EXIT_VEHICLE_LOST, EXIT_INTERRUPTED,
                                 -signal.SIGTERM),  # stop()'s signal in the bridge's exit
                      "controller": (EXIT_VEHICLE_LOST,)}
    for name, p in zip(("bridge", "controller"), procs, strict=True):
        code = p.returncode
        if code != 0 and not (lost and code in ends_when_lost[name]):
            raise child_failed(name, code, out_dir)
    return lost
