"""Mission files (TOML): what to fly, on what, with which faults, and what must hold.

A mission is a typed spec (`Mission`, frozen dataclasses), checked once, in the parent,
by `mission_from_dict`; every error names the file, the key path (`faults[0].rho`) and
what was expected. The two processes get the checked spec as JSON (sim.json for the
bridge, controller.json for the controller) and build from it without checking again.
`Mission.with_changes({"faults[0].rho": 0.3})` is a campaign's way to vary one.
README ("Mission files") is the reference for the keys.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from fosmc_link.control.model import QuadModel
from fosmc_link.control.registry import ControllerSettings
from fosmc_link.experiment import spec_check as check
from fosmc_link.experiment.spec_check import MissionError, read_toml
from fosmc_link.experiment.spec_log import LogSpec, log_spec
from fosmc_link.experiment.spec_loss import LossSpec, loss_spec
from sitl.aircraft import AircraftParams
from sitl.faults import Fault
from sitl.impairment import ImpairmentConfig
from sitl.plant import HomePosition

__all__ = ["DEFAULT_MISSION", "Mission", "MissionError", "load_mission", "mission_from_dict",
           "mission_notes", "prepare_mission", "shipped_missions"]

DEFAULT_MISSION = "paper-example-2"
_HOME = HomePosition()


@dataclass(frozen=True)
class SimSpec:
    """How the bridge runs: rates (Hz), clock mode, timeouts (s), link impairments."""

    physics_hz: int = 1000
    control_hz: int = 250
    mode: str = "lockstep"
    speed_factor: float = 1.0
    command_timeout_s: float = 0.5
    peer_timeout_s: float = 10.0
    px4_sensors: bool = True
    failure_injection_enabled: bool = False
    link: ImpairmentConfig = ImpairmentConfig()


@dataclass(frozen=True)
class WorldSpec:
    """The NED origin (WGS84 degrees, metres AMSL) and the terrain below it (m)."""

    home_latitude_deg: float = _HOME.latitude_deg
    home_longitude_deg: float = _HOME.longitude_deg
    home_altitude_m: float = _HOME.altitude_m
    terrain_below_home_m: float = 0.0


@dataclass(frozen=True)
class InitialSpec:
    """The start (NED/FRD). position None: the origin, resting on the ground if the ground
    is there; on_ground None: resting there only then."""

    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_frd_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body_rate_frd_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    on_ground: bool | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller flies (control.registry), its preset and its overrides."""

    kind: str = "fosmc"
    preset: str = "tuned"
    gains: dict[str, Any] = field(default_factory=dict)
    position: dict[str, Any] | None = field(default_factory=dict)  # None: the kind takes none
    model: dict[str, Any] = field(default_factory=dict)  # the controller's belief (QuadModel)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "preset": self.preset, "gains": self.gains}
        if self.position is not None:
            d["position"] = self.position
        d["model"] = self.model
        return check.plain(d)


@dataclass(frozen=True)
class TrajectorySpec:
    """The reference (control.trajectories): its kind and its parameters as given."""

    kind: str
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return check.plain({"kind": self.kind, **self.params})


@dataclass(frozen=True)
class DisturbanceSpec:
    """sitl.disturbances' kinds (sinusoid, constant, gust), or a steady wind (NED, m/s),
    or a wind with turbulence (sitl.turbulence's Dryden, or JSBSim's own); `params` as the
    kind takes them, defaults filled."""

    kind: str = "none"
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return check.plain({"kind": self.kind, **self.params})


