"""The bridge's command line (`fosmc-sitl`): its flags, and the SimConfig they give over a
`--config` file."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from sitl.config import PX4_PROFILE, SIM_TRANSPORTS, ConfigError, SimConfig


def build_parser(doc: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fosmc-sitl", description=doc.split("\n\n")[0],
                                allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, help="simulation config (JSON, see sitl/config.py)")
    p.add_argument("--duration", type=float, help="seconds of simulation (default: forever)")
    p.add_argument("--mode", choices=SimConfig.MODES, help="clock mode (default lockstep)")
    p.add_argument("--speed", type=float, help="real-time speed factor (default 1)")
    p.add_argument("--physics-hz", type=int)
    p.add_argument("--control-hz", type=int)
    p.add_argument("--sim-port", type=int, help="controller socket (default 14560)")
    p.add_argument("--gcs-port", type=int, help="ground-station socket (default 14551)")
    p.add_argument("--gcs-target", type=int, help="send telemetry to this port (default 14550)")
    p.add_argument("--px4", action="store_true",
                   help="speak to PX4 SITL's simulator_mavlink: TCP server on 4560, actuators "
                   "from 1:1, free-running until its first actuator message, no ODOMETRY "
                   "(docs/mavlink.md, 'Flying PX4 against the bridge')")
    p.add_argument("--sim-transport", choices=SIM_TRANSPORTS,
                   help="controller link: udp (default) or tcp (a server on --sim-port)")
    p.add_argument("--sim-remote", type=int, metavar="PORT",
                   help="udp: the peer's bound port on 127.0.0.1; the bridge speaks first")
    p.add_argument("--autopilot-id", metavar="SYS:COMP",
                   help="take actuator frames from this system:component (default 1:191)")
    p.add_argument("--sensor-noise", action="store_true",
                   help="PX4-like noise on HIL_SENSOR and HIL_GPS, seeded from the seed")
    p.add_argument("--no-gcs", action="store_true",
                   help="no ground-station traffic (an autopilot brings its own on 14550)")
    p.add_argument("--failure-injection", action="store_true",
                   help="start with SYS_FAILURE_EN = 1")
    p.add_argument("--tlog", type=Path, help="write a MAVLink telemetry log")
    p.add_argument("--csv", type=Path, help="write the time series")
    p.add_argument("--summary", type=Path, help="write counters and events as JSON at exit")
    p.add_argument("--key-file", help="MAVLink 2 signing key file (or $FOSMC_MAVLINK_KEY)")
    p.add_argument("--ports-file", type=Path, help="once bound, write the actual ports as "
                   "JSON here (bind port 0 to let the OS choose: no race for a free port)")
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The config of `--config` (JSON) with the flags given on top; raises ConfigError,
    OSError or json.JSONDecodeError."""
    raw: dict[str, Any] = dict(PX4_PROFILE) if args.px4 else {}
    if args.config:
        raw.update(json.loads(args.config.read_text()))
    for key, value in (("duration_s", args.duration), ("mode", args.mode),
                       ("speed_factor", args.speed), ("physics_hz", args.physics_hz),
                       ("control_hz", args.control_hz)):
        if value is not None:
            raw[key] = value
    if args.sim_port is not None:
        raw["sim_bind"] = ["127.0.0.1", args.sim_port]
    if args.gcs_port is not None:
        raw["gcs_bind"] = ["127.0.0.1", args.gcs_port]
    if args.gcs_target is not None:
        raw["gcs_target"] = ["127.0.0.1", args.gcs_target]
    if args.failure_injection:
        raw["failure_injection_enabled"] = True
    if args.sim_transport is not None:
        raw["sim_transport"] = args.sim_transport
    if args.sim_remote is not None:
        raw["sim_remote"] = ["127.0.0.1", args.sim_remote]
    if args.autopilot_id is not None:
        raw["autopilot_id"] = _system_component(args.autopilot_id)
    for flag, key, value in ((args.sensor_noise, "sensor_noise", True),
                             (args.no_gcs, "gcs_enabled", False)):
        if flag:
            raw[key] = value
    return SimConfig.from_dict(raw, str(args.config or "command line"))


def _system_component(text: str) -> list[int]:
    """`--autopilot-id`'s SYS:COMP as [system, component] (the config checks the range)."""
    sys_id, _, comp_id = text.partition(":")
    if not (sys_id.strip().isdigit() and comp_id.strip().isdigit()):
        raise ConfigError(f"--autopilot-id must be SYSTEM:COMPONENT such as 1:1, got {text!r}")
    return [int(sys_id), int(comp_id)]
