"""A flight's own run folder: new or empty, never another run's, locked while it flies.

`fosmc-link run --out DIR` (and compare, and `fly_mission`) write a run folder. A folder
that holds anything already is refused, so no run is ever overwritten and a flight's
files never mix with another's; `--out ""` (the current directory) is refused as well
unless that directory is empty. While a flight writes, DIR/.fosmc-link.lock holds its
process id: a second flight into the same folder at the same time is refused (two
controllers would otherwise share one folder's ports file and connect to each other's
bridges). A lock left by a process that was killed names that process.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK_FILE = ".fosmc-link.lock"


class OutDirError(ValueError):
    """A run folder that this flight may not write: names the folder and why."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock(out: Path) -> Path:
    lock = out / LOCK_FILE
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        try:
            pid = int(lock.read_text().strip() or 0)
        except (OSError, ValueError):
            pid = 0
        state = "is writing it now" if pid and _pid_alive(pid) else \
            "was killed while writing it: delete the folder to use it again"
        raise OutDirError(f"{out}: another flight (pid {pid}) {state}; choose another "
                          "--out") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{os.getpid()}\n")
    return lock


@contextmanager
def claimed(out: Path) -> Iterator[Path]:
    """`out`, made if need be and locked for this flight; OutDirError if it is a file,
    cannot be made, or holds anything."""
    if out.exists() and not out.is_dir():
        raise OutDirError(f"{out}: is a file, not a folder; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutDirError(f"{out}: cannot be made: {exc.strerror}") from None
    try:
        lock = _lock(out)
    except PermissionError as exc:
        raise OutDirError(f"{out}: cannot be written: {exc.strerror}") from None
    held = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE)
    if held:
        lock.unlink()
        shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
        raise OutDirError(f"{out}: holds files already ({shown}); a run never writes over "
                          "another: choose a new or empty --out")
    try:
        yield out
    finally:
        lock.unlink(missing_ok=True)