@dataclass(frozen=True)
class ExpectSpec:
    """What must hold (experiment.evaluate); None: not asked. Metres, radians, seconds."""

    rms_position_error_m: float | None = None
    max_position_error_m: float | None = None
    rms_attitude_error_rad: float | None = None
    max_altitude_deviation_m: float | None = None
    max_chattering_u1_n_s: float | None = None
    metrics_from_s: float | None = None
    max_position_error_after_s: float | None = None
    fault_estimate_rel_error: float | None = None
    fault_estimate_within_s: float | None = None
    recover_within_m: float | None = None
    recover_within_s: float | None = None

    def to_dict(self) -> dict[str, float]:
        """The limits given, by key (summary.json's "expect")."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class Mission:
    """A checked mission. Build one with `mission_from_dict` or `load_mission`."""

    name: str
    duration_s: float
    trajectory: TrajectorySpec
    seed: int = 0
    description: str = ""
    sim: SimSpec = SimSpec()
    world: WorldSpec = WorldSpec()
    vehicle: dict[str, Any] = field(default_factory=dict)  # AircraftParams overrides (truth)
    initial: InitialSpec = InitialSpec()
    controller: ControllerSpec = ControllerSpec()
    faults: tuple[Fault, ...] = ()
    disturbance: DisturbanceSpec = DisturbanceSpec()
    expect: ExpectSpec = ExpectSpec()
    loss: LossSpec = LossSpec()
    log: LogSpec = LogSpec()  # which ticks the logs keep (spec_log)
    compare: tuple[str, ...] = ()  # `fosmc-link compare`'s default controllers
    source: str = field(default="<dict>", compare=False)
    #: what the check resolved, for the parent's own use (not part of the spec)
    aircraft: AircraftParams | None = field(default=None, compare=False, repr=False)
    belief: QuadModel | None = field(default=None, compare=False, repr=False)
    settings: ControllerSettings | None = field(default=None, compare=False, repr=False)

    @property
    def control_hz(self) -> int:
        return self.sim.control_hz

    @property
    def physics_hz(self) -> int:
        return self.sim.physics_hz

    @property
    def fault_onsets_s(self) -> list[float]:
        return sorted({float(f.start_s) for f in self.faults})

    def truth(self) -> AircraftParams:
        """The simulated vehicle: Table 1 with [vehicle]'s overrides (resolved by the check)."""
        return self.aircraft if self.aircraft is not None else \
            check.load_params().with_overrides(self.vehicle)

    def believed(self) -> QuadModel:
        """The controller's belief: Table 1 with [controller.model]'s overrides."""
        return self.belief if self.belief is not None else \
            check.model_from_spec(self.controller.model)

    def label(self) -> tuple[str, str]:
        """(kind, preset) of the controller, as summary.json names it."""
        return self.controller.kind, self.controller.preset

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec (defaults filled) as plain JSON-able data;
        `mission_from_dict(m.to_dict())` gives `m` back."""
        return {
            "name": self.name, "description": self.description,
            "duration_s": self.duration_s, "seed": self.seed,
            "sim": check.plain(dataclasses.asdict(self.sim)),
            "world": dataclasses.asdict(self.world), "vehicle": check.plain(self.vehicle),
            "initial": check.plain(dataclasses.asdict(self.initial)),
            "controller": self.controller.to_dict(), "trajectory": self.trajectory.to_dict(),
            "faults": [dataclasses.asdict(f) for f in self.faults],
            "disturbance": self.disturbance.to_dict(), "expect": self.expect.to_dict(),
            "loss": self.loss.to_dict(), "log": self.log.to_dict(), "compare": list(self.compare),
        }

    def with_changes(self, changes: dict[str, Any]) -> Mission:
        """A new checked mission with values replaced by dotted path: {"faults[0].rho": 0.3,
        "vehicle.mass_kg": 0.6, "controller": {...}}. A path into nothing raises
        MissionError naming it; a bad value raises it as a bad file would."""
        data = self.to_dict()
        for path, value in changes.items():
            check.set_path(data, path, value, self.source)
        return mission_from_dict(data, self.source)

    def with_controller(self, spec: dict[str, Any]) -> Mission:
        return self.with_changes({"controller": spec})

    def resolved_initial(self) -> dict[str, Any]:
        """`initial` with nothing left to decide: the origin and whether the vehicle rests
        on the ground (it does when it says so, or when nothing is said and the origin is
        below the ground), as sitl.plant.InitialState takes it."""
        ini = dataclasses.asdict(self.initial)
        on_ground = ini["on_ground"]
        if ini["position_ned_m"] is None:
            ini["position_ned_m"] = (0.0, 0.0, 0.0)
            if on_ground is None:
                on_ground = check.ground_clearance(
                    self.source, self.truth(), self.world.terrain_below_home_m, None, None) < 0
        ini["on_ground"] = bool(on_ground)
        return check.plain(ini)

    def sim_config(self, *, sim_port: int, gcs_port: int, gcs_target: int | None) -> dict:
        """The bridge's configuration (sim.json; sitl.config.SimConfig.from_dict)."""
        d = self.disturbance
        wind = d.params["wind_ned_m_s"] if d.kind in ("wind", "turbulence") else (0.0,) * 3
        turbulence: dict[str, Any] = {}
        disturbance: dict[str, Any] = {"kind": "none"}
        if d.kind == "turbulence":
            turbulence = {("kind" if k == "model" else k): v for k, v in d.params.items()
                          if k != "wind_ned_m_s"}
        elif d.kind not in ("none", "wind"):
            disturbance = d.to_dict()
        w = self.world
        return {
            "duration_s": self.duration_s, **check.plain(dataclasses.asdict(self.sim)),
            "faults": [dataclasses.asdict(f) for f in self.faults],
            "disturbance": disturbance, "wind_ned_m_s": [float(x) for x in wind],
            "turbulence": turbulence, "seed": self.seed, "initial": self.resolved_initial(),
            "home": {"latitude_deg": w.home_latitude_deg, "longitude_deg": w.home_longitude_deg,
                     "altitude_m": w.home_altitude_m},
            "terrain_below_home_m": w.terrain_below_home_m,
            "vehicle": check.plain(self.vehicle),
            "sim_bind": ["127.0.0.1", sim_port], "gcs_bind": ["127.0.0.1", gcs_port],
            "gcs_target": None if gcs_target is None else ["127.0.0.1", gcs_target],
            "log_every_n_ticks": self.log.every_n(self.duration_s, self.control_hz),
        }

    def controller_config(self) -> dict:
        """The controller process's configuration (controller.json; offboard.load_config)."""
        return {"controller": self.controller.to_dict(), "trajectory": self.trajectory.to_dict(),
                "control_hz": self.control_hz, "peer_timeout_s": self.sim.peer_timeout_s,
                "log_every_n_ticks": self.log.every_n(self.duration_s, self.control_hz),
                "loss": self.loss.monitor_settings(self.world.terrain_below_home_m,
                                                   self.truth())}


