"""Flight controllers on one interface: state and reference in, motor commands out.

All pure: the caller owns the clock, the transport and the log.

The record `ControlOutput` and its flat form `output_values` are two views of one step:
a controller with a float path (FosmcController.command_values, last_output_values) builds
the record from its floats (`output_from_values`), never by a second computation.

Bad input: a state with a NaN or an infinity raises `NonFiniteStateError` before
any internal state changes, so the caller decides (the offboard process holds
the last command and counts it; the in-process runner stops the flight).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from fosmc_link.control.frames import VehicleState, all_finite, read_only_vector
from fosmc_link.control.trajectories import FlatOutput


class NonFiniteStateError(ValueError):
    """The controller was given a state or reference containing NaN or inf."""


class ControlOutput(NamedTuple):
    """One control step. U in the paper frame: U_1 (N), U_2..U_4 (N*m). Arrays may be
    read-only. A NamedTuple: immutable, and a third of a frozen dataclass's construction
    cost (one per control tick)."""

    t_s: float
    motor_cmd: np.ndarray  # u_1..u_4 in [0, 1]
    u_demand: np.ndarray  # what the law asked for
    u_achieved: np.ndarray  # what the mixer could give
    saturated: bool
    s: np.ndarray  # sliding variables z, phi, theta, psi (zeros for PID)
    fault_hat: np.ndarray
    dist_hat: np.ndarray
    attitude_ref_rad: np.ndarray  # phi_r, theta_r, psi_r given to the inner loop
    tilt_limited: bool


def output_values(out: ControlOutput) -> tuple:
    """`out` as one flat tuple in field order, each array spread into its floats: t_s,
    motor_cmd (4), u_demand (4), u_achieved (4), saturated, s (4), fault_hat (4), dist_hat
    (4), attitude_ref_rad (3), tilt_limited (30 values; OUTPUT_VALUES names the places)."""
    return (float(out.t_s), *out.motor_cmd.tolist(), *out.u_demand.tolist(),
            *out.u_achieved.tolist(), bool(out.saturated), *out.s.tolist(),
            *out.fault_hat.tolist(), *out.dist_hat.tolist(), *out.attitude_ref_rad.tolist(),
            bool(out.tilt_limited))


#: where each ControlOutput field sits in `output_values`
OUTPUT_VALUES = {"t_s": 0, "motor_cmd": slice(1, 5), "u_demand": slice(5, 9),
                 "u_achieved": slice(9, 13), "saturated": 13, "s": slice(14, 18),
                 "fault_hat": slice(18, 22), "dist_hat": slice(22, 26),
                 "attitude_ref_rad": slice(26, 29), "tilt_limited": 29}


def output_from_values(v: tuple) -> ControlOutput:
    """The ControlOutput of `output_values`' 30 values (its inverse, OUTPUT_VALUES' layout):
    the seven arrays are read-only views of one bytes-backed buffer, a third of the cost
    of seven arrays)."""
    a = read_only_vector(*v[1:13], *v[14:29])  # all but the two flags, in order
    return ControlOutput(
        t_s=v[0], motor_cmd=a[0:4], u_demand=a[4:8], u_achieved=a[8:12],
        saturated=v[13], s=a[12:16], fault_hat=a[16:20], dist_hat=a[20:24],
        attitude_ref_rad=a[24:27], tilt_limited=v[29],
    )


class Controller(Protocol):
    """What the runner and the offboard process drive. A controller may also offer
    `command_values(values, ref)` (the motor commands as 4 floats, after the same step
    `update` takes, on the state's 16 floats of `frames.state_values`) and
    `last_output_values()` (that step's ControlOutput as `output_values` gives it): the
    offboard process then sends the motors first and logs from floats, never building
    the records (FosmcController does). A controller with adaptive estimates may offer
    `estimate_description()`: which are on and their bounds (`ControllerKind.estimates`)."""

    name: str
    dt_s: float

    def reset(self) -> None: ...

    def update(self, state: VehicleState, ref: FlatOutput) -> ControlOutput: ...


def check_finite(state: VehicleState, ref: FlatOutput) -> None:
    """NonFiniteStateError unless `state` and `ref` are finite."""
    require_finite(state.t_s, state.is_finite(), ref.position_m.tolist(), float(ref.yaw_rad))


def require_finite(t_s: float, state_finite: bool, ref_position_m: list[float],
                   ref_yaw_rad: float) -> None:
    """`check_finite` for a caller that has tested the state and listed the reference."""
    if not state_finite:
        raise NonFiniteStateError(f"non-finite vehicle state at t = {t_s}")
    if not all_finite(ref_yaw_rad, *ref_position_m):
        raise NonFiniteStateError(f"non-finite reference at t = {t_s}")


def require_finite_nonnegative(record: Any, label: str,
                               names: Iterable[str] | None = None) -> None:
    """ValueError naming the first of `names` (default: every field of the dataclass
    `record`) that is not a finite number >= 0; booleans are refused."""
    for name in names if names is not None else (f.name for f in dataclasses.fields(record)):
        v = getattr(record, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0:
            raise ValueError(f"{label} {name} must be a finite number >= 0, got {v!r}")


# -- what the registry (control/registry.py) knows of a controller kind -------------------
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


@dataclass(frozen=True)
class ControllerKind:
    """What the registry knows of one controller kind."""

    #: preset name -> its gains (a frozen dataclass); the first is the default
    presets: Mapping[str, Any]
    #: (model, gains, position gains or None, dt_s, name) -> the controller
    build: Callable[..., Controller]
    #: (preset gains, [controller.gains] table, where) -> the gains flown
    gains: Callable[[Any, dict[str, Any], str], Any] = replace_dataclass
    #: takes a [controller.position] table (the shared PositionLoop's gains)
    position: bool = True
    #: logs name it "kind:preset" (several presets) rather than "kind"
    preset_in_name: bool = False
    #: (gains, model) -> what its adaptive estimates are (fosmc.estimates): which adapt, and
    #: their bounds; None: it has none. The figures mark them from it, and a fault-estimate
    #: expectation does not apply to a controller whose f_hat_1 is off (experiment/evaluate.py)
    estimates: Callable[[Any, Any], dict[str, Any]] | None = None

    @property
    def default_preset(self) -> str:
        return next(iter(self.presets))
