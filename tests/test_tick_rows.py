"""The in-process loop's kept rows (fosmc_link.experiment.tick_rows): a tick's floats packed
whole, and the series they give, against the same tick's records read by name."""

from __future__ import annotations

import numpy as np
import pytest

from fosmc_link.control.base import output_from_values
from fosmc_link.control.frames import vehicle_state_from_values
from fosmc_link.control.trajectories.base import flat_output
from fosmc_link.experiment.result import FlightRecorder
from fosmc_link.experiment.tick_rows import TICK_ROW, TICK_WIDTH, series
from fosmc_link.protocol.logs import SERIES


def test_a_packed_tick_row_gives_each_series_from_its_record():
    """The loop's packed row (experiment.tick_rows) against the records' fields by name: the
    state's VehicleState, the reference's FlatOutput, the controller's ControlOutput, and the
    tick's values from the vehicle."""
    packed, by_name = bytearray(), FlightRecorder()
    for k in range(3):
        floats = [float(1000 * k + i) for i in range(TICK_WIDTH - 1)]
        state, ref, out = tuple(floats[:16]), tuple(floats[16:34]), list(floats[34:64])
        out[13], out[29] = bool(k % 2), not k % 2  # saturated, tilt_limited: flags
        applied, fault_u, dist = floats[64:68], tuple(floats[68:72]), tuple(floats[72:78])
        clipped = k == 1
        packed += TICK_ROW.pack(*state, *ref, *out, *applied, *fault_u, *dist, clipped)
        s, r, o = vehicle_state_from_values(state), flat_output(ref), output_from_values(out)
        by_name.append(t_s=s.t_s, position_m=s.position_m, velocity_m_s=s.velocity_m_s,
                       euler_rad=s.euler_rad, ref_position_m=r.position_m, ref_yaw_rad=r.yaw_rad,
                       attitude_ref_rad=o.attitude_ref_rad, u_demand=o.u_demand,
                       u_achieved=o.u_achieved, motor_cmd=o.motor_cmd,
                       motor_cmd_applied=applied, saturated=float(o.saturated),
                       tilt_limited=float(o.tilt_limited), s=o.s, fault_hat=o.fault_hat,
                       dist_hat=o.dist_hat, fault_true=fault_u, dist_true=dist,
                       fault_clipped=float(clipped))
    data, expected = series(packed), by_name.finish({}).data
    assert data.keys() == expected.keys() == SERIES.keys()
    for name in SERIES:
        assert data[name].flags.c_contiguous
        assert np.array_equal(data[name], expected[name]), name
    assert series(bytearray())["u_demand"].shape == (0, 4)
    with pytest.raises(ValueError, match="not whole rows of 632"):
        series(packed[:-8])
