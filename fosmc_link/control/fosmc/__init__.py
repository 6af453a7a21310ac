"""The paper's adaptive FOSMC: the law (law.py), its fractional operator (fractional.py,
soe_fit.py, kernels.py) and the controller that flies it (controller.py).

`ENTRY` is what the controller registry (control/registry.py) knows of the kind "fosmc".
"""

from __future__ import annotations

from typing import Any

from fosmc_link.control.base import Controller, ControllerKind, SpecError
from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.ft_controller import FtController
from fosmc_link.control.fosmc.ft_gains import FT, FT_BETA0, FtGains
from fosmc_link.control.fosmc.law import PRESETS, FosmcGains
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import PositionGains

FRACTIONAL_METHODS = ("soe", "full")  # fractional.fractional_derivative's


def fosmc_gains(base: FosmcGains | FtGains, overrides: dict[str, Any],
                where: str) -> FosmcGains | FtGains:
    """Per-gain changes of a FOSMC gain set ({"lam": 3.0}, {"phi.lam": 3.0}; for the
    fault-tolerant preset also {"ft.attitude_gain_1_s": 10.0})."""
    if not isinstance(overrides, dict):
        raise SpecError(f"{where} must be a table of overrides")
    try:
        gains = base.with_overrides(overrides)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{where}: {exc}") from None
    if gains.fractional_method not in FRACTIONAL_METHODS:
        raise SpecError(f"{where}.fractional_method must be one of "
                        f"{FRACTIONAL_METHODS}, got {gains.fractional_method!r}")
    return gains


def build_fosmc(model: QuadModel, gains: FosmcGains | FtGains, position: PositionGains,
                dt_s: float, name: str) -> Controller:
    if isinstance(gains, FtGains):
        return FtController(model, gains, dt_s, position, name=name)
    return FosmcController(model, gains, dt_s, position, name=name)


ENTRY = ControllerKind({"tuned": PRESETS["tuned"], **PRESETS, "ft": FT,
                        "ft-beta0": FT_BETA0}, build_fosmc, fosmc_gains,
                       preset_in_name=True, estimates=describe_estimates)
