"""The plant's state as the simulator passes it: 30 floats, and the record built from them.

`JsbsimQuad.state_values` gives the state as a flat tuple of floats (the bridge logs and
sends those every tick); `plant_state_from_values` builds the `PlantState` record from them
at the edge, for the code that wants named arrays. `STATE_VALUES` says where each field
sits in the floats. Frames: position and velocity NED (m, m/s) of the home point, attitude
of FRD body axes relative to NED, body rates FRD (rad/s); all SI (docs/frames.md).
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

import numpy as np

_FLOAT64_STRUCTS = {n: struct.Struct(f"={n}d") for n in range(1, 27)}


def read_only_vector(*values: float) -> np.ndarray:
    """A read-only float64 vector of up to 26 values, backed by bytes: a third of the cost
    of np.array plus clearing the writeable flag (the hot paths build many; slices of one
    are read-only views, cheaper still than separate vectors)."""
    return np.frombuffer(_FLOAT64_STRUCTS[len(values)].pack(*values))


_STILL_AIR = np.frombuffer(bytes(24))  # read-only zeros


class PlantState(NamedTuple):
    """Ground truth at `t_s`. Arrays are read-only float64. A NamedTuple: immutable, and a
    third of a frozen dataclass's construction cost."""

    t_s: float
    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    euler_frd_rad: np.ndarray  # roll, pitch, yaw (ZYX) of FRD relative to NED
    quaternion_wxyz: np.ndarray  # FRD -> NED rotation
    body_rate_frd_rad_s: np.ndarray
    specific_force_frd_m_s2: np.ndarray  # what an accelerometer at the CG reads
    rotor_omega_rad_s: np.ndarray
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    air_velocity_ned_m_s: np.ndarray = _STILL_AIR


def _state_values_layout() -> dict[str, Any]:
    sizes = {"position_ned_m": 3, "velocity_ned_m_s": 3, "euler_frd_rad": 3,
             "quaternion_wxyz": 4, "body_rate_frd_rad_s": 3, "specific_force_frd_m_s2": 3,
             "rotor_omega_rad_s": 4, "air_velocity_ned_m_s": 3}
    layout: dict[str, Any] = {}
    i = 0
    for name in PlantState._fields:
        n = sizes.get(name, 1)
        layout[name] = i if n == 1 else slice(i, i + n)
        i += n
    return layout


#: where each PlantState field sits in `JsbsimQuad.state_values` (an index, or a slice for
#: the arrays): PlantState's fields in order, each array spread out, 30 floats in all
STATE_VALUES = _state_values_layout()


def plant_state_from_values(v: tuple[float, ...]) -> PlantState:
    """The PlantState of `JsbsimQuad.state_values`' 30 floats (read-only array views of one
    bytes-backed buffer: a fifth of the cost of eight np.array calls)."""
    a = read_only_vector(*v[1:24], *v[27:30])
    return PlantState(
        t_s=v[0], position_ned_m=a[0:3], velocity_ned_m_s=a[3:6], euler_frd_rad=a[6:9],
        quaternion_wxyz=a[9:13], body_rate_frd_rad_s=a[13:16],
        specific_force_frd_m_s2=a[16:19], rotor_omega_rad_s=a[19:23], latitude_deg=v[24],
        longitude_deg=v[25], altitude_m=v[26], air_velocity_ned_m_s=a[23:26])
