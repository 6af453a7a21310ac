"""What HIL_SENSOR and HIL_GPS carry beyond the truth: the Earth's field at home, GPS
time, and (optional) sensor noise.

**Magnetic field**: a centred axial dipole, the degree-1 zonal term of the IGRF alone
(IGRF-13, epoch 2020: g10 = -29404.8 nT), with the geomagnetic pole on the geographic one.
At latitude φ, in NED and gauss:

    north = B0 cos φ,   east = 0,   down = 2 B0 sin φ,   B0 = 0.294048 G

so the inclination is atan(2 tan φ), the field is horizontal at the equator (B0) and
vertical at the poles (2 B0), and the declination is 0 everywhere. At the default home
(Zurich, 47.40° N) it gives 0.199 G north and 0.433 G down, where the real field has
about 0.21 and 0.43 G and a declination of about +3°. An autopilot that looks up its own
declination (PX4's world magnetic model) sees that difference as a heading offset: the
airframe in aircraft/px4/ sets PX4's declination to 0 to match.

**GPS time**: HIL_GPS.time_usec is UTC, µs since 1970 (PX4 takes it as the fix's UTC
time): the flight's start on the wall clock (`SimConfig.start_time_unix_us`, by default
the bridge's own start) plus the sim time. HIL_SENSOR keeps the sim time, which is the
autopilot's clock in lockstep.

**Noise** (`sensor_noise`, off by default): white Gaussian noise, drawn from a generator
seeded from the config's `seed`, so a seeded flight repeats. Per-sample standard
deviations are density · sqrt(rate) at the HIL_SENSOR rate (control_hz) for the IMU and
magnetometer, whose densities are PX4's Gazebo-classic IMU model's (gyro 1.8665e-4
rad/s/√Hz, accelerometer 1.86e-3 m/s²/√Hz) and a magnetometer's 4e-4 G/√Hz; the
barometer and GPS get fixed standard deviations (`NOISE`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: IGRF-13 (2020) g10, the axial dipole's equatorial field at the surface, in gauss
DIPOLE_B0_GAUSS = 29404.8e-5
#: white-noise densities (per sqrt(Hz)) and per-sample standard deviations
NOISE = {
    "gyro_rad_s_rthz": 1.8665e-4,
    "accel_m_s2_rthz": 1.86e-3,
    "mag_gauss_rthz": 4e-4,
    "baro_hpa": 0.012,  # about 0.1 m of altitude near sea level
    "gps_horizontal_m": 0.1,
    "gps_vertical_m": 0.2,
    "gps_velocity_m_s": 0.05,
}
_M_PER_DEG_LAT = 111_132.0  # a degree of latitude, near enough for noise of decimetres
_NOISE_STREAM = 0x5E45  # the noise generator's own stream of the seed


def dipole_field_ned_gauss(latitude_deg: float) -> tuple[float, float, float]:
    """The axial dipole's field (north, east, down) in gauss at `latitude_deg`."""
    lat = math.radians(latitude_deg)
    return (DIPOLE_B0_GAUSS * math.cos(lat), 0.0, 2.0 * DIPOLE_B0_GAUSS * math.sin(lat))


class SensorModel:
    """The field, the GPS clock and the noise of one flight (`SimConfig`)."""

    def __init__(self, cfg: Any, start_time_unix_us: int) -> None:
        self.field_ned_gauss = dipole_field_ned_gauss(cfg.home.latitude_deg)
        self.start_time_unix_us = int(start_time_unix_us)
        self._cos_lat = math.cos(math.radians(cfg.home.latitude_deg))
        #: the noise generator; None when the noise is off (then no noise is drawn at all)
        self.rng = np.random.default_rng([cfg.seed, _NOISE_STREAM]) if cfg.sensor_noise \
            else None
        root_hz = math.sqrt(cfg.control_hz)
        self._imu_sigma = np.array([NOISE["accel_m_s2_rthz"] * root_hz] * 3
                                   + [NOISE["gyro_rad_s_rthz"] * root_hz] * 3
                                   + [NOISE["mag_gauss_rthz"] * root_hz] * 3
                                   + [NOISE["baro_hpa"]])

    def gps_time_usec(self, sim_usec: int) -> int:
        return self.start_time_unix_us + sim_usec

    def imu_noise(self) -> tuple[float, ...]:
        """Noise to add to (accel xyz, gyro xyz, mag xyz, pressure in hPa); only with the
        noise on (`rng`): the frames skip the sums when it is off."""
        assert self.rng is not None
        return tuple((self.rng.standard_normal(10) * self._imu_sigma).tolist())

    def gps_noise(self) -> tuple[float, float, float, float, float, float]:
        """Noise to add to (latitude °, longitude °, altitude m, vn, ve, vd m/s); only with
        the noise on (`rng`)."""
        assert self.rng is not None
        n = self.rng.standard_normal(6)
        h, v, s = NOISE["gps_horizontal_m"], NOISE["gps_vertical_m"], NOISE["gps_velocity_m_s"]
        return (float(n[0]) * h / _M_PER_DEG_LAT,
                float(n[1]) * h / (_M_PER_DEG_LAT * max(self._cos_lat, 1e-6)),
                float(n[2]) * v, float(n[3]) * s, float(n[4]) * s, float(n[5]) * s)
