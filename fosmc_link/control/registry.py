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

from dataclasses import dataclass
from typing import Any

from fosmc_link.control import fosmc, pd, pid, smc
from fosmc_link.control.base import (
    Controller,
    ControllerKind,
    SpecError,
    replace_dataclass,
)
from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import PositionGains
from fosmc_link.control.trajectories import Trajectory, make_trajectory

#: every controller kind: its file's ENTRY (a new controller is one file and one line here)
CONTROLLERS: dict[str, ControllerKind] = {
    "fosmc": fosmc.ENTRY,
    "smc": smc.ENTRY,
    "pid": pid.ENTRY,
    "pd": pd.ENTRY,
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

    @property
    def estimates_thrust_fault(self) -> bool:
        """Whether these gains estimate the thrust channel's fault f_1: the kind describes
        its estimates (ControllerKind.estimates) and f_hat_1 is among those that adapt."""
        describe = CONTROLLERS[self.kind].estimates
        if describe is None:
            return False
        return bool(describe(self.gains, model_from_spec(self.model))["fault_hat"][0]["enabled"])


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


def estimate_description(settings: ControllerSettings,
                         model: QuadModel | None = None) -> dict[str, Any] | None:
    """What the controller of `settings` makes of its adaptive estimates (which are on,
    their bounds; `fosmc.estimates`), without building it; None for a kind that has none."""
    describe = CONTROLLERS[settings.kind].estimates
    if describe is None:
        return None
    return describe(settings.gains, model if model is not None else
                    model_from_spec(settings.model))


def build_trajectory(spec: dict[str, Any]) -> Trajectory:
    if not isinstance(spec, dict) or "kind" not in spec:
        raise SpecError("trajectory must be a table with a 'kind'")
    params = {k: v for k, v in spec.items() if k != "kind"}
    try:
        return make_trajectory(spec["kind"], **params)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"trajectory: {exc}") from None
