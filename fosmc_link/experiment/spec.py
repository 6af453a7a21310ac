"""Mission files (TOML): what to fly, on what, with which faults, and what must hold.

`load_mission` validates the whole file before any process starts; every error
names the file, the key and what was expected. README ("Mission files") is the
reference for the keys.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from fosmc_link.control.registry import (
    SpecError,
    build_controller,
    build_trajectory,
    controller_label,
)

TOP_KEYS = {"name", "description", "duration_s", "seed", "sim", "world", "vehicle", "initial",
            "controller", "trajectory", "faults", "disturbance", "expect", "compare"}
SIM_KEYS = {"physics_hz", "control_hz", "mode", "speed_factor", "command_timeout_s",
            "peer_timeout_s", "px4_sensors", "failure_injection_enabled", "link"}
WORLD_KEYS = {"home_latitude_deg", "home_longitude_deg", "home_altitude_m",
              "terrain_below_home_m"}
DISTURBANCE_KINDS = ("none", "sinusoid", "constant", "gust", "wind", "turbulence")
EXPECT_KEYS = {
    "rms_position_error_m", "max_position_error_m", "rms_attitude_error_rad",
    "max_altitude_deviation_m", "max_chattering_u1_n_s", "metrics_from_s",
    "max_position_error_after_s", "fault_estimate_rel_error", "fault_estimate_within_s",
    "recover_within_m", "recover_within_s",
}
DEFAULT_MISSION = "paper-example-2"


class MissionError(ValueError):
    """A mission file that cannot be flown: names the file, the key and what was expected."""


def _where(path: str, key: str) -> str:
    return f"{path}: key '{key}'"


def _number(v: Any, path: str, key: str, *, positive: bool = False, low: float | None = None,
            integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MissionError(f"{_where(path, key)} must be a finite number, got {v!r}")
    if integer and int(v) != v:
        raise MissionError(f"{_where(path, key)} must be an integer, got {v!r}")
    if positive and v <= 0:
        raise MissionError(f"{_where(path, key)} must be > 0, got {v!r}")
    if low is not None and v < low:
        raise MissionError(f"{_where(path, key)} must be >= {low}, got {v!r}")
    return int(v) if integer else float(v)


def _table(d: dict, key: str, path: str, allowed: set[str] | None = None) -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise MissionError(f"{_where(path, key)} must be a table, got {v!r}")
    if allowed is not None:
        unknown = sorted(set(v) - allowed)
        if unknown:
            raise MissionError(f"{_where(path, key + '.' + unknown[0])} is unknown; "
                               f"[{key}] takes {sorted(allowed)}")
    return v


@dataclass(frozen=True)
class Mission:
    name: str
    duration_s: float
    seed: int
    sim: dict[str, Any]
    world: dict[str, Any]
    vehicle: dict[str, Any]
    initial: dict[str, Any]
    controller: dict[str, Any]
    trajectory: dict[str, Any]
    faults: list[dict[str, Any]]
    disturbance: dict[str, Any]
    expect: dict[str, float]
    source: str = "<dict>"
    description: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def control_hz(self) -> int:
        return int(self.sim.get("control_hz", 250))

    @property
    def physics_hz(self) -> int:
        return int(self.sim.get("physics_hz", 1000))

    @property
    def fault_onsets_s(self) -> list[float]:
        return sorted({float(f["start_s"]) for f in self.faults})

    def label(self) -> tuple[str, str]:
        return controller_label(self.controller)

    def with_controller(self, spec: dict[str, Any]) -> Mission:
        raw = dict(self.raw)
        raw["controller"] = spec
        return mission_from_dict(raw, self.source)

    def sim_config(self, *, sim_port: int, gcs_port: int, gcs_target: int | None) -> dict:
        """The bridge's configuration (sitl.config.SimConfig.from_dict) for this mission."""
        d = dict(self.disturbance)
        kind = d.pop("kind", "none")
        wind = (0.0, 0.0, 0.0)
        turbulence: dict[str, Any] = {}
        disturbance: dict[str, Any] = {"kind": "none"}
        if kind == "wind":
            wind = tuple(d.get("wind_ned_m_s", (0.0, 0.0, 0.0)))  # type: ignore[assignment]
        elif kind == "turbulence":
            wind = tuple(d.get("wind_ned_m_s", (0.0, 0.0, 0.0)))  # type: ignore[assignment]
            turbulence = {"kind": d.get("model", "dryden"),
                          "wind_at_20ft_m_s": d.get("wind_at_20ft_m_s", 5.0),
                          "severity": d.get("severity", 3)}
        elif kind != "none":
            disturbance = {"kind": kind, **d}
        return {
            "duration_s": self.duration_s, **self.sim, "faults": self.faults,
            "disturbance": disturbance, "wind_ned_m_s": list(wind), "turbulence": turbulence,
            "seed": self.seed, "initial": self.initial,
            "home": {k2: self.world[k1] for k1, k2 in (
                ("home_latitude_deg", "latitude_deg"), ("home_longitude_deg", "longitude_deg"),
                ("home_altitude_m", "altitude_m")) if k1 in self.world},
            "terrain_below_home_m": self.world.get("terrain_below_home_m", 0.0),
            "vehicle": self.vehicle,
            "sim_bind": ["127.0.0.1", sim_port], "gcs_bind": ["127.0.0.1", gcs_port],
            "gcs_target": None if gcs_target is None else ["127.0.0.1", gcs_target],
        }

    def controller_config(self) -> dict:
        return {"controller": self.controller, "trajectory": self.trajectory,
                "control_hz": self.control_hz,
                "peer_timeout_s": float(self.sim.get("peer_timeout_s", 10.0))}


