"""The vehicle's kinematics from JSBSim's readings: the one formula behind the plant's
`truth` and `state` (`JsbsimQuad._kinematics`), on floats. Its own module, and typed in the
compiled build (kinematics.pxd), because the bridge and the in-process loop run it at every
tick."""

from __future__ import annotations

import math

from sitl.aircraft import FT_M


def kinematics_floats(lat: float, lon: float, h: float, vn: float, ve: float, vd: float,
                      roll: float, pitch: float, yaw: float, p: float, q: float, r: float,
                      lat0: float, lon0: float, r_home_m: float, cos_lat0: float,
                      home_altitude_m: float) -> tuple[float, ...]:
    """`JsbsimQuad._kinematics` from JSBSim's readings (geodetic latitude and longitude in rad,
    altitude m, velocity NED ft/s, Euler angles rad, body rates rad/s) and the home's
    constants: local position NED (m, flat-earth about home), the quaternion (FRD -> NED),
    velocity NED (m/s), body rates, then roll, pitch, yaw in [-pi, pi], latitude, longitude
    and altitude."""
    yaw = math.remainder(yaw, math.tau)  # JSBSim reports [0, 2 pi)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return ((lat - lat0) * r_home_m, (lon - lon0) * r_home_m * cos_lat0, home_altitude_m - h,
            cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            vn * FT_M, ve * FT_M, vd * FT_M, p, q, r, roll, pitch, yaw, lat, lon, h)
