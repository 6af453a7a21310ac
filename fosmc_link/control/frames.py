"""Every conversion between MAVLink's NED/FRD and the paper's z-up frame.

The paper's world frame is (x north, y west, z up) and its body frame is
(x forward, y left, z up): NED and FRD with y and z flipped. Under that flip roll
keeps its sign and pitch and yaw change sign (docs/frames.md derives it and the
tests fly a closed-loop step on each axis to check it). The flip is its own inverse,
so each function below also converts back.

The controller's state: `_paper_values` (floats) is the one implementation of the
conversion, behind `state_values_from_ned` and `state_values_from_truth`; `VehicleState`
records are built from its 16 floats, at the edge (`vehicle_state_from_values`). The numpy
helpers convert single vectors for plots and tests.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numpy as np

_FLIP = np.array([1.0, -1.0, -1.0])


def ned_to_paper(v_ned: np.ndarray) -> np.ndarray:
    """A world vector (position, velocity, ...) from NED to the paper's (N, W, Up)."""
    return np.asarray(v_ned, dtype=float) * _FLIP



def frd_to_paper_body(v_frd: np.ndarray) -> np.ndarray:
    """A body vector (rates, moments) from FRD to the paper's (fwd, left, up)."""
    return np.asarray(v_frd, dtype=float) * _FLIP



def euler_frd_to_paper(euler_frd_rad: np.ndarray) -> np.ndarray:
    """ZYX Euler angles of FRD in NED -> (phi, theta, psi) of the paper: (r, -p, -y)."""
    return np.asarray(euler_frd_rad, dtype=float) * _FLIP



def euler_rates(euler_rad: np.ndarray, body_rate_rad_s: np.ndarray) -> np.ndarray:
    """Eq. 5: Euler angle rates from body rates, both in the same frame convention.

    The matrix is the same for FRD/NED and for the paper's frame, since the flip maps
    one ZYX parametrisation onto the other. Singular at |theta| = 90 deg: there the
    cosine is floored at 1e-6 so the result stays finite.
    """
    p, q, r = (float(v) for v in body_rate_rad_s)
    return np.array(_euler_rates(float(euler_rad[0]), float(euler_rad[1]), p, q, r))


def _euler_rates(phi: float, theta: float, p: float, q: float,
                 r: float) -> tuple[float, float, float]:
    sphi, cphi = math.sin(phi), math.cos(phi)
    cth = math.cos(theta)
    if abs(cth) < 1e-6:
        cth = math.copysign(1e-6, cth)
    tth = math.sin(theta) / cth
    return (p + (sphi * q + cphi * r) * tth, cphi * q - sphi * r, (sphi * q + cphi * r) / cth)


class VehicleState(NamedTuple):
    """What the controller sees, in the paper's frame (x north, y west, z up). A NamedTuple:
    immutable, and a third of a frozen dataclass's construction cost (one per tick)."""

    t_s: float
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    euler_rad: np.ndarray  # phi, theta, psi (paper)
    euler_rate_rad_s: np.ndarray  # Eq. 5 applied to the body rates
    body_rate_rad_s: np.ndarray  # p, q, r about the paper's body axes

    @classmethod
    def from_ned(
        cls,
        t_s: float,
        position_ned_m: np.ndarray,
        velocity_ned_m_s: np.ndarray,
        euler_frd_rad: np.ndarray,
        body_rate_frd_rad_s: np.ndarray,
    ) -> VehicleState:
        """The record of `state_values_from_ned` (read-only arrays)."""
        return vehicle_state_from_values(state_values_from_ned(
            t_s, position_ned_m, velocity_ned_m_s, euler_frd_rad, body_rate_frd_rad_s))

    def is_finite(self) -> bool:
        """Time, position, velocity, attitude and body rates all finite (Eq. 5's rates follow
        from them)."""
        return all_finite(self.t_s, *self.position_m.tolist(), *self.velocity_m_s.tolist(),
                          *self.euler_rad.tolist(), *self.body_rate_rad_s.tolist())


def all_finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


