"""The controller registry, and controllers and trajectories from plain dicts.

One entry of `CONTROLLERS` per controller kind; each controller lives in its own file
(fosmc/, smc.py, pid.py, pd.py). A new controller is one file plus one line here.

A controller spec is {"kind": ..., "preset": ..., "gains": {...}, "position": {...},
"model": {...}}. `controller_settings` checks one and returns its validated gains
(cheap frozen dataclasses, nothing built): that is the mission's check, in the parent.
`build_controller` builds the controller from the same settings: that is the flight.
Every bad key or value raises `SpecError` naming the key and what was expected.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from fosmc_link.control import pd, smc
from fosmc_link.control.base import Controller
from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.law import PRESETS as FOSMC_PRESETS
from fosmc_link.control.fosmc.law import FosmcGains
from fosmc_link.control.model import QuadModel
from fosmc_link.control.pid import PidController, PidGains
from fosmc_link.control.position_loop import PositionGains
from fosmc_link.control.trajectories import Trajectory, make_trajectory

FRACTIONAL_METHODS = ("soe", "full")  # fosmc_link.control.fosmc.fractional.fractional_derivative's


class SpecError(ValueError):
    pass


def replace_dataclass(obj: Any, overrides: dict[str, Any], where: str) -> Any:
    """`obj` with the fields `overrides` names replaced (lists become tuples); its own
    checks (__post_init__) run on the result."""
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


def _fosmc_gains(base: FosmcGains, overrides: dict[str, Any], where: str) -> FosmcGains:
    """Per-gain changes of a FOSMC gain set ({"lam": 3.0}, {"phi.lam": 3.0})."""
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


def _build_fosmc(model: QuadModel, gains: FosmcGains, position: PositionGains, dt_s: float,
                 name: str) -> Controller:
    return FosmcController(model, gains, dt_s, position, name=name)


def _build_pid(model: QuadModel, gains: PidGains, position: None, dt_s: float,
               name: str) -> Controller:
    return PidController(model, dt_s, gains, name=name)


@dataclass(frozen=True)
class ControllerKind:
    """What the registry knows of one controller kind."""

    #: preset name -> its gains (a frozen dataclass); the first is the default
    presets: Mapping[str, Any]
    #: (model, gains, position gains or None, dt_s, name) -> the controller
    build: Callable[[QuadModel, Any, Any, float, str], Controller]
    #: (preset gains, [controller.gains] table, where) -> the gains flown
    gains: Callable[[Any, dict[str, Any], str], Any] = replace_dataclass
    #: takes a [controller.position] table (the shared PositionLoop's gains)
    position: bool = True
    #: logs name it "kind:preset" (several presets) rather than "kind"
    preset_in_name: bool = False

    @property
    def default_preset(self) -> str:
        return next(iter(self.presets))


CONTROLLERS: dict[str, ControllerKind] = {
    "fosmc": ControllerKind({"tuned": FOSMC_PRESETS["tuned"], **FOSMC_PRESETS}, _build_fosmc,
                            _fosmc_gains, preset_in_name=True),
    "smc": ControllerKind(smc.PRESETS, smc.build_smc, _fosmc_gains, preset_in_name=True),
    "pid": ControllerKind({"default": PidGains()}, _build_pid, position=False),
    "pd": ControllerKind(pd.PRESETS, pd.build_pd),
}
CONTROLLER_KINDS = tuple(CONTROLLERS)


@dataclass(frozen=True)
class ControllerSettings:
    """A checked controller spec: its kind, preset and the gains it will fly."""

    kind: str
    preset: str
    gains: Any
    position: PositionGains | None
    model: dict[str, Any]

    @property
    def name(self) -> str:
        """The controller's name in logs and summaries ("fosmc:tuned", "smc:smc", "pid")."""
        entry = CONTROLLERS[self.kind]
        return f"{self.kind}:{self.preset}" if entry.preset_in_name else self.kind


def model_from_spec(overrides: dict[str, Any] | None) -> QuadModel:
    """The controller's belief: Table 1 unless the mission says otherwise (mismatch tests)."""
    return replace_dataclass(QuadModel.default(), overrides or {}, "controller.model")


def controller_label(spec: dict[str, Any]) -> tuple[str, str]:
    """(kind, preset) of a controller spec, the preset defaulted to the kind's first."""
    kind = spec.get("kind", "fosmc")
    entry = CONTROLLERS.get(kind)
    return kind, str(spec.get("preset", entry.default_preset if entry else ""))


def controller_settings(spec: dict[str, Any]) -> ControllerSettings:
    """Check a controller spec and resolve its gains; builds no controller and reads no
    file (the model overrides are checked where the model is built: `model_from_spec`)."""
    if not isinstance(spec, dict):
        raise SpecError("controller must be a table")
    kind, preset_name = controller_label(spec)
    entry = CONTROLLERS.get(kind)
    if entry is None:
        raise SpecError(f"controller.kind must be one of {CONTROLLER_KINDS}, got {kind!r}")
    keys = {"kind", "preset", "gains", "model"} | ({"position"} if entry.position else set())
    unknown = sorted(set(spec) - keys)
    if unknown:
        raise SpecError(f"controller: unknown key(s) {unknown}; a {kind!r} controller takes "
                        f"{sorted(keys)}")
    if preset_name not in entry.presets:
        raise SpecError(f"controller.preset must be one of {sorted(entry.presets)} for kind "
                        f"{kind!r}, got {preset_name!r}")
    gains = entry.gains(entry.presets[preset_name], spec.get("gains", {}), "controller.gains")
    position = replace_dataclass(PositionGains(), spec.get("position", {}),
                                 "controller.position") if entry.position else None
    model = spec.get("model", {})
    if not isinstance(model, dict):
        raise SpecError("controller.model must be a table of overrides")
    return ControllerSettings(kind, preset_name, gains, position, dict(model))


def build_controller(spec: dict[str, Any] | ControllerSettings, control_hz: int, *,
                     model: QuadModel | None = None) -> Controller:
    """A controller stepping at `control_hz` (Hz) from a spec or its checked settings;
    `model` is the belief already built from the settings' model overrides, if any."""
    s = spec if isinstance(spec, ControllerSettings) else controller_settings(spec)
    entry = CONTROLLERS[s.kind]
    belief = model if model is not None else model_from_spec(s.model)
    return entry.build(belief, s.gains, s.position, 1.0 / control_hz, s.name)


def build_trajectory(spec: dict[str, Any]) -> Trajectory:
    if not isinstance(spec, dict) or "kind" not in spec:
        raise SpecError("trajectory must be a table with a 'kind'")
    params = {k: v for k, v in spec.items() if k != "kind"}
    try:
        return make_trajectory(spec["kind"], **params)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"trajectory: {exc}") from None