TOP_KEYS = {"name", "description", "duration_s", "seed", "sim", "world", "vehicle", "initial",
            "controller", "trajectory", "faults", "disturbance", "expect", "loss", "log", "compare"}


def mission_from_dict(data: dict[str, Any], path: str = "<dict>") -> Mission:
    """The one check of a mission: every key and value, every part resolved (no process,
    no controller or vehicle built). Raises MissionError naming `path` and the key."""
    if not isinstance(data, dict):
        raise MissionError(f"{path}: a mission must be a table, got {data!r}")
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise MissionError(f"{path}: key '{unknown[0]}' is unknown; a mission takes "
                           f"{sorted(TOP_KEYS)}")
    for key in ("name", "duration_s", "trajectory"):
        if key not in data:
            raise MissionError(f"{path}: missing key '{key}'")
    name = data["name"]
    if not isinstance(name, str) or not name or "/" in name:
        raise MissionError(f"{path}: key 'name' must be a non-empty string without '/'")
    description = data.get("description", "")
    compare = data.get("compare", [])
    if not isinstance(compare, (list, tuple)) or not all(isinstance(c, str) for c in compare):
        raise MissionError(f"{path}: key 'compare' must be a list of controller names "
                           f"('fosmc:tuned', 'pid', ...), got {compare!r}")
    vehicle, aircraft = check.vehicle(check.table(data, "vehicle", path), path)
    world = WorldSpec(**check.world(
        check.table(data, "world", path, check.names(WorldSpec)), path))
    initial = InitialSpec(**check.initial(
        check.table(data, "initial", path, check.names(InitialSpec)), path))
    check.ground_clearance(path, aircraft, world.terrain_below_home_m, initial.position_ned_m,
                           initial.on_ground)
    settings, belief = check.controller(check.table(data, "controller", path), path)
    trajectory = data["trajectory"]
    if not isinstance(trajectory, dict):
        raise MissionError(f"{path}: key 'trajectory' must be a table, got {trajectory!r}")
    disturbance = check.disturbance(
        check.table(data, "disturbance", path), path, aircraft,
        world.terrain_below_home_m - (initial.position_ned_m or (0.0, 0.0, 0.0))[2])
    return Mission(
        name=name, description=str(description),
        duration_s=check.number(data["duration_s"], path, "duration_s", positive=True,
                                high=check.UPPER_BOUNDS["duration_s"]),
        seed=check.number(data.get("seed", 0), path, "seed", low=0, integer=True),
        sim=SimSpec(**check.sim(check.table(data, "sim", path, check.names(SimSpec)), path)),
        world=world, vehicle=vehicle, initial=initial,
        controller=ControllerSpec(
            settings.kind, settings.preset, check.plain(data.get("controller", {}).get(
                "gains", {})), check.plain(data.get("controller", {}).get("position", {}))
            if settings.position is not None else None, settings.model),
        trajectory=TrajectorySpec(*check.trajectory(trajectory, path)),
        faults=check.faults(data.get("faults", []), path),
        disturbance=DisturbanceSpec(*disturbance),
        expect=ExpectSpec(**check.expect(
            check.table(data, "expect", path, check.names(ExpectSpec)), path)),
        loss=loss_spec(check.table(data, "loss", path, check.names(LossSpec)), path),
        log=log_spec(check.table(data, "log", path, check.names(LogSpec)), path),
        compare=tuple(compare), source=path, aircraft=aircraft, belief=belief,
        settings=settings)


