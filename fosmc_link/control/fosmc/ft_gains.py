"""The gains of the fault-tolerant preset `fosmc:ft`, and its yaw-surrender switch.

`FtGains` is the paper's law (a FosmcGains, `law`) plus what the fault-tolerant layers
need: the effectiveness estimate's filter, the switch between yaw held and yaw given up,
the thrust-axis control used while yaw is given up, and the x-y integral's zone.
A mission changes them like any FOSMC gain: {"ft.attitude_gain_1_s": 10.0} for one of
these, {"phi.lam": 3.0} for the law's (docs/controller.md, "The fault-tolerant preset").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from fosmc_link.control.fosmc.law import TUNED, ChannelGains, FosmcGains


@dataclass(frozen=True, slots=True)
class FtGains:
    law: FosmcGains = TUNED
    effectiveness_filter_s: float = 0.03  # low-pass time constant of eta (s)
    estimate_moment_gate_n_m: float = 0.4  # eta held while |U_2| + |U_3| asked exceed this
    surrender_eta: float = 0.25  # give yaw up when the weakest rotor's eta is below this
    surrender_spin_rad_s: float = 6.0  # ... or when |r| exceeds this (yaw already lost)
    surrender_delay_s: float = 0.1  # either for this long
    resume_eta: float = 0.4  # hold yaw again when every eta is above this
    resume_spin_rad_s: float = 1.5  # ... and |r| is below this
    resume_delay_s: float = 1.0  # both for this long
    yaw_return_rate_rad_s: float = 0.5  # then the heading returns to the reference's at this
    attitude_gain_1_s: float = 8.0  # thrust-axis error -> body rate wanted
    rate_time_constant_s: float = 0.006  # the roll-pitch rate loop's
    opposite_share: float = 0.1  # thrust (share of a rotor's maximum) the dead rotor's
    #                               opposite keeps while yaw is given up: moments both ways
    spin_damping_1_s: float = 2.0  # yaw moment -I_z k r asked for while yaw is given up
    integral_zone_m: float = 0.3  # the x-y integral acts within this (replaces the position's)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "law":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"gain ft.{f.name} must be a finite number >= 0, got {v!r}")
        for name in ("effectiveness_filter_s", "rate_time_constant_s", "surrender_delay_s",
                     "resume_delay_s", "yaw_return_rate_rad_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"gain ft.{name} must be > 0")
        if not self.surrender_eta < self.resume_eta:
            raise ValueError("gain ft.surrender_eta must be below ft.resume_eta (hysteresis)")
        if not self.resume_spin_rad_s < self.surrender_spin_rad_s:
            raise ValueError("gain ft.resume_spin_rad_s must be below ft.surrender_spin_rad_s")

    # the law's face, so that fosmc.estimates and the mission's checks read it as FosmcGains
    def channel(self, name: str) -> ChannelGains:
        return self.law.channel(name)

    @property
    def fractional_method(self) -> str:
        return self.law.fractional_method

    def with_overrides(self, overrides: dict[str, Any]) -> FtGains:
        """{"ft.<name>": v} for these gains, anything else for the law's (FosmcGains')."""
        own = {f.name for f in fields(self)} - {"law"}
        mine, law = {}, {}
        for key, value in overrides.items():
            if key.startswith("ft."):
                name = key[3:]
                if name not in own:
                    raise ValueError(f"unknown gain {key!r}; expected ft. and one of "
                                     f"{sorted(own)}")
                mine[name] = value
            else:
                law[key] = value
        return replace(self, law=self.law.with_overrides(law) if law else self.law, **mine)


#: the shipped fault-tolerant preset: the tuned law inside
FT = FtGains()
#: ... and the same around the tuned law at integer order (beta = 0): the comparison
FT_BETA0 = FtGains(law=TUNED.with_overrides({"beta": 0.0}))


class YawSurrender:
    """The switch between yaw held (the FOSMC attitude law) and yaw given up (thrust-axis
    control): give up after `surrender_delay_s` with the weakest eta below `surrender_eta`
    or |r| above `surrender_spin_rad_s`; hold again after `resume_delay_s` with every eta
    above `resume_eta` and |r| below `resume_spin_rad_s`. Counted in control steps."""

    def __init__(self, gains: FtGains, dt_s: float) -> None:
        self._g = gains
        self._n_enter = max(1, round(gains.surrender_delay_s / dt_s))
        self._n_resume = max(1, round(gains.resume_delay_s / dt_s))
        self.reset()

    def reset(self) -> None:
        self.surrendered = False
        self.switches = 0
        self._count = 0

    def update(self, eta_min: float, r_rad_s: float) -> bool:
        """True while yaw is given up; `changed` after the call says whether this step
        switched."""
        g = self._g
        if not self.surrendered:
            bad = eta_min < g.surrender_eta or abs(r_rad_s) > g.surrender_spin_rad_s
            self._count = self._count + 1 if bad else 0
            limit = self._n_enter
        else:
            good = eta_min > g.resume_eta and abs(r_rad_s) < g.resume_spin_rad_s
            self._count = self._count + 1 if good else 0
            limit = self._n_resume
        self.changed = self._count >= limit
        if self.changed:
            self.surrendered = not self.surrendered
            self.switches += 1
            self._count = 0
        return self.surrendered