def _euler_floats(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not norm > 0:
        raise ValueError(f"quaternion must be non-zero, got {(w, x, y, z)!r}")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sp = 2 * (w * y - z * x)
    pitch = math.asin(-1.0 if sp < -1.0 else 1.0 if sp > 1.0 else sp)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def euler_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of a unit quaternion, w first; same frames."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return np.array(_euler_floats(w, x, y, z))


def rotate_frd_to_ned(q_wxyz, v_frd) -> tuple[float, float, float]:
    """A body vector (FRD) in NED, rotated by the attitude quaternion (FRD -> NED, w first,
    normalised here)."""
    w, x, y, z = (float(c) for c in q_wxyz)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not norm > 0:
        raise ValueError(f"quaternion must be non-zero, got {(w, x, y, z)!r}")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    a, b, c = (float(v) for v in v_frd)
    return ((1 - 2 * (y * y + z * z)) * a + 2 * (x * y - w * z) * b + 2 * (x * z + w * y) * c,
            2 * (x * y + w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z - w * x) * c,
            2 * (x * z - w * y) * a + 2 * (y * z + w * x) * b + (1 - 2 * (x * x + y * y)) * c)


_FLOAT64_STRUCTS = {n: struct.Struct(f"={n}d") for n in range(1, 28)}


def read_only_vector(*values: float) -> np.ndarray:
    """A read-only float64 vector of up to 27 values, backed by bytes: a third of the cost
    of np.array plus clearing the writeable flag (the hot paths build many; slices of one
    are read-only views, cheaper still than separate vectors)."""
    return np.frombuffer(_FLOAT64_STRUCTS[len(values)].pack(*values))


def state_values_from_ned(t_s: float, position_ned_m, velocity_ned_m_s, euler_frd_rad,
                          body_rate_frd_rad_s) -> tuple[float, ...]:
    """The controller's view of a state in NED/FRD (position m, velocity m/s, ZYX Euler angles
    of FRD in NED rad, body rates rad/s) as the 16 floats of `VehicleState` in field order:
    time (s), then position, velocity, Euler angles, Euler rates (Eq. 5) and body rates, in
    the paper's frame."""
    n, e, d = position_ned_m
    vn, ve, vd = velocity_ned_m_s
    roll, pitch, yaw = euler_frd_rad
    p, q, r = body_rate_frd_rad_s
    return _paper_values(float(t_s), float(n), float(e), float(d), float(vn), float(ve),
                         float(vd), float(roll), float(pitch), float(yaw), float(p), float(q),
                         float(r))


def state_values_from_truth(time_usec: int, position_ned_m, velocity_ned_m_s,
                            quaternion_wxyz, body_rate_frd_rad_s) -> tuple[float, ...]:
    """`state_values_from_ned` of a ground-truth sample as MAVLink carries it: time in us and
    the attitude as a quaternion (FRD -> NED, w first, normalised here). The offboard
    process runs this every tick."""
    n, e, d = position_ned_m
    vn, ve, vd = velocity_ned_m_s
    p, q, r = body_rate_frd_rad_s
    w, x, y, z = quaternion_wxyz
    return state_values_from_wire(time_usec, float(n), float(e), float(d), float(vn),
                                  float(ve), float(vd), float(w), float(x), float(y),
                                  float(z), float(p), float(q), float(r))


def state_values_from_wire(time_usec: int, n: float, e: float, d: float, vn: float, ve: float,
                           vd: float, w: float, x: float, y: float, z: float, p: float,
                           q: float, r: float) -> tuple[float, ...]:
    """`state_values_from_truth` of the sample's 13 floats given one by one, as Python floats
    (position NED, velocity NED, quaternion w-x-y-z, body rates FRD): the in-process runner's
    tick, without the sample's tuples."""
    roll, pitch, yaw = _euler_floats(w, x, y, z)
    return _paper_values(time_usec * 1e-6, n, e, d, vn, ve, vd, roll, pitch, yaw, p, q, r)


def _paper_values(t_s: float, n: float, e: float, d: float, vn: float, ve: float, vd: float,
                  roll: float, pitch: float, yaw: float, p: float, q: float,
                  r: float) -> tuple[float, ...]:
    """The one implementation of the NED/FRD -> paper state conversion, on floats (on
    3-vectors numpy costs more than the arithmetic): y and z flipped, so pitch and yaw
    change sign, and the Euler rates of Eq. 5."""
    theta, psi, q, r = -pitch, -yaw, -q, -r
    return (t_s, n, -e, -d, vn, -ve, -vd, roll, theta, psi, *_euler_rates(roll, theta, p, q, r),
            p, q, r)


def vehicle_state_from_values(values: tuple[float, ...]) -> VehicleState:
    """The VehicleState of `state_values_from_truth`'s 16 floats (read-only arrays)."""
    a = read_only_vector(*values[1:])
    return VehicleState(t_s=values[0], position_m=a[0:3], velocity_m_s=a[3:6],
                        euler_rad=a[6:9], euler_rate_rad_s=a[9:12], body_rate_rad_s=a[12:15])


def state_values(state: VehicleState) -> tuple[float, ...]:
    """A VehicleState's 16 floats in field order (the inverse of vehicle_state_from_values)."""
    return (float(state.t_s), *state.position_m.tolist(), *state.velocity_m_s.tolist(),
            *state.euler_rad.tolist(), *state.euler_rate_rad_s.tolist(),
            *state.body_rate_rad_s.tolist())


def vehicle_state_from_truth(time_usec: int, position_ned_m, velocity_ned_m_s,
                             quaternion_wxyz, body_rate_frd_rad_s) -> VehicleState:
    """The record of `state_values_from_truth` (read-only arrays)."""
    return vehicle_state_from_values(state_values_from_truth(
        time_usec, position_ned_m, velocity_ned_m_s, quaternion_wxyz, body_rate_frd_rad_s))