def mission_notes(m: Mission) -> list[str]:
    """What a valid mission does that its author may not expect: printed before a flight,
    never refused."""
    from fosmc_link.control.registry import build_trajectory
    from fosmc_link.control.trajectories import PaperHelix

    notes: list[str] = []
    ref = build_trajectory(m.trajectory.to_dict())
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
    p = shipped_or_file(path, "fosmc_missions", "mission", MissionError)
    return mission_from_dict(read_toml(p), str(p))


def prepare_mission(mission: str | Path | Mission, **changes: Any) -> Mission:
    """A mission (object, file or shipped name) with top-level changes (controller=...,
    duration_s=..., sim=...), checked again as a whole."""
    m = mission if isinstance(mission, Mission) else load_mission(mission)
    return m.with_changes(changes) if changes else m


def parse_controller(text: str) -> dict[str, Any]:
    """'fosmc:tuned' -> {"kind": "fosmc", "preset": "tuned"}; 'smc', 'pid' -> their kind."""
    kind, _, preset = text.strip().partition(":")
    return {"kind": kind, "preset": preset} if preset else {"kind": kind}


def shipped_files(package: str) -> dict[str, Path]:
    """The TOML files installed as `package` (fosmc_missions, fosmc_campaigns), by name."""
    root = Path(str(resources.files(package)))
    return {p.stem: p for p in sorted(root.glob("*.toml"))}


def shipped_missions() -> dict[str, Path]:
    """Missions installed with the package (the repo's missions/ folder, `fosmc_missions`)."""
    return shipped_files("fosmc_missions")


def shipped_or_file(path: str | Path, package: str, what: str,
                    error: type[Exception]) -> Path:
    """`path` if it is a file, else the shipped file of that name in `package`; `error`
    naming both when neither is there."""
    p = Path(path)
    if p.is_file():
        return p
    shipped = shipped_files(package)
    if str(path) not in shipped:
        raise error(f"{what} file not found: {p} (shipped {what}s: {sorted(shipped)})")
    return shipped[str(path)]


def describe(p: Path) -> str:
    """A mission file's `description` (empty if it has none)."""
    return str(read_toml(p).get("description", ""))

