"""How long a test waits for an event before it calls it a hang.

Tests bound their work by count and assert outcomes; the wall clock only guards against a
hang. Those guards are generous for a quiet machine and grow with the machine's load (the
1-minute load average over the cores, read when the wait starts), and
$FOSMC_TEST_PATIENCE multiplies them again for a machine slower than that."""

import os


def patience_s(quiet_s: float) -> float:
    """The limit for a wait that takes well under `quiet_s` (s) on a quiet machine."""
    load = os.getloadavg()[0] / (os.cpu_count() or 1)
    return quiet_s * max(1.0, load) * float(os.environ.get("FOSMC_TEST_PATIENCE", "1"))
