"""The checks behind `fosmc_link.experiment.spec.mission_from_dict`, one per part.

Each takes the part as read (TOML or JSON), the file's path and the key path, and
returns the part's checked values; a bad one raises `MissionError` with the file, the key
path (`faults[0].rho`) and what was expected. Nothing here builds a controller, a
vehicle or a process: gains are checked as the registry's gain dataclasses, faults as
`sitl.faults.Fault`, the vehicle as `AircraftParams` overrides.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from fosmc_link.control.model import QuadModel
from fosmc_link.control.registry import (
    ControllerSettings,
    SpecError,
    build_trajectory,
    controller_settings,
    model_from_spec,
)
from fosmc_link.protocol.bounds import UPPER_BOUNDS
from sitl.aircraft import AircraftParams, load_params
from sitl.config import FAULT_KEYS, SimConfig
from sitl.disturbances import DISTURBANCE_KINDS as SITL_DISTURBANCE_KINDS
from sitl.disturbances import make_disturbance
from sitl.fault_injector import cap_refusal
from sitl.faults import Fault
from sitl.impairment import ImpairmentConfig
from sitl.turbulence import MAX_ALTITUDE_M, TURBULENCE_KINDS

#: the mission's disturbance kinds: sitl.disturbances' and the two the bridge's JSBSim
#: atmosphere makes (a steady wind, and a wind with turbulence)
DISTURBANCE_KINDS = (*SITL_DISTURBANCE_KINDS, "wind", "turbulence")
WIND_KEYS = {"wind_ned_m_s"}
#: "dryden": sitl.turbulence's, carried by the mean wind; "jsbsim-*": JSBSim's own, which
#: scale with the airspeed (nothing in hover)
TURBULENCE_MODELS = TURBULENCE_KINDS
#: the keys of a turbulence by model; wind_at_20ft_m_s defaults to the mean wind's
#: horizontal speed, altitude_m to the start's height above the terrain
TURBULENCE_KEYS = {"none": {"model", "wind_ned_m_s", "wind_at_20ft_m_s"},
                   "dryden": {"model", "wind_ned_m_s", "wind_at_20ft_m_s", "altitude_m"},
                   "jsbsim-dryden": {"model", "wind_ned_m_s", "wind_at_20ft_m_s", "severity"},
                   "jsbsim-tustin": {"model", "wind_ned_m_s", "wind_at_20ft_m_s", "severity"}}


class MissionError(ValueError):
    """A mission file that cannot be flown: names the file, the key and what was expected."""


def _key(path: str, key: str) -> str:
    return f"{path}: key '{key}'"


def read_toml(p: Path) -> dict[str, Any]:
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8 text
        raise MissionError(f"{p}: not UTF-8 text (byte {exc.start}): not a TOML file") from None
    except OSError as exc:
        raise MissionError(f"{p}: cannot be read: {exc.strerror}") from None


def number(v: Any, path: str, key: str, *, positive: bool = False, low: float | None = None,
           integer: bool = False, high: float | None = None) -> Any:
    """A finite real (not a bool, not a string): int if `integer`, else float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MissionError(f"{_key(path, key)} must be a finite number, got {v!r}")
    if integer and int(v) != v:
        raise MissionError(f"{_key(path, key)} must be an integer, got {v!r}")
    if positive and v <= 0:
        raise MissionError(f"{_key(path, key)} must be > 0, got {v!r}")
    if low is not None and v < low:
        raise MissionError(f"{_key(path, key)} must be >= {low}, got {v!r}")
    if high is not None and v > high:
        raise MissionError(f"{_key(path, key)} must be <= {high:g}, got {v!r}")
    return int(v) if integer else float(v)


