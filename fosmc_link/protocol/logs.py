"""The three CSV logs' columns, stated once: the controller's (`controller.csv`), the
bridge's (`bridge.csv`) and the merged time series (`timeseries.csv`). docs/logs.md gives
each column's unit, frame and source.

A schema is an ordered mapping of series name -> width; a series of width n > 1 is
written as n columns `name[0]` .. `name[n-1]`.
"""

from __future__ import annotations

#: the offboard controller's log, one row per control tick (paper frame)
CONTROLLER_COLUMNS: dict[str, int] = {
    "t_s": 1, "position_m": 3, "velocity_m_s": 3, "euler_rad": 3, "ref_position_m": 3,
    "ref_yaw_rad": 1, "attitude_ref_rad": 3, "u_demand": 4, "u_achieved": 4, "motor_cmd": 4,
    "saturated": 1, "tilt_limited": 1, "s": 4, "fault_hat": 4, "dist_hat": 4,
}

#: the bridge's log, one row per control tick (NED/FRD ground truth); its numbers are
#: followed by BRIDGE_TEXT_COLUMNS, always quoted
BRIDGE_NUMBER_COLUMNS: dict[str, int] = {
    "t_s": 1, "position_ned_m": 3, "velocity_ned_m_s": 3, "euler_frd_rad": 3,
    "body_rate_frd_rad_s": 3, "motor_cmd_in": 4, "motor_cmd_applied": 4, "fault_true": 4,
    "dist_true": 6, "fault_clipped": 1, "armed": 1, "failsafe": 1,
}
BRIDGE_TEXT_COLUMNS = ("active_faults", "event")

#: the series of timeseries.csv that come from the bridge's log; the rest come from the
#: controller's
BRIDGE_SERIES = ("motor_cmd_applied", "fault_true", "dist_true", "fault_clipped")

#: the merged time series (timeseries.csv, FlightResult), followed by "active_faults"
SERIES: dict[str, int] = {
    "t_s": 1, "position_m": 3, "velocity_m_s": 3, "euler_rad": 3, "ref_position_m": 3,
    "ref_yaw_rad": 1, "attitude_ref_rad": 3, "u_demand": 4, "u_achieved": 4, "motor_cmd": 4,
    "motor_cmd_applied": 4, "saturated": 1, "tilt_limited": 1, "s": 4, "fault_hat": 4,
    "dist_hat": 4, "fault_true": 4, "dist_true": 6, "fault_clipped": 1,
}


def column_names(schema: dict[str, int]) -> list[str]:
    """The CSV column names of a schema, in order."""
    names: list[str] = []
    for k, w in schema.items():
        names += [k] if w == 1 else [f"{k}[{i}]" for i in range(w)]
    return names
