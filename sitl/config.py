"""What the bridge simulates: one validated, JSON-friendly configuration.

`SimConfig.from_dict` checks every key and value and names the bad one, so a
mission file's mistake stops before a process starts. Times in s, positions in
NED metres, rates in Hz.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from fosmc_link.protocol.bounds import UPPER_BOUNDS
from fosmc_link.protocol.ids import CONTROLLER_COMPONENT_ID, CONTROLLER_SYSTEM_ID
from sitl.aircraft import AircraftParams, load_params
from sitl.disturbances import Disturbance, make_disturbance
from sitl.fault_injector import cap_refusal
from sitl.faults import Fault
from sitl.impairment import ImpairmentConfig
from sitl.plant import HomePosition, InitialState
from sitl.turbulence import TURBULENCE_KINDS, TurbulenceSettings
from sitl.vehicle import SimulatedVehicle

Address = tuple[str, int]

#: Documented default ports (README, "Ports").
DEFAULT_SIM_PORT = 14560  # bridge <-> offboard controller (HIL messages)
DEFAULT_GCS_PORT = 14551  # the bridge's ground-station socket
DEFAULT_GCS_TARGET_PORT = 14550  # where ground stations listen (QGroundControl's default)
PX4_SIM_PORT = 4560  # PX4 SITL's simulator_mavlink connects here (TCP, + instance)
#: `fosmc-sitl --px4`: the controller link as PX4's simulator_mavlink speaks it (docs/mavlink.md,
#: "Flying PX4 against the bridge"); a config file's own keys and the other flags go on top
PX4_PROFILE: dict[str, Any] = {
    "sim_transport": "tcp", "sim_bind": ["127.0.0.1", PX4_SIM_PORT], "autopilot_id": [1, 1],
    "free_run_until_command": True, "lockstep_newest": True, "send_odometry": False,
}
SIM_TRANSPORTS = ("udp", "tcp")


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the key."""


def _num(d: dict, key: str, where: str, default: Any = None, *, low: float | None = None,
         positive: bool = False, integer: bool = False) -> Any:
    if key not in d:
        if default is None:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: key '{key}' must be a finite number, got {v!r}")
    if integer and float(v) != int(v):
        raise ConfigError(f"{where}: key '{key}' must be an integer, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(f"{where}: key '{key}' must be > 0, got {v!r}")
    if low is not None and v < low:
        raise ConfigError(f"{where}: key '{key}' must be >= {low}, got {v!r}")
    if key in UPPER_BOUNDS and v > UPPER_BOUNDS[key]:
        raise ConfigError(f"{where}: key '{key}' must be <= {UPPER_BOUNDS[key]:g}, got {v!r}")
    return int(v) if integer else float(v)


def _vec(d: dict, key: str, where: str, n: int, default: tuple) -> tuple:
    v = d.get(key, default)
    if not (isinstance(v, (list, tuple)) and len(v) == n
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in v)):
        raise ConfigError(f"{where}: key '{key}' must be a list of {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _check_keys(d: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected any of {sorted(allowed)}")


def _address(d: dict, key: str, where: str, default: Address) -> Address:
    v = d.get(key)
    if v is None:
        return default
    if isinstance(v, int) and not isinstance(v, bool):
        v = [default[0], v]
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and isinstance(v[0], str)
            and isinstance(v[1], int) and 0 <= v[1] <= 65535):
        raise ConfigError(f"{where}: key '{key}' must be a port or [host, port], got {v!r}")
    return (v[0], v[1])


#: the keys of a fault table: `Fault`'s fields, stated once there
FAULT_KEYS = frozenset(f.name for f in dataclasses.fields(Fault))


