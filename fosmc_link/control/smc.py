"""Classic sliding-mode control: the FOSMC structure with eta*sign(s) switching.

The same sliding surfaces, equivalent control U_eq, position loop and mixer as FOSMC
(`fosmc_link.control.fosmc`), with the fractional and adaptive parts removed: alpha =
beta = 0, no fault or disturbance estimates, a pure sign switching term of gain eta per
channel (z, phi, theta, psi), no boundary layer. The baseline the paper compares
against (Shi et al. 2020, Figs. 4-5).

Presets:

- `smc` (the default): the classic law, U = U_eq - eta*sign(s), with no linear term
  (linear_gain = 0);
- `linear-reaching`: the same plus the tuned preset's linear reaching term -k_s*s
  (TUNED's linear_gain per channel), i.e. the reaching law s' = -eta*sign(s) - k_s*s.
"""

from __future__ import annotations

import math
from dataclasses import replace

from fosmc_link.control.base import ControllerKind
from fosmc_link.control.fosmc import build_fosmc, fosmc_gains
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.law import CHANNELS, TUNED, FosmcGains

#: the switching gains eta of z (m/s^2), phi, theta, psi (rad/s^2)
SMC_ETA = (3.0, 20.0, 20.0, 5.0)


def classic_smc(g: FosmcGains, eta: tuple[float, float, float, float], *,
                linear: bool = False) -> FosmcGains:
    """eta*sign(s): alpha = beta = 0, no adaptation, same surfaces and U_eq as `g`; with
    `linear`, also `g`'s linear reaching term -k_s*s (else linear_gain = 0)."""
    new = {}
    for name, e in zip(CHANNELS, eta, strict=True):
        ch = g.channel(name)
        new[name] = replace(ch, lam=e, alpha=0.0, beta=0.0, l_fault=0.0, l_dist=0.0,
                            linear_gain=ch.linear_gain if linear else 0.0,
                            boundary_layer=0.0, switching_limit=math.inf,
                            estimate_limit=(0.0, 0.0))
    return FosmcGains(**new)


#: `smc` first (the default): TUNED's surfaces and U_eq with SMC_ETA, no linear term
PRESETS: dict[str, FosmcGains] = {
    "smc": classic_smc(TUNED, SMC_ETA),
    "linear-reaching": classic_smc(TUNED, SMC_ETA, linear=True),
}


# estimates: its controller is a FosmcController with every estimate off; say so
ENTRY = ControllerKind(PRESETS, build_fosmc, fosmc_gains, preset_in_name=True,
                       estimates=describe_estimates)
