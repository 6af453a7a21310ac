"""The vehicle's status messages: its HEARTBEAT and its GPS fix (GPS_RAW_INT).

The bridge sends them to ground stations (sitl.gcs) and, in their own datagram, to the
controller (`StatusSchedule`), as an autopilot does on every link. A tlog needs them:
pymavlink's `mavutil` follows a log's vehicle from its HEARTBEAT, and mavflighttime and
mavsummarize read the flight from GPS_RAW_INT (docs/mavlink.md, "tlogs").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl.state import STATE_VALUES

HEARTBEAT_PERIOD_S = 1.0  # simulation time
GPS_RAW_PERIOD_S = 0.1  # simulation time, as HIL_GPS
#: PX4's custom_mode: main mode in bits 16-23 (px4_custom_mode.h); OFFBOARD is 6, the
#: mode in which PX4 flies an offboard computer's setpoints, as this vehicle is flown
PX4_MAIN_MODE_OFFBOARD = 6
PX4_CUSTOM_MODE_OFFBOARD = PX4_MAIN_MODE_OFFBOARD << 16
UNKNOWN_COURSE = 65535  # UINT16_MAX: course or heading unknown (MAVLink common set)
_T, _VELOCITY = STATE_VALUES["t_s"], STATE_VALUES["velocity_ned_m_s"]
_LAT, _LON, _ALT = (STATE_VALUES[k] for k in ("latitude_deg", "longitude_deg", "altitude_m"))


def centidegrees(angle_deg: float) -> int:
    """An angle as MAVLink's headings and courses carry it: 0..35999 cdeg."""
    return round(angle_deg * 100) % 36000


def ground_track(vn_m_s: float, ve_m_s: float) -> tuple[int, int]:
    """Ground speed (cm/s, at most 65534) and course over ground (cdeg, UNKNOWN_COURSE
    below 0.1 m/s) of the NED velocity's horizontal part, as GPS messages carry them."""
    ground = math.hypot(vn_m_s, ve_m_s)
    cog = centidegrees(math.degrees(math.atan2(ve_m_s, vn_m_s))) if ground > 0.1 \
        else UNKNOWN_COURSE
    return min(65534, round(ground * 100)), cog


def heartbeat(mav: Any, armed: bool) -> Any:
    """The vehicle's HEARTBEAT, as PX4 sends one: a quadrotor, autopilot PX4 (so ground
    stations read its modes and its integer parameters as PX4's), custom mode OFFBOARD,
    armed flag from `armed`."""
    base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                base, PX4_CUSTOM_MODE_OFFBOARD, mavlink2.MAV_STATE_ACTIVE
                                if armed else mavlink2.MAV_STATE_STANDBY)


def gps_raw_int(mav: Any, v: tuple[float, ...]) -> Any:
    """GPS_RAW_INT of the state `v` (JsbsimQuad.state_values' floats): a 3D fix at the
    true position, with HIL_GPS's accuracy (eph 0.5, epv 0.8) and 12 satellites."""
    vel, cog = ground_track(v[_VELOCITY.start], v[_VELOCITY.start + 1])
    return mav.gps_raw_int_encode(round(v[_T] * 1e6), mavlink2.GPS_FIX_TYPE_3D_FIX,
                                  round(v[_LAT] * 1e7), round(v[_LON] * 1e7),
                                  round(v[_ALT] * 1000), 50, 80, vel, cog, 12)


class StatusSchedule:
    """HEARTBEAT at 1 Hz and GPS_RAW_INT at 10 Hz of simulation time, from t = 0, on the
    controller's socket `link` (a MavlinkEndpoint)."""

    def __init__(self, link: Any) -> None:
        self.link = link
        self._next_heartbeat_s = 0.0
        self._next_gps_s = 0.0

    def due(self, v: tuple[float, ...], armed: bool) -> list[Any]:
        """The status messages due at the state `v` ([] most ticks)."""
        t_s = v[_T]
        msgs = []
        if t_s + 1e-9 >= self._next_heartbeat_s:
            self._next_heartbeat_s += HEARTBEAT_PERIOD_S
            msgs.append(heartbeat(self.link.mav, armed))
        if t_s + 1e-9 >= self._next_gps_s:
            self._next_gps_s += GPS_RAW_PERIOD_S
            msgs.append(gps_raw_int(self.link.mav, v))
        return msgs

    def send_due(self, v: tuple[float, ...], armed: bool,
                 send: Callable[[list[bytes]], None]) -> None:
        """Send what is due at `v` in one datagram through `send`; it goes to the tlog even
        when the log leaves this tick out (log_every_n_ticks), so every tlog has them."""
        msgs = self.due(v, armed)
        if msgs:
            keep, self.link.log_traffic = self.link.log_traffic, True
            try:
                send([self.link.pack(m) for m in msgs])
            finally:
                self.link.log_traffic = keep
