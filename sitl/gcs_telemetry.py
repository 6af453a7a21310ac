"""The telemetry the bridge streams to ground stations: each message encoded from the
vehicle's state, and the periods it goes out at (in simulation time)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sitl.status import centidegrees, heartbeat

GCS_PERIODS_S = {  # ground-station message periods, in simulation time
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 0.02, "LOCAL_POSITION_NED": 1 / 30,
    "GLOBAL_POSITION_INT": 0.1, "ACTUATOR_OUTPUT_STATUS": 0.1,
}


def encode(mav: Any, k: str, t: float, s: Any, motors_out: Sequence[float],
           armed: bool) -> Any:
    """Telemetry message `k` at `t` (s) of the PlantState `s`, with the motors after faults
    and whether they run."""
    t_ms = round(t * 1000)
    if k == "HEARTBEAT":
        return heartbeat(mav, armed)
    if k == "SYS_STATUS":
        sensors = 0x20 | 0x8 | 0x1  # gps, absolute pressure, 3d gyro
        return mav.sys_status_encode(sensors, sensors, sensors, 0, 12000, -1, -1,
                                     0, 0, 0, 0, 0, 0)
    if k == "ATTITUDE":
        return mav.attitude_encode(t_ms, *s.euler_frd_rad, *s.body_rate_frd_rad_s)
    if k == "LOCAL_POSITION_NED":
        return mav.local_position_ned_encode(t_ms, *s.position_ned_m, *s.velocity_ned_m_s)
    if k == "GLOBAL_POSITION_INT":
        hdg = centidegrees(math.degrees(s.euler_frd_rad[2]))  # 0..35999
        return mav.global_position_int_encode(
            t_ms, round(s.latitude_deg * 1e7), round(s.longitude_deg * 1e7),
            round(s.altitude_m * 1000), round(-s.position_ned_m[2] * 1000),
            *(max(-32767, min(32767, round(c * 100))) for c in s.velocity_ned_m_s), hdg)
    # ACTUATOR_OUTPUT_STATUS
    out = [float(x) for x in motors_out] + [0.0] * 28
    return mav.actuator_output_status_encode(round(t * 1e6), 0b1111, out)