def fault_from_dict(d: dict, where: str) -> Fault:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: a fault must be a table, got {d!r}")
    _check_keys(d, FAULT_KEYS, where)
    try:
        return Fault(**d)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class SimConfig:
    duration_s: float | None = None  # None: run until stopped (real time)
    physics_hz: int = 1000
    control_hz: int = 250
    mode: str = "lockstep"
    speed_factor: float = 1.0  # real time only: 2 = twice as fast as the wall clock
    command_timeout_s: float = 0.5  # real time: no command for this long -> failsafe
    peer_timeout_s: float = 10.0  # lockstep: stop if the controller is silent this long
    faults: tuple[Fault, ...] = ()
    disturbance: dict = field(default_factory=lambda: {"kind": "none"})
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: TurbulenceSettings = TurbulenceSettings()
    seed: int = 0
    initial: InitialState = InitialState()
    home: HomePosition = HomePosition()
    terrain_below_home_m: float = 0.0
    vehicle: dict = field(default_factory=dict)
    sim_bind: Address = ("127.0.0.1", DEFAULT_SIM_PORT)
    gcs_bind: Address = ("127.0.0.1", DEFAULT_GCS_PORT)
    gcs_target: Address | None = ("127.0.0.1", DEFAULT_GCS_TARGET_PORT)
    px4_sensors: bool = True  # HIL_SENSOR every tick and HIL_GPS at 10 Hz
    #: the controller link: "udp" (datagrams, the default) or "tcp" (a server on sim_bind that
    #: takes one client, as PX4's simulator_mavlink connects: fosmc_link/protocol/mavlink_tcp.py)
    sim_transport: str = "udp"
    #: UDP: the peer's own bound port, to which the bridge speaks first (PX4's UDP mode binds
    #: and waits for the simulator); None: the peer speaks first (a HEARTBEAT)
    sim_remote: Address | None = None
    #: (system, component) whose actuator frames and commands the bridge takes: our
    #: controller's 1:191 (MAV_COMP_ID_ONBOARD_COMPUTER), or PX4's 1:1
    autopilot_id: tuple[int, int] = (CONTROLLER_SYSTEM_ID, CONTROLLER_COMPONENT_ID)
    #: lockstep: step at the wall clock's pace (times speed_factor), motors off, sending every
    #: state, until the first actuator message comes (an autopilot that boots on sim time)
    free_run_until_command: bool = False
    #: lockstep: step on the newest command stamped at or after the state's time (an older one
    #: is superseded), instead of the one stamped exactly that time
    lockstep_newest: bool = False
    send_odometry: bool = True  # the state datagram (ODOMETRY); PX4 takes it as vision
    #: PX4-like white noise on HIL_SENSOR and HIL_GPS (sitl/sensors.py), seeded from `seed`
    sensor_noise: bool = False
    gcs_enabled: bool = True  # False: no ground-station traffic (an autopilot brings its own)
    failure_injection_enabled: bool = False  # SYS_FAILURE_EN at start
    link: ImpairmentConfig = ImpairmentConfig()  # impairments of the controller link
    #: lockstep: poll the controller socket this long before blocking (a wake-up from a
    #: blocking read costs ~0.1 ms on a 2-core VM; polling burns the core meanwhile)
    spin_wait_s: float = 0.002
    #: bridge.csv and the sim link's tlog keep tick k when k % this == 0 (the mission's [log])
    log_every_n_ticks: int = 1
    #: the flight's start on the wall clock, µs since 1970: the tlog stamps each record with
    #: it plus the sim time (None: the bridge's own start; the run passes its run.json's)
    start_time_unix_us: int | None = None
    #: Table 1 with `vehicle`'s overrides, as from_dict resolved it (None: read when asked)
    params: AircraftParams | None = field(default=None, compare=False, repr=False)

    MODES = ("lockstep", "realtime")

    @property
    def steps_per_tick(self) -> int:
        return self.physics_hz // self.control_hz

    @property
    def n_ticks(self) -> int | None:
        return None if self.duration_s is None else round(self.duration_s * self.control_hz)

    def aircraft(self) -> AircraftParams:
        """The simulated vehicle: params.toml with `vehicle`'s overrides (read once)."""
        if self.params is not None:
            return self.params
        return load_params().with_overrides(self.vehicle)

    def build_vehicle(self) -> SimulatedVehicle:
        """The simulated vehicle this configuration describes (bridge and runner alike)."""
        params = self.aircraft()
        return SimulatedVehicle(
            params, physics_dt_s=1.0 / self.physics_hz, faults=self.faults,
            disturbance=self.make_disturbance(params), wind_ned_m_s=self.wind_ned_m_s,
            turbulence=self.turbulence, seed=self.seed, initial=self.initial, home=self.home,
            terrain_below_home_m=self.terrain_below_home_m)

    def make_disturbance(self, params: AircraftParams) -> Disturbance:
        d = dict(self.disturbance)
        kind = d.pop("kind", "none")
        return make_disturbance(kind, params, **d)

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "sim config") -> SimConfig:
        """Check every key and value of `d` (sim.json) and name the bad one."""
        _check_keys(d, ALLOWED_KEYS, where)
        duration = d.get("duration_s")
        if duration is not None:
            duration = _num(d, "duration_s", where, positive=True)
        physics_hz = _num(d, "physics_hz", where, 1000, positive=True, integer=True)
        control_hz = _num(d, "control_hz", where, 250, positive=True, integer=True)
        if physics_hz % control_hz:
            raise ConfigError(f"{where}: physics_hz ({physics_hz}) must be a multiple of "
                              f"control_hz ({control_hz})")
        mode = d.get("mode", "lockstep")
        if mode not in cls.MODES:
            raise ConfigError(f"{where}: key 'mode' must be one of {cls.MODES}, got {mode!r}")
        disturbance = _table(d, "disturbance", where, {"kind": "none"})
        ini = _table(d, "initial", where)
        initial = _initial(ini, f"{where}: initial")
        vehicle = _table(d, "vehicle", where)
        try:
            params = load_params().with_overrides(vehicle)
        except ValueError as exc:
            raise ConfigError(f"{where}: vehicle: {exc}") from None
        gcs_target = d.get("gcs_target", ["127.0.0.1", DEFAULT_GCS_TARGET_PORT])
        cfg = cls(
            duration_s=duration, physics_hz=physics_hz, control_hz=control_hz, mode=mode,
            speed_factor=_num(d, "speed_factor", where, 1.0, positive=True),
            command_timeout_s=_num(d, "command_timeout_s", where, 0.5, positive=True),
            peer_timeout_s=_num(d, "peer_timeout_s", where, 10.0, positive=True),
            faults=_faults(d, where), disturbance=dict(disturbance),
            wind_ned_m_s=_vec(d, "wind_ned_m_s", where, 3, (0.0, 0.0, 0.0)),
            turbulence=_turbulence(d, where),
            seed=_num(d, "seed", where, 0, low=0, integer=True),
            initial=initial, home=_home(d, where),
            terrain_below_home_m=_num(d, "terrain_below_home_m", where, 0.0, low=0.0),
            vehicle=dict(vehicle),
            sim_bind=_address(d, "sim_bind", where, ("127.0.0.1", DEFAULT_SIM_PORT)),
            gcs_bind=_address(d, "gcs_bind", where, ("127.0.0.1", DEFAULT_GCS_PORT)),
            gcs_target=None if gcs_target is None else _address(
                {"gcs_target": gcs_target}, "gcs_target", where,
                ("127.0.0.1", DEFAULT_GCS_TARGET_PORT)),
            px4_sensors=bool(d.get("px4_sensors", True)),
            **_link_keys(d, where),
            failure_injection_enabled=bool(d.get("failure_injection_enabled", False)),
            link=_link(d, where),
            spin_wait_s=_num(d, "spin_wait_s", where, 0.002, low=0.0),
            log_every_n_ticks=_num(d, "log_every_n_ticks", where, 1, low=1, integer=True),
            start_time_unix_us=None if d.get("start_time_unix_us") is None else _num(
                d, "start_time_unix_us", where, low=0, integer=True),
            params=params,
        )
        if not cfg.gcs_enabled:  # a socket nobody is told of, sending to no one
            cfg = dataclasses.replace(cfg, gcs_bind=(cfg.gcs_bind[0], 0), gcs_target=None)
        cfg = _on_the_ground(cfg, ini, params, where)
        try:  # build the disturbance once so its errors surface here
            cfg.make_disturbance(params)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: disturbance: {exc}") from None
        return cfg