def _all_numbers(v: Any) -> bool:
    if isinstance(v, (list, tuple)):
        return all(_all_numbers(x) for x in v)
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def vector(v: Any, path: str, key: str, n: int) -> tuple[float, ...]:
    """A list of `n` finite numbers (the rule of every vector field: no strings)."""
    if not (isinstance(v, (list, tuple)) and len(v) == n and _all_numbers(v)):
        raise MissionError(f"{_key(path, key)} must be a list of {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def numbers_in(table: dict[str, Any], path: str, prefix: str) -> None:
    """Every list in an open table (parameters of a kind) holds finite numbers only."""
    for k, v in table.items():
        if isinstance(v, dict):
            numbers_in(v, path, f"{prefix}.{k}")
        elif isinstance(v, (list, tuple)) and not _all_numbers(v):
            raise MissionError(f"{_key(path, f'{prefix}.{k}')} must be a list of finite "
                               f"numbers, got {v!r}")


def flag(v: Any, path: str, key: str) -> bool:
    if not isinstance(v, bool):
        raise MissionError(f"{_key(path, key)} must be true or false, got {v!r}")
    return v


def table(d: dict[str, Any], key: str, path: str, allowed: set[str] | None = None,
          *, name: str | None = None) -> dict[str, Any]:
    """d[key] (default {}) as a table whose keys are in `allowed` (any, if None)."""
    where = name or key
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise MissionError(f"{_key(path, where)} must be a table, got {v!r}")
    if allowed is not None:
        unknown = sorted(set(v) - allowed)
        if unknown:
            raise MissionError(f"{_key(path, where + '.' + unknown[0])} is unknown; "
                               f"[{where}] takes {sorted(allowed)}")
    return v


def names(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


# -- the parts ------------------------------------------------------------------------
def sim(d: dict[str, Any], path: str) -> dict[str, Any]:
    """[sim]: rates (Hz), clock mode, timeouts (s), flags, link impairments."""
    out: dict[str, Any] = {}
    for k in ("physics_hz", "control_hz"):
        if k in d:
            out[k] = number(d[k], path, f"sim.{k}", positive=True, integer=True,
                            high=UPPER_BOUNDS[k])
    physics = out.get("physics_hz", SimConfig.physics_hz)
    control = out.get("control_hz", SimConfig.control_hz)
    if physics % control:
        raise MissionError(f"{_key(path, 'sim.physics_hz')} ({physics}) must be a multiple "
                           f"of control_hz ({control})")
    if "mode" in d:
        if d["mode"] not in SimConfig.MODES:
            raise MissionError(f"{_key(path, 'sim.mode')} must be one of {SimConfig.MODES}, "
                               f"got {d['mode']!r}")
        out["mode"] = d["mode"]
    for k in ("speed_factor", "command_timeout_s", "peer_timeout_s"):
        if k in d:
            out[k] = number(d[k], path, f"sim.{k}", positive=True, high=UPPER_BOUNDS[k])
    for k in ("px4_sensors", "failure_injection_enabled"):
        if k in d:
            out[k] = flag(d[k], path, f"sim.{k}")
    link = table(d, "link", path, name="sim.link")
    try:
        out["link"] = ImpairmentConfig.from_dict(link, _key(path, "sim.link"))
    except ValueError as exc:
        raise MissionError(str(exc)) from None
    return out


def world(d: dict[str, Any], path: str) -> dict[str, Any]:
    """[world]: the home position (degrees, m AMSL) and the terrain below it (m)."""
    out = {k: number(v, path, f"world.{k}") for k, v in d.items()}
    if "terrain_below_home_m" in out:
        number(out["terrain_below_home_m"], path, "world.terrain_below_home_m", low=0.0)
    lat, lon = out.get("home_latitude_deg", 0.0), out.get("home_longitude_deg", 0.0)
    if not -90 < lat < 90 or not -180 <= lon <= 180:
        raise MissionError(f"{_key(path, 'world')}: home_latitude_deg must be in (-90, 90), "
                           "home_longitude_deg in [-180, 180]")
    return out


def initial(d: dict[str, Any], path: str) -> dict[str, Any]:
    """[initial]: position, velocity (NED), Euler angles and body rates (FRD), on_ground."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if k == "on_ground":
            out[k] = None if v is None else flag(v, path, "initial.on_ground")
        elif not (k == "position_ned_m" and v is None):
            out[k] = vector(v, path, f"initial.{k}", 3)
    return out


def ground_clearance(path: str, aircraft: AircraftParams, terrain_m: float,
                     position: tuple[float, ...] | None, on_ground: bool | None) -> float:
    """The feet's height above the terrain at the start (m); refuses a start below it
    unless the vehicle rests on the ground (said, or nothing said at the origin)."""
    z = 0.0 if position is None else position[2]
    clearance = terrain_m - z - aircraft.contact_below_cg_m
    if clearance < 0 and not on_ground and not (position is None and on_ground is None):
        raise MissionError(
            f"{_key(path, 'initial')}: the vehicle's feet would start {-clearance:.3f} m below "
            f"the ground (position_ned_m[2] = {z:g}, terrain {terrain_m:g} m below home): "
            "raise it or set on_ground = true")
    return clearance


def vehicle(d: dict[str, Any], path: str) -> tuple[dict[str, Any], AircraftParams]:
    """[vehicle]: overrides of the simulated vehicle (the truth), and the result."""
    numbers_in(d, path, "vehicle")
    try:
        return dict(d), load_params().with_overrides(d)
    except ValueError as exc:
        raise MissionError(f"{_key(path, 'vehicle')}: {exc}") from None


def faults(v: Any, path: str) -> tuple[Fault, ...]:
    """[[faults]]: each a `sitl.faults.Fault`."""
    if not isinstance(v, (list, tuple)) or not all(isinstance(f, dict) for f in v):
        raise MissionError(f"{_key(path, 'faults')} must be an array of tables ([[faults]])")
    refusal = cap_refusal(0, len(v))  # the bridge holds them all from the start
    if refusal is not None:
        raise MissionError(f"{_key(path, 'faults')} holds {len(v)} faults; {refusal}")
    out = []
    for i, f in enumerate(v):
        where = f"faults[{i}]"
        unknown = sorted(set(f) - FAULT_KEYS)
        if unknown:
            raise MissionError(f"{_key(path, f'{where}.{unknown[0]}')} is unknown; a fault "
                               f"takes {sorted(FAULT_KEYS)}")
        for k in ("target", "kind", "start_s"):
            if k not in f:
                raise MissionError(f"{path}: missing key '{where}.{k}'")
        try:
            out.append(Fault(**f))
        except (TypeError, ValueError) as exc:
            m = re.match(r"Fault\.(\w+) (.*)", str(exc), re.DOTALL)
            msg = f"{_key(path, f'{where}.{m[1]}')} {m[2]}" if m else \
                f"{_key(path, where)}: {exc}"
            raise MissionError(msg) from None
    return tuple(out)


def _turbulence(params: dict[str, Any], path: str, height_m: float) -> dict[str, Any]:
    """[disturbance] of kind "turbulence": its model's keys, defaults filled."""
    model = params.setdefault("model", "dryden")
    if model not in TURBULENCE_MODELS:
        raise MissionError(f"{_key(path, 'disturbance.model')} must be one of "
                           f"{TURBULENCE_MODELS}, got {model!r}")
    allowed = TURBULENCE_KEYS[model]
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise MissionError(f"{_key(path, 'disturbance.' + unknown[0])} is unknown; a "
                           f"{model!r} turbulence takes {sorted(allowed)}")
    wind = vector(params.get("wind_ned_m_s", (0.0,) * 3), path, "disturbance.wind_ned_m_s", 3)
    out: dict[str, Any] = {"model": model, "wind_ned_m_s": wind}
    out["wind_at_20ft_m_s"] = number(params.get("wind_at_20ft_m_s", math.hypot(*wind[:2])),
                                     path, "disturbance.wind_at_20ft_m_s", low=0.0)
    if "severity" in allowed:
        out["severity"] = number(params.get("severity", 3), path, "disturbance.severity",
                                 low=0, integer=True)
        if out["severity"] > 7:
            raise MissionError(f"{_key(path, 'disturbance.severity')} must be <= 7")
    if "altitude_m" in allowed:
        out["altitude_m"] = number(params.get("altitude_m", max(height_m, 0.0)), path,
                                   "disturbance.altitude_m", low=0.0)
        if out["altitude_m"] > MAX_ALTITUDE_M:
            raise MissionError(
                f"{_key(path, 'disturbance.altitude_m')} must be <= {MAX_ALTITUDE_M:g} m "
                f"(MIL-F-8785C's low-altitude model holds to 1000 ft), got "
                f"{out['altitude_m']:g}" + ("" if "altitude_m" in params else
                                            ": the start's height; set altitude_m"))
    return out


def disturbance(d: dict[str, Any], path: str, aircraft: AircraftParams,
                height_m: float = 0.0) -> tuple[str, dict[str, Any]]:
    """[disturbance]: its kind and parameters, defaults filled for wind and turbulence
    (`height_m`: the start's height above the terrain, a turbulence's default altitude)."""
    params = {k: v for k, v in d.items() if k != "kind"}
    kind = d.get("kind", "none")
    if kind not in DISTURBANCE_KINDS:
        raise MissionError(f"{_key(path, 'disturbance.kind')} must be one of "
                           f"{DISTURBANCE_KINDS}, got {kind!r}")
    numbers_in(params, path, "disturbance")
    if kind == "turbulence":
        return kind, _turbulence(params, path, height_m)
    if kind == "wind":
        unknown = sorted(set(params) - WIND_KEYS)
        if unknown:
            raise MissionError(f"{_key(path, 'disturbance.' + unknown[0])} is unknown; a "
                               f"wind takes {sorted(WIND_KEYS)}")
        return kind, {"wind_ned_m_s": vector(params.get("wind_ned_m_s", (0.0,) * 3), path,
                                             "disturbance.wind_ned_m_s", 3)}
    try:  # the disturbance's own checks, on the truth's parameters
        make_disturbance(kind, aircraft, **params)
    except (TypeError, ValueError) as exc:
        raise MissionError(f"{_key(path, 'disturbance')}: {exc}") from None
    return kind, params


def controller(d: dict[str, Any], path: str) -> tuple[ControllerSettings, QuadModel]:
    """[controller]: the registry's checked settings and the controller's belief."""
    for k in ("gains", "position", "model"):
        if isinstance(d.get(k), dict):
            numbers_in(d[k], path, f"controller.{k}")
    try:
        settings = controller_settings(d)
        return settings, model_from_spec(settings.model)
    except SpecError as exc:
        raise MissionError(f"{path}: {exc}") from None


def trajectory(d: dict[str, Any], path: str) -> tuple[str, dict[str, Any]]:
    """[trajectory]: its kind and parameters as given, checked by building it (cheap)."""
    numbers_in({k: v for k, v in d.items() if k != "kind"}, path, "trajectory")
    try:
        build_trajectory(d)
    except SpecError as exc:
        raise MissionError(f"{path}: {exc}") from None
    return d["kind"], {k: v for k, v in d.items() if k != "kind"}


def expect(d: dict[str, Any], path: str) -> dict[str, float]:
    return {k: number(v, path, f"expect.{k}", low=0.0) for k, v in d.items()}


# -- plain data and dotted changes ----------------------------------------------------
def plain(v: Any) -> Any:
    """A deep copy as JSON's types: tuples become lists, dicts are copied."""
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v


_SEGMENT = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")


def set_path(data: dict[str, Any], path: str, value: Any, source: str) -> None:
    """data[path] = value for a dotted path with list indices ("faults[0].rho"). A name
    not in its table takes the rest of the path as one key, so the check of the mission
    names it if it is wrong, and a gain key such as "phi.lam" stays whole."""
    node: Any = data
    parts = path.split(".")
    for i, part in enumerate(parts):
        m = _SEGMENT.fullmatch(part)
        if m is None or not isinstance(node, dict):
            raise MissionError(f"{source}: change '{path}': no such key path")
        name, indices = m[1], [int(x) for x in re.findall(r"\d+", m[2])]
        if name not in node:
            if indices:
                raise MissionError(f"{source}: change '{path}': the mission has no "
                                   f"'{name}' to index")
            node[".".join(parts[i:])] = plain(value)
            return
        if not indices and i == len(parts) - 1:
            node[name] = plain(value)
            return
        holder, key = node, name
        for j, idx in enumerate(indices):
            seq = holder[key]
            if not isinstance(seq, list) or not 0 <= idx < len(seq):
                have = len(seq) if isinstance(seq, list) else 0
                raise MissionError(f"{source}: change '{path}': '{name}' has {have} "
                                   f"entr{'y' if have == 1 else 'ies'}, no [{idx}]")
            if i == len(parts) - 1 and j == len(indices) - 1:
                seq[idx] = plain(value)
                return
            holder, key = seq, idx
        node = holder[key]
