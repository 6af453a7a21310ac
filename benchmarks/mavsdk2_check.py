"""MAVSDK 2.x (the gRPC MAVSDK-Python, `pip install 'mavsdk<3'` in a venv of its own: its
wheel ships mavsdk_server) against the bridge: the first value of each telemetry stream,
the health flags, info, and each parameter call's result and duration (MAVSDK 2.x asks
for parameters one at a time, so one left unanswered delays every later call).

Usage: python benchmarks/mavsdk2_check.py [--port 14550] [--grpc-port 50071] [--wait 10]

Start a bridge and a controller first (see benchmarks/mavsdk_check.py). mavsdk_server
listens for MAVLink on the UDP port given (every interface: given 127.0.0.1 it heard
nothing here) and for gRPC on --grpc-port. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import time

from mavsdk import System
from mavsdk.failure import FailureType, FailureUnit

STREAMS = ["position", "home", "in_air", "landed_state", "armed", "attitude_quaternion",
           "attitude_euler", "attitude_angular_velocity_body", "velocity_ned", "gps_info",
           "raw_gps", "battery", "flight_mode", "health", "actuator_output_status",
           "position_velocity_ned"]


async def _first(stream, name: str, t0: float, seen: dict):  # noqa: ANN001, ANN202
    async for value in stream():
        seen[name] = round(time.monotonic() - t0, 3)
        return value


async def _timed(name: str, coro) -> dict:  # noqa: ANN001
    start = time.monotonic()
    try:
        ok, text = True, str(await asyncio.wait_for(coro, 60))
    except Exception as exc:  # MAVSDK's errors: the result is the figure
        ok, text = False, f"{type(exc).__name__}: {exc}"
    return {"call": name, "ok": ok, "result": text[:160], "s": round(time.monotonic() - start, 3)}


async def check(port: int, grpc_port: int, wait_s: float) -> dict:
    out: dict = {"load_average_start": os.getloadavg()}
    drone = System(port=grpc_port)
    start = time.monotonic()
    await drone.connect(system_address=f"udp://:{port}")
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    out["connected_s"] = round(time.monotonic() - start, 3)
    seen: dict[str, float] = {}
    t0 = time.monotonic()
    tasks = [asyncio.ensure_future(_first(getattr(drone.telemetry, n), n, t0, seen))
             for n in STREAMS]
    await asyncio.wait(tasks, timeout=wait_s)
    out["first_value_s"] = {n: seen.get(n) for n in STREAMS}
    health = await asyncio.wait_for(_first(drone.telemetry.health, "health", t0, {}), wait_s)
    out["health"] = {k: bool(getattr(health, k)) for k in dir(health) if k.startswith("is_")}
    out["calls"] = [
        await _timed("info.get_version", drone.info.get_version()),
        await _timed("get_param_int SYS_FAILURE_EN", drone.param.get_param_int("SYS_FAILURE_EN")),
        await _timed("set_param_int SYS_FAILURE_EN 1",
                     drone.param.set_param_int("SYS_FAILURE_EN", 1)),
        await _timed("get_param_int SYS_FAILURE_EN", drone.param.get_param_int("SYS_FAILURE_EN")),
        await _timed("get_param_float FLT_INJ_RHO", drone.param.get_param_float("FLT_INJ_RHO")),
        await _timed("get_param_float CAL_GYRO1_ID (unknown)",
                     drone.param.get_param_float("CAL_GYRO1_ID")),
        await _timed("get_all_params", drone.param.get_all_params()),
        await _timed("failure.inject SLOW motor 1",
                     drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.SLOW, 1)),
    ]
    for task in tasks:
        task.cancel()
    out["load_average_end"] = os.getloadavg()
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--port", type=int, default=14550, help="the bridge's gcs_target port")
    p.add_argument("--grpc-port", type=int, default=50071, help="mavsdk_server's gRPC port")
    p.add_argument("--wait", type=float, default=10.0, help="seconds the streams may take")
    args = p.parse_args()
    if not (0 < args.port < 65536 and 0 < args.grpc_port < 65536) or not args.wait > 0:
        print("mavsdk2_check: ports must be 1..65535 and --wait > 0", file=sys.stderr)
        return 2
    print(json.dumps(asyncio.run(check(args.port, args.grpc_port, args.wait)), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