def mission_from_dict(data: dict[str, Any], path: str = "<dict>") -> Mission:
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise MissionError(f"{_where(path, unknown[0])} is unknown; a mission takes "
                           f"{sorted(TOP_KEYS)}")
    for key in ("name", "duration_s", "trajectory"):
        if key not in data:
            raise MissionError(f"{path}: missing key '{key}'")
    name = data["name"]
    if not isinstance(name, str) or not name or "/" in name:
        raise MissionError(f"{_where(path, 'name')} must be a non-empty string without '/'")
    duration = _number(data["duration_s"], path, "duration_s", positive=True)
    seed = _number(data.get("seed", 0), path, "seed", low=0, integer=True)
    sim = _table(data, "sim", path, SIM_KEYS)
    world = _table(data, "world", path, WORLD_KEYS)
    vehicle = _table(data, "vehicle", path)
    initial = _table(data, "initial", path)
    controller = _table(data, "controller", path)
    trajectory = _table(data, "trajectory", path)
    disturbance = _table(data, "disturbance", path) or {"kind": "none"}
    expect = _table(data, "expect", path, EXPECT_KEYS)
    faults = data.get("faults", [])
    if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
        raise MissionError(f"{_where(path, 'faults')} must be an array of tables ([[faults]])")
    if disturbance.get("kind", "none") not in DISTURBANCE_KINDS:
        raise MissionError(f"{_where(path, 'disturbance.kind')} must be one of "
                           f"{DISTURBANCE_KINDS}, got {disturbance.get('kind')!r}")
    for k, v in expect.items():
        _number(v, path, f"expect.{k}", low=0.0)
    mission = Mission(
        name=name, duration_s=duration, seed=int(seed), sim=dict(sim), world=dict(world),
        vehicle=dict(vehicle), initial=dict(initial), controller=dict(controller) or
        {"kind": "fosmc", "preset": "tuned"}, trajectory=dict(trajectory),
        faults=[dict(f) for f in faults], disturbance=dict(disturbance),
        expect={k: float(v) for k, v in expect.items()}, source=path,
        description=str(data.get("description", "")), raw=dict(data))
    _validate_parts(mission)
    return mission


def _validate_parts(m: Mission) -> None:
    """Build every part once (cheap, no processes) so errors surface before a flight."""
    from sitl.config import ConfigError, SimConfig

    try:
        SimConfig.from_dict(m.sim_config(sim_port=1, gcs_port=2, gcs_target=None), m.source)
    except ConfigError as exc:
        raise MissionError(str(exc)) from None
    try:
        build_controller(m.controller, m.control_hz, fit_kernels=False)
        build_trajectory(m.trajectory)
    except SpecError as exc:
        raise MissionError(f"{m.source}: {exc}") from None


def mission_notes(m: Mission) -> list[str]:
    """What a valid mission does that its author may not expect: printed before a flight,
    never refused."""
    from fosmc_link.control.trajectories import PaperHelix

    notes: list[str] = []
    ref = build_trajectory(m.trajectory)
    if isinstance(ref, PaperHelix) and m.duration_s > ref.duration_s:
        end = ref.update(m.duration_s).acceleration_m_s2
        notes.append(
            f"the paper_helix is the paper's reference for {ref.duration_s:g} s and this "
            f"mission flies {m.duration_s:g} s: past that its formula turns ever faster "
            "(theta = pi (2t - t^2/D) / D), and its horizontal acceleration reaches "
            f"{math.hypot(end[0], end[1]):.2g} m/s^2 at the end (set the helix's duration_s to "
            "the mission's for one slow half turn)")
    return notes


def load_mission(path: str | Path) -> Mission:
    """A mission file, or the name of a shipped mission (e.g. 'paper-example-2')."""
    p = Path(path)
    if not p.is_file():
        shipped = shipped_missions().get(str(path))
        if shipped is None:
            raise MissionError(f"mission file not found: {p} (shipped missions: "
                               f"{sorted(shipped_missions())})")
        p = shipped
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{p}: not valid TOML: {exc}") from None
    return mission_from_dict(data, str(p))


def prepare_mission(mission: str | Path | Mission, **changes: Any) -> Mission:
    """A mission (object, file or shipped name) with top-level changes (controller=...,
    duration_s=..., sim=...), checked again as a whole."""
    m = mission if isinstance(mission, Mission) else load_mission(mission)
    if not changes:
        return m
    return mission_from_dict({**m.raw, **changes}, m.source)


def shipped_missions() -> dict[str, Path]:
    """Missions installed with the package (the repo's missions/ folder, `fosmc_missions`)."""
    root = Path(str(resources.files("fosmc_missions")))
    return {p.stem: p for p in sorted(root.glob("*.toml"))}
