"""Build controllers and trajectories from plain dicts (mission files, CLI, configs).

Every bad key or value raises `SpecError` naming the key and what was expected.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from fosmc_link.control.base import Controller
from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.law import PRESETS, preset
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import PositionGains
from fosmc_link.control.trajectories import Trajectory, make_trajectory

CONTROLLER_KINDS = ("fosmc", "smc", "pid")
CONTROLLER_KEYS = {"kind", "preset", "gains", "position", "model"}
FRACTIONAL_METHODS = ("soe", "full")  # fosmc_link.control.fosmc.fractional.fractional_derivative's


class SpecError(ValueError):
    pass


def _replace_dataclass(obj: Any, overrides: dict[str, Any], where: str) -> Any:
    if not isinstance(overrides, dict):
        raise SpecError(f"{where} must be a table of overrides")
    names = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {unknown}; expected any of {sorted(names)}")
    try:
        return dataclasses.replace(obj, **{
            k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    except (TypeError, ValueError) as exc:
        raise SpecError(f"{where}: {exc}") from None


def model_from_spec(overrides: dict[str, Any] | None) -> QuadModel:
    """The controller's belief: Table 1 unless the mission says otherwise (mismatch tests)."""
    return _replace_dataclass(QuadModel.default(), overrides or {}, "controller.model")


def controller_label(spec: dict[str, Any]) -> tuple[str, str]:
    kind = spec.get("kind", "fosmc")
    default_preset = {"fosmc": "tuned", "smc": "smc", "pid": "default"}.get(kind, "")
    return kind, str(spec.get("preset", default_preset))


def build_controller(spec: dict[str, Any], control_hz: int, *,
                     fit_kernels: bool = True) -> Controller:
    """{"kind": "fosmc"|"smc"|"pid", "preset": ..., "gains": {...}, "position": {...},
    "model": {...}} -> a controller stepping at `control_hz`.

    `fit_kernels=False` is for checking a spec (a mission's check, before any process
    starts): the fractional operators are built with full memory instead of fitting their
    sum-of-exponentials kernels, so the check runs every test of the spec without the fit
    and its scipy import, about 0.3 s of each `fosmc-link run` (issue 7). Nothing is lost:
    the fit's tolerance and horizon are fixed, and it succeeds for every valid beta
    (tests/test_fractional.py). Such a controller is for the check only, not for flying."""
    if not isinstance(spec, dict):
        raise SpecError("controller must be a table")
    unknown = sorted(set(spec) - CONTROLLER_KEYS)
    if unknown:
        raise SpecError(f"controller: unknown key(s) {unknown}; expected any of "
                        f"{sorted(CONTROLLER_KEYS)}")
    kind, preset_name = controller_label(spec)
    if kind not in CONTROLLER_KINDS:
        raise SpecError(f"controller.kind must be one of {CONTROLLER_KINDS}, got {kind!r}")
    dt = 1.0 / control_hz
    model = model_from_spec(spec.get("model"))
    if kind == "pid":
        from fosmc_link.control.pid import PidController, PidGains

        if preset_name != "default":
            raise SpecError(f"controller.preset for pid must be 'default', got {preset_name!r}")
        gains = _replace_dataclass(PidGains(), spec.get("gains", {}), "controller.gains")
        return PidController(model, dt, gains)
    if preset_name not in PRESETS:
        raise SpecError(f"controller.preset must be one of {sorted(PRESETS)}, got "
                        f"{preset_name!r}")
    if kind == "smc" and preset_name != "smc":
        raise SpecError("controller.kind 'smc' takes preset 'smc' (eta*sign(s)); "
                        "use kind 'fosmc' for the other presets")
    try:
        gains = preset(preset_name).with_overrides(spec.get("gains", {}))
    except (TypeError, ValueError) as exc:
        raise SpecError(f"controller.gains: {exc}") from None
    if gains.fractional_method not in FRACTIONAL_METHODS:
        raise SpecError(f"controller.gains.fractional_method must be one of "
                        f"{FRACTIONAL_METHODS}, got {gains.fractional_method!r}")
    if not fit_kernels and gains.fractional_method == "soe":
        gains = dataclasses.replace(gains, fractional_method="full")
    position = _replace_dataclass(PositionGains(), spec.get("position", {}),
                                  "controller.position")
    return FosmcController(model, gains, dt, position, name=f"{kind}:{preset_name}")


def build_trajectory(spec: dict[str, Any]) -> Trajectory:
    if not isinstance(spec, dict) or "kind" not in spec:
        raise SpecError("trajectory must be a table with a 'kind'")
    params = {k: v for k, v in spec.items() if k != "kind"}
    try:
        return make_trajectory(spec["kind"], **params)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"trajectory: {exc}") from None
