"""fosmc_link.link helpers that are not about frames (those are in test_wire.py)."""

import sys

import numpy as np
import pytest

from fosmc_link.link import peak_rss_mib


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
def test_peak_rss_follows_this_process_memory():
    before = peak_rss_mib()
    assert before is not None and 5.0 < before < 100_000.0
    block = np.ones(64 * 1024 * 1024 // 8)  # 64 MiB, touched
    after = peak_rss_mib()
    assert after >= before and after >= 60.0
    del block
