"""A pytest plugin for scripted mission tests (registered as the `fosmc_link` plugin).

    def test_my_controller_survives_a_motor_loss(fly):
        result = fly("hover-motor-loss", controller={"kind": "fosmc", "preset": "tuned"})
        assert result.passed, result.failures
        assert result.summary["max_altitude_deviation_m"] < 0.05

`fly(mission, **changes)` loads a mission (file or shipped name), applies top-level
changes (controller=..., duration_s=..., expect=...) and dotted ones
(`changes={"faults[0].rho": 0.3}`, `Mission.with_changes`), flies it over MAVLink with
two processes (or `transport="in-process"`) into a temporary folder, and returns
the `MissionResult` (summary, time series, figures, pass/fail).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from fosmc_link.experiment.flight import MissionResult, fly_mission
from fosmc_link.experiment.spec import Mission, prepare_mission

__all__ = ["fly", "prepare_mission"]


@pytest.fixture
def fly(tmp_path: Path) -> Callable[..., MissionResult]:
    counter = iter(range(1_000_000))

    def _fly(mission: str | Path | Mission, *, transport: str = "mavlink",
             figures: bool = False, changes: dict[str, Any] | None = None,
             **top_level: Any) -> MissionResult:
        m = prepare_mission(mission, **top_level)
        if changes:
            m = m.with_changes(changes)
        out = tmp_path / f"{m.name}-{next(counter)}"
        return fly_mission(m, out, transport=transport, figures=figures)

    return _fly