ALLOWED_KEYS = {f.name for f in dataclasses.fields(SimConfig)} - {"params"}
INITIAL_KEYS = {"position_ned_m", "velocity_ned_m_s", "euler_frd_rad", "body_rate_frd_rad_s",
                "on_ground"}


def _link_keys(d: dict, where: str) -> dict[str, Any]:
    """The controller link's keys (transport, remote, identity, clock, odometry, noise, the
    ground-station switch), checked."""
    transport = d.get("sim_transport", "udp")
    if transport not in SIM_TRANSPORTS:
        raise ConfigError(f"{where}: key 'sim_transport' must be one of {SIM_TRANSPORTS}, "
                          f"got {transport!r}")
    ident = d.get("autopilot_id", [CONTROLLER_SYSTEM_ID, CONTROLLER_COMPONENT_ID])
    if not (isinstance(ident, (list, tuple)) and len(ident) == 2 and all(
            isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 255 for x in ident)):
        raise ConfigError(f"{where}: key 'autopilot_id' must be [system, component], each "
                          f"1..255, got {ident!r}")
    remote = None if d.get("sim_remote") is None else _address(
        d, "sim_remote", where, ("127.0.0.1", PX4_SIM_PORT))
    if remote is not None and transport == "tcp":
        raise ConfigError(f"{where}: key 'sim_remote' is for sim_transport 'udp' (over TCP "
                          "the peer connects)")
    flags = {k: d.get(k, default) for k, default in (
        ("free_run_until_command", False), ("lockstep_newest", False), ("send_odometry", True),
        ("sensor_noise", False), ("gcs_enabled", True))}
    for k, v in flags.items():
        if not isinstance(v, bool):
            raise ConfigError(f"{where}: key '{k}' must be true or false, got {v!r}")
    return {"sim_transport": transport, "sim_remote": remote,
            "autopilot_id": (ident[0], ident[1]), **flags}


