"""What a FOSMC gain set makes of its adaptive estimates: which f_hat and d_hat adapt, with
which gain, and where their projection clips them.

The adaptive laws (law.py, Eq. 33-36 as rates) are f_hat_i' = l_i1 (...) s and
d_hat' = l_i2 s, each projected onto |estimate| <= its `estimate_limit`. An estimate with
l = 0 never leaves zero, and one bounded at 0 is held there: both are off. The figures
(fosmc_link.experiment.plots) read this description from a flight's meta["estimates"] to
label the estimates that are off and to mark the ticks an estimate spends at its bound.

Pure: gains and the believed mass in, plain data (JSON-able) out.
"""

from __future__ import annotations

import math
from typing import Any

from fosmc_link.control.fosmc.law import CHANNELS, FosmcGains
from fosmc_link.control.model import QuadModel

#: the estimates' names, channel by channel (z, phi, theta, psi)
FAULT_NAMES = ("f_hat_1", "f_hat_2", "f_hat_3", "f_hat_4")
DIST_NAMES = ("d_hat_z", "d_hat_phi", "d_hat_theta", "d_hat_psi")


def _estimate(name: str, gain_name: str, gain: float, bound: float) -> dict[str, Any]:
    """One estimate: `bound` None for no projection (an infinite limit); `off_because`
    says why an estimate that cannot move is off ("" when it adapts)."""
    off = "gain 0" if gain == 0 else "bound 0" if bound == 0 else ""
    return {"name": name, "gain_name": gain_name, "gain": float(gain),
            "bound": None if math.isinf(bound) else float(bound),
            "enabled": not off, "off_because": off}


def describe_estimates(gains: FosmcGains, model: QuadModel) -> dict[str, Any]:
    """The estimates `gains` adapt: {"believed_mass_kg": m, "fault_hat": [4 estimates],
    "dist_hat": [4 estimates]}, each estimate {"name", "gain_name" (the paper's l_i1 or
    l_i2), "gain", "bound" (N, N*m, m/s^2 or rad/s^2; None: unbounded), "enabled",
    "off_because"}. The believed mass (kg) turns f_hat_1 (N) into an acceleration, as the
    controller's z channel does."""
    fault, dist = [], []
    for i, channel in enumerate(CHANNELS):
        g = gains.channel(channel)
        f_bound, d_bound = g.estimate_limit
        fault.append(_estimate(FAULT_NAMES[i], f"l_{i + 1}1", g.l_fault, f_bound))
        dist.append(_estimate(DIST_NAMES[i], f"l_{i + 1}2", g.l_dist, d_bound))
    return {"believed_mass_kg": float(model.mass_kg), "fault_hat": fault, "dist_hat": dist}
