"""The mission's [loss] table: when the flight counts its vehicle as lost
(fosmc_link.protocol.loss) and what the report calls a spin. Part of the typed spec
(`fosmc_link.experiment.spec.Mission.loss`); README ("Mission files") lists the keys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from fosmc_link.experiment import spec_check as check
from fosmc_link.experiment.spec_check import MissionError
from fosmc_link.protocol import loss
from sitl.aircraft import AircraftParams

#: a yaw rate faster than PX4's default limit for a multicopter (MC_YAWRATE_MAX, 200 deg/s)
SPIN_YAW_RATE_RAD_S = 3.5
#: held this long, it is a spin, not a quick turn
SPIN_S = 1.0


@dataclass(frozen=True)
class LossSpec:
    """The rules' limits (m, m/s, deg, s; protocol/loss.py gives why each default) and the
    spin's. `enabled = false`: only the link's envelope ends a flight."""

    enabled: bool = True
    crash_descent_m_s: float = loss.CRASH_DESCENT_M_S
    crash_tilt_deg: float = loss.CRASH_TILT_DEG
    contact_margin_m: float = loss.CONTACT_MARGIN_M
    flip_s: float = loss.FLIP_S
    flyaway_error_m: float = loss.FLYAWAY_ERROR_M
    flyaway_s: float = loss.FLYAWAY_S
    spin_yaw_rate_rad_s: float = SPIN_YAW_RATE_RAD_S
    spin_s: float = SPIN_S

    def monitor_settings(self, terrain_below_home_m: float,
                         aircraft: AircraftParams) -> dict[str, Any] | None:
        """The LossMonitor's keyword arguments (controller.json's "loss"): these limits,
        the ground's height in the paper's frame and the simulated vehicle's feet; None
        when disabled."""
        if not self.enabled:
            return None
        own = {k: v for k, v in dataclasses.asdict(self).items() if k in loss.SETTINGS}
        return {**own, "ground_z_m": -float(terrain_below_home_m),
                "contact_below_cg_m": float(aircraft.contact_below_cg_m),
                "arm_m": float(aircraft.arm_m)}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def loss_spec(d: dict[str, Any], path: str) -> LossSpec:
    """[loss]: every key a LossSpec field; numbers >= 0 (> 0 for the durations and the
    spin's rate), crash_tilt_deg in (0, 90]."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"loss.{k}"
        if k == "enabled":
            out[k] = check.flag(v, path, key)
        elif k in ("flip_s", "flyaway_s", "spin_s", "spin_yaw_rate_rad_s", "crash_tilt_deg"):
            out[k] = check.number(v, path, key, positive=True)
        else:
            out[k] = check.number(v, path, key, low=0.0)
    if out.get("crash_tilt_deg", 0.0) > 90.0:
        raise MissionError(f"{path}: key 'loss.crash_tilt_deg' must be <= 90 (upside down "
                           f"on the ground is always a crash), got {out['crash_tilt_deg']!r}")
    return LossSpec(**out)