def _table(d: dict, key: str, where: str, default: dict | None = None) -> dict:
    v = d.get(key, {} if default is None else default)
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: key '{key}' must be a table")
    return v


def _faults(d: dict, where: str) -> tuple[Fault, ...]:
    faults_raw = d.get("faults", [])
    if not isinstance(faults_raw, list):
        raise ConfigError(f"{where}: key 'faults' must be a list of tables")
    refusal = cap_refusal(0, len(faults_raw))  # the bridge holds them all from the start
    if refusal is not None:
        raise ConfigError(f"{where}: key 'faults' holds {len(faults_raw)} faults; {refusal}")
    return tuple(fault_from_dict(f, f"{where}: faults[{i}]") for i, f in enumerate(faults_raw))


def _turbulence(d: dict, where: str) -> TurbulenceSettings:
    """{kind, wind_at_20ft_m_s, severity, altitude_m} (sitl.turbulence.TurbulenceSettings)."""
    turb = _table(d, "turbulence", where)
    tw = f"{where}: turbulence"
    _check_keys(turb, {"kind", "wind_at_20ft_m_s", "severity", "altitude_m"}, tw)
    kind = str(turb.get("kind", "none"))
    if kind not in TURBULENCE_KINDS:
        raise ConfigError(f"{tw}: kind must be one of {TURBULENCE_KINDS}, got {kind!r}")
    try:
        return TurbulenceSettings(
            kind, _num(turb, "wind_at_20ft_m_s", tw, 0.0, low=0.0),
            _num(turb, "severity", tw, 3, low=0, integer=True),
            _num(turb, "altitude_m", tw, TurbulenceSettings.altitude_m, low=0.0))
    except ValueError as exc:
        raise ConfigError(f"{tw}: {exc}") from None


def _initial(ini: dict, iw: str) -> InitialState:
    _check_keys(ini, INITIAL_KEYS, iw)
    return InitialState(
        position_ned_m=_vec(ini, "position_ned_m", iw, 3, (0.0, 0.0, 0.0)),
        velocity_ned_m_s=_vec(ini, "velocity_ned_m_s", iw, 3, (0.0, 0.0, 0.0)),
        euler_frd_rad=_vec(ini, "euler_frd_rad", iw, 3, (0.0, 0.0, 0.0)),
        body_rate_frd_rad_s=_vec(ini, "body_rate_frd_rad_s", iw, 3, (0.0, 0.0, 0.0)),
        on_ground=bool(ini.get("on_ground", False)),
    )


def _home(d: dict, where: str) -> HomePosition:
    home_d = _table(d, "home", where)
    hw = f"{where}: home"
    _check_keys(home_d, {"latitude_deg", "longitude_deg", "altitude_m"}, hw)
    dh = HomePosition()
    home = HomePosition(_num(home_d, "latitude_deg", hw, dh.latitude_deg),
                        _num(home_d, "longitude_deg", hw, dh.longitude_deg),
                        _num(home_d, "altitude_m", hw, dh.altitude_m))
    if not -90 < home.latitude_deg < 90 or not -180 <= home.longitude_deg <= 180:
        raise ConfigError(f"{hw}: latitude must be in (-90, 90), longitude in [-180, 180]")
    return home


def _link(d: dict, where: str) -> ImpairmentConfig:
    try:
        return ImpairmentConfig.from_dict(_table(d, "link", where), f"{where}: link")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _on_the_ground(cfg: SimConfig, ini: dict, params: AircraftParams, where: str) -> SimConfig:
    """`cfg` resting on the ground when nothing was said of the start and the origin is
    below the ground; ConfigError for a start below the ground otherwise."""
    initial = cfg.initial
    clearance = cfg.terrain_below_home_m - initial.position_ned_m[2] - params.contact_below_cg_m
    if not initial.on_ground and clearance < 0 and "position_ned_m" not in ini \
            and "on_ground" not in ini:
        # nothing said: the origin is at ground level, so the vehicle rests there
        return dataclasses.replace(cfg, initial=dataclasses.replace(initial, on_ground=True))
    if not initial.on_ground and clearance < 0:
        raise ConfigError(
            f"{where}: initial: the vehicle's feet would start {-clearance:.3f} m below the "
            f"ground (position_ned_m[2] = {initial.position_ned_m[2]:g}, terrain "
            f"{cfg.terrain_below_home_m:g} m below home): raise it or set on_ground = true")
    return cfg
