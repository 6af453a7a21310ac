"""One control tick as the in-process loop keeps it: the floats it already holds, packed
whole, and the time series (SERIES, protocol.logs) that the packed rows make.

A row is, in order (TICK_PIECES): the state's 16 floats (VehicleState's fields,
`control.frames.state_values`), the reference's 18 (`Trajectory.values`, FLAT_VALUES), the
controller's 30 output values (`control.base.OUTPUT_VALUES`), then the tick's motor command
after faults (4), f_1..f_4 (4), the disturbance's d_x..d_psi (6) and the clipped flag, as
`SimulatedVehicle.tick_values` gives them: 79 doubles, 632 bytes (`TICK_ROW`; a flag packs
as 0.0 or 1.0).

The loop appends `TICK_ROW.pack(*state, *ref, *out, *applied, *fault_u, *dist, clipped)` to
one bytearray: no selection in the loop, and a kept row holds no Python objects, so the
tick's floats are freed as the tick ends and their memory is used again by the next one. A
40 s flight keeps 6.3 MB of doubles, not 25 MB of tuples and floats that each tick would
take from fresh pages. `series` picks SERIES' columns out of the rows, once, at the end.
"""

from __future__ import annotations

import struct

import numpy as np

from fosmc_link.control.base import OUTPUT_VALUES
from fosmc_link.control.trajectories.base import FLAT_VALUES
from fosmc_link.experiment.result import consecutive_columns, series_data
from fosmc_link.protocol.logs import SERIES

#: a row's pieces and their widths, in the order the loop packs them
TICK_PIECES = {"state": 16, "reference": 18, "output": 30, "applied": 4, "fault_u": 4,
               "disturbance": 6, "clipped": 1}
TICK_WIDTH = sum(TICK_PIECES.values())
TICK_ROW = struct.Struct(f"<{TICK_WIDTH}d")


#: where each piece's floats sit in a row, and each of a reference's quantities in its 18
_PIECE_COLUMNS = consecutive_columns(TICK_PIECES)
_FLAT = consecutive_columns(dict(zip(FLAT_VALUES[0::2], FLAT_VALUES[1::2], strict=True)))

#: each series: its piece, and its place in the piece (an index, or a slice)
_SOURCES: dict[str, tuple[str, int | slice]] = {
    # the state in VehicleState's field order: t_s, position, velocity, euler, ...
    "t_s": ("state", 0), "position_m": ("state", slice(1, 4)),
    "velocity_m_s": ("state", slice(4, 7)), "euler_rad": ("state", slice(7, 10)),
    "ref_position_m": ("reference", slice(_FLAT["position_m"][0], _FLAT["position_m"][-1] + 1)),
    "ref_yaw_rad": ("reference", _FLAT["yaw_rad"][0]),
    **{name: ("output", OUTPUT_VALUES[name]) for name in
       ("attitude_ref_rad", "u_demand", "u_achieved", "motor_cmd", "saturated",
        "tilt_limited", "s", "fault_hat", "dist_hat")},
    "motor_cmd_applied": ("applied", slice(0, 4)), "fault_true": ("fault_u", slice(0, 4)),
    "dist_true": ("disturbance", slice(0, 6)), "fault_clipped": ("clipped", 0),
}


def _columns() -> dict[str, list[int]]:
    columns = {}
    for name in SERIES:  # SERIES' order: a series missing here is a KeyError at import
        piece, place = _SOURCES[name]
        picked = _PIECE_COLUMNS[piece][place]
        columns[name] = picked if isinstance(picked, list) else [picked]
        if len(columns[name]) != SERIES[name]:
            raise AssertionError(f"{name}: {len(columns[name])} columns, SERIES has "
                                 f"{SERIES[name]}")
    return columns


#: SERIES' columns in a packed row
TICK_COLUMNS = _columns()


def series(rows: bytes | bytearray) -> dict[str, np.ndarray]:
    """SERIES' arrays (one row per kept tick) from rows packed by `TICK_ROW`."""
    if len(rows) % TICK_ROW.size:
        raise ValueError(f"{len(rows)} bytes are not whole rows of {TICK_ROW.size}")
    table = np.frombuffer(rows, dtype="<f8").reshape(-1, TICK_WIDTH)
    return series_data(table, TICK_COLUMNS)
