"""MAVSDK against the bridge: how long each telemetry stream MAVSDK's examples use takes to
give its first value, MAVSDK's health flags, its info calls, and each parameter call's
result and duration, then a motor failure injected through MAVSDK's failure plugin.

Usage: python benchmarks/mavsdk_check.py [--port 14550] [--wait 5] [--json out.json]

Start a bridge and a controller first (README, "Ports and ground stations"), e.g.
`fosmc-sitl --mode realtime --duration 120 & fosmc-link control &`; the vehicle must be
flying for the streams to move. Needs the native `mavsdk` package (4.x,
`pip install 'fosmc-link[gcs]'`). Prints one JSON object; exit 1 when a stream gave no
value within --wait seconds (wall time), a health flag is false or a call failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.failure.failure import Failure, FailureType, FailureUnit
from mavsdk.plugins.info.info import Info
from mavsdk.plugins.param.param import Param
from mavsdk.plugins.telemetry.telemetry import Telemetry

STREAMS = ["position", "home", "in_air", "landed_state", "armed", "attitude_quaternion",
           "attitude_euler", "attitude_angular_velocity_body", "velocity_ned", "gps_info",
           "raw_gps", "battery", "flight_mode", "health", "actuator_output_status",
           "position_velocity_ned"]
PARAM_CALLS = [("get_param_int", ("SYS_FAILURE_EN",)), ("set_param_int", ("SYS_FAILURE_EN", 1)),
               ("get_param_int", ("SYS_FAILURE_EN",)), ("get_param_float", ("FLT_INJ_RHO",)),
               ("set_param_float", ("FLT_INJ_RHO", 0.4)), ("get_all_params", ())]
INFO_CALLS = ["get_identification", "get_product", "get_version"]


def _call(obj: object, name: str, *args: object) -> dict:
    start = time.monotonic()
    try:
        value = getattr(obj, name)(*args)
        ok, text = True, str(value)
    except Exception as exc:  # MAVSDK's errors: the result is the figure
        ok, text = False, f"{type(exc).__name__}: {exc}"
    return {"call": name, "args": list(args), "ok": ok, "result": text[:200],
            "s": round(time.monotonic() - start, 3)}


def check(port: int, wait_s: float) -> dict:
    load_start = os.getloadavg()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    start = time.monotonic()
    vehicle = mavsdk.first_autopilot(max(wait_s, 10.0))
    if vehicle is None:
        return {"ok": False, "error": f"no vehicle on UDP port {port}"}
    out: dict = {"load_average_start": load_start, "mavsdk": mavsdk.version(),
                 "discovered_s": round(time.monotonic() - start, 3)}
    telemetry = Telemetry(vehicle)
    first: dict[str, float] = {}
    lock = threading.Lock()
    subscribed = time.monotonic()
    for name in STREAMS:
        def seen(_value: object, _user: object, name: str = name) -> None:
            with lock:
                first.setdefault(name, round(time.monotonic() - subscribed, 3))
        getattr(telemetry, f"subscribe_{name}")(seen)
    for _ in range(round(wait_s / 0.05)):  # bounded by count
        with lock:
            if len(first) == len(STREAMS):
                break
        time.sleep(0.05)
    with lock:
        out["first_value_s"] = {n: first.get(n) for n in STREAMS}
    health = telemetry.health()
    out["health"] = {k: bool(getattr(health, k)) for k in dir(health) if k.startswith("is_")}
    out["flight_mode"] = telemetry.flight_mode().name
    info = Info(vehicle)
    out["info"] = [_call(info, n) for n in INFO_CALLS]
    param = Param(vehicle)
    out["params"] = [_call(param, n, *a) for n, a in PARAM_CALLS]
    out["unknown_param"] = _call(param, "get_param_float", "CAL_GYRO1_ID")
    out["inject"] = _call(Failure(vehicle), "inject", FailureUnit.SYSTEM_MOTOR,
                          FailureType.SLOW, 1)
    out["load_average_end"] = os.getloadavg()
    out["ok"] = (all(v is not None for v in out["first_value_s"].values())
                 and all(out["health"].values())
                 and all(c["ok"] for c in out["info"] + out["params"] + [out["inject"]])
                 and "DOES_NOT_EXIST" in out["unknown_param"]["result"])
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--port", type=int, default=14550, help="the bridge's gcs_target port")
    p.add_argument("--wait", type=float, default=5.0, help="seconds each stream may take")
    p.add_argument("--json", type=Path, help="also write the result here")
    args = p.parse_args()
    if not (0 < args.port < 65536) or not args.wait > 0:
        print("mavsdk_check: --port must be 1..65535 and --wait > 0", file=sys.stderr)
        return 2
    out = check(args.port, args.wait)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
