"""A child process's life tied to its parent's: a run's bridge and controller die with it.

The parent (`fosmc-link run`, compare, a campaign's worker) opens a pipe, keeps its write
end and hands the read end to each child it starts (`child_pass`: the descriptor's number
in FOSMC_PARENT_FD, the descriptor in Popen's pass_fds). Each child calls `watch_parent`:
a daemon thread blocks reading that end, and when no write end is left open, which the
kernel ensures the moment the parent exits, however it died (kill -9 included), the read
returns end-of-file and the thread sends its own process SIGTERM. The child's handler then
ends the flight as any stop does: logs flushed, summary written, exit 130. A pipe rather
than Linux's PR_SET_PDEATHSIG, which fires when the parent *thread* that started the child
ends (a Dask worker's thread pool may end threads), and which other systems lack.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Mapping

ENV = "FOSMC_PARENT_FD"


class ParentPipe:
    """The parent's side: open it before starting the children, close it after."""

    def __init__(self) -> None:
        self.read_fd, self.write_fd = os.pipe()  # neither is inherited unless passed

    def child_pass(self, env: dict[str, str]) -> tuple[dict[str, str], tuple[int, ...]]:
        """The environment and pass_fds for a child that is to die with this process."""
        return {**env, ENV: str(self.read_fd)}, (self.read_fd,)

    def children_started(self) -> None:
        """The children hold the read end now; this process needs only the write end."""
        if self.read_fd >= 0:
            os.close(self.read_fd)
            self.read_fd = -1

    def close(self) -> None:
        self.children_started()
        if self.write_fd >= 0:
            os.close(self.write_fd)
            self.write_fd = -1


def watch_parent(env: Mapping[str, str] = os.environ) -> bool:
    """In a child started with ParentPipe: SIGTERM to this process once the parent is
    gone. False (and nothing watched) without FOSMC_PARENT_FD, as when started by hand."""
    text = env.get(ENV)
    if not text:
        return False
    try:
        fd = int(text)
        os.fstat(fd)
    except (ValueError, OSError):
        raise ValueError(f"{ENV}={text!r} is not an open file descriptor") from None

    def wait_for_end_of_file() -> None:
        try:
            while os.read(fd, 4096):
                pass
        except OSError:
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=wait_for_end_of_file, name="parent-watch", daemon=True).start()
    return True
