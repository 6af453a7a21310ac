"""The recovery figures of a faulted flight (summary.json): when the error comes back
within each band after the first onset, and how large it stays once settled."""

from __future__ import annotations

import numpy as np
import pytest

from fosmc_link.experiment.evaluate import SETTLED_AFTER_S, back_within_s, recovery_figures
from fosmc_link.experiment.result import FlightResult

T_S = np.arange(1000) * 0.01  # 10 s at 100 Hz


def _flight(error_z_m: np.ndarray) -> FlightResult:
    ref = np.column_stack([np.cos(T_S), np.sin(T_S), 0.5 * T_S])
    position = ref + np.column_stack([np.zeros_like(T_S), np.zeros_like(T_S), error_z_m])
    return FlightResult(data={"t_s": T_S, "position_m": position, "ref_position_m": ref},
                        meta={}, active_faults=[""] * len(T_S))


def test_the_last_time_outside_each_band_counts_from_the_onset():
    # 5 cm below until 3 s, 1.5 cm above until 4 s, then 0.2 mm: onset at 2 s
    error = np.where(T_S < 3.0, -0.05, np.where(T_S < 4.0, 0.015, 2e-4))
    figures = recovery_figures(_flight(error), 2.0)
    assert figures["position_back_within_2cm_s"] == pytest.approx(0.99, abs=1e-12)
    assert figures["position_back_within_1cm_s"] == pytest.approx(1.99, abs=1e-12)
    assert figures["max_position_error_settled_m"] == pytest.approx(2e-4, abs=1e-15)
    assert figures["max_altitude_deviation_settled_m"] == pytest.approx(2e-4, abs=1e-15)


def test_never_outside_is_zero_and_ending_outside_is_the_time_flown():
    assert back_within_s(T_S, np.full_like(T_S, 0.001), 2.0, 0.01) == 0.0
    assert back_within_s(T_S, np.full_like(T_S, 0.5), 2.0, 0.01) == pytest.approx(7.99)
    # outside only before the onset: that is not a recovery to wait for
    assert back_within_s(T_S, np.where(T_S < 2.0, 0.5, 0.0), 2.0, 0.01) == 0.0


def test_a_flight_that_ends_before_it_settles_has_no_settled_figures():
    late_onset = float(T_S[-1]) - SETTLED_AFTER_S / 2
    figures = recovery_figures(_flight(np.zeros_like(T_S)), late_onset)
    assert figures["max_position_error_settled_m"] is None
    assert figures["max_altitude_deviation_settled_m"] is None
