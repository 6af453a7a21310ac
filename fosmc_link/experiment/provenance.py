"""Where a run came from: the package, its git commit, the date, the interpreter and the
libraries (run.json, and summary.json's "provenance").

The git commit and whether the checkout had changes are read only when the package runs
from a git checkout of this project (an editable install); otherwise, or when git is
absent or fails, both are None. Nothing here fails a flight. They are read once per
process, at its first flight: a process flies the code it imported, whatever the checkout
holds later, and a campaign's worker no longer starts three git processes per flight
(about 10 ms each time, 5-8 % of a short flight).

"compiled" names the project's modules this install runs compiled (setup.py compiles the
in-process flight's loop in a plain install; an editable one runs every module as source):
the same floats either way, at another speed.
"""

from __future__ import annotations

import functools
import importlib.machinery
import platform
import subprocess
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

#: a checkout's root holds the package here
_PACKAGE_DIR = Path(__file__).resolve().parents[1]
GIT_TIMEOUT_S = 5.0


@functools.cache
def package_version(name: str = "fosmc-link") -> str:
    """An installed distribution's version (importlib.metadata), read once per process: the
    lookup scans the installed distributions, 2-3 ms a time, and a campaign's worker would
    pay it twice per flight."""
    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown (not installed)"


def _git(root: Path, *args: str) -> str | None:
    try:
        proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def git_state(package_dir: Path = _PACKAGE_DIR) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout the package runs from, or (None, None) when it
    does not run from one. Dirty: a tracked file differs from the commit (files git does
    not track, such as run folders, do not count)."""
    root = package_dir.parent
    top = _git(root, "rev-parse", "--show-toplevel")
    # a package installed inside some other repository is not run from its own checkout
    if top is None or Path(top).resolve() != root or not (root / "pyproject.toml").is_file():
        return None, None
    commit = _git(root, "rev-parse", "HEAD")
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    if commit is None:
        return None, None
    return commit, None if status is None else bool(status)


@functools.cache
def compiled_modules(package_dir: Path = _PACKAGE_DIR) -> tuple[str, ...]:
    """The modules of fosmc_link and sitl that this install runs compiled (an extension
    module beside, or instead of, the .py), by dotted name, sorted; () when all run as
    source."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    names = []
    for package in ("fosmc_link", "sitl"):
        for path in (package_dir.parent / package).rglob("*"):
            suffix = next((s for s in suffixes if path.name.endswith(s)), None)
            if suffix is not None:
                relative = path.relative_to(package_dir.parent).as_posix()
                names.append(relative.removesuffix(suffix).replace("/", "."))
    return tuple(sorted(names))


@functools.cache
def _this_process() -> tuple[str | None, bool | None]:
    """git_state() of the code this process imported: it does not change while it runs."""
    return git_state()


def provenance() -> dict[str, Any]:
    """The run's provenance, as run.json holds it."""
    import numpy as np

    commit, dirty = _this_process()
    return {
        "package": "fosmc-link", "version": package_version(), "git_commit": commit,
        "git_dirty": dirty, "date_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(), "jsbsim": package_version("jsbsim"),
        "numpy": np.__version__, "platform": platform.platform(),
        "compiled": list(compiled_modules()),
    }
