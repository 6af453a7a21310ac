"""A flight's figures against its mission's [expect] block (summary.json's metrics)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fosmc_link.control.registry import controller_settings
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import Mission
from fosmc_link.experiment.vehicle_loss import loss_figures
from fosmc_link.protocol.loss import loss_line

#: the expectations on f_hat_1, which only a controller that estimates f_1 can meet
FAULT_ESTIMATE_KEYS = ("fault_estimate_rel_error", "fault_estimate_within_s")


def not_applicable(mission: Mission) -> list[str]:
    """The [expect] keys that do not apply to the mission's controller (summary.json's
    "expect_not_applicable"): shown as n/a, never failed. The fault-estimate keys, for a
    controller whose kind and gains estimate no f_1 (pid, pd, classic smc, fosmc with
    l_11 = 0): decided by the kind's capability, not by its name."""
    settings = mission.settings or controller_settings(mission.controller.to_dict())
    if settings.estimates_thrust_fault:
        return []
    return [k for k in FAULT_ESTIMATE_KEYS if k in mission.expect.to_dict()]


def evaluate(result: FlightResult, mission: Mission) -> tuple[dict[str, Any], list[str]]:
    """The figures of summary.json and the list of broken expectations (one line each)."""
    e = mission.expect.to_dict()
    start = e.get("metrics_from_s", 5.0 if mission.duration_s > 10 else 0.0)
    metrics = result.metrics(start)
    failures: list[str] = []
    metrics.update(loss_figures(result, mission))
    if metrics["vehicle_lost"] is not None:  # whatever [expect] says, or none: it failed
        failures.append(loss_line(metrics["vehicle_lost"]))

    def check(name: str, value: float, limit_key: str, unit: str) -> None:
        if limit_key in e and not (value <= e[limit_key]):
            failures.append(f"{name} {value:.4g} {unit} > expected {e[limit_key]:.4g} {unit}")

    check("RMS position error", metrics["rms_position_error_m"], "rms_position_error_m", "m")
    check("max position error", metrics["max_position_error_m"], "max_position_error_m", "m")
    check("RMS attitude error", metrics["rms_attitude_error_rad"], "rms_attitude_error_rad",
          "rad")
    onsets = mission.fault_onsets_s
    after = e.get("max_position_error_after_s", onsets[0] if onsets else start)
    metrics["max_position_error_after_fault_m"] = result.max_position_error_m(after)
    dz = result.altitude_deviation_m(onsets[0] if onsets else start)
    metrics["max_altitude_deviation_m"] = dz
    check("max altitude deviation", dz, "max_altitude_deviation_m", "m")
    check("chattering of U1", metrics["chattering_index"]["U1"], "max_chattering_u1_n_s", "N/s")
    if "recover_within_m" in e and onsets:
        band = e["recover_within_m"]
        recovered_s = back_within_s(result.t_s, result.altitude_error_m, onsets[0], band)
        metrics["altitude_recovery_s"] = recovered_s
        if "recover_within_s" in e and recovered_s > e["recover_within_s"]:
            failures.append(f"altitude back within {band:g} m after {recovered_s:.3g} s > "
                            f"expected {e['recover_within_s']:g} s")
    if onsets:
        metrics.update(recovery_figures(result, onsets[0]))
        metrics.update(fault_estimate_figures(
            result, onsets[0], true_mass_kg=mission.truth().mass_kg,
            believed_mass_kg=mission.believed().mass_kg,
            rel=e.get("fault_estimate_rel_error", 0.1)))
        if "fault_estimate_rel_error" in e \
                and "fault_estimate_rel_error" not in not_applicable(mission):
            within = metrics["fault_estimate_first_within_s"]
            limit = e.get("fault_estimate_within_s", math.inf)
            if within is None or within > limit:
                failures.append(f"f_hat_1 not within {e['fault_estimate_rel_error']:.0%} of the "
                                f"injected f_1 within {limit:g} s (first: {within})")
    return metrics, failures


#: the bands and the delay of `recovery_figures` (m, s)
RECOVERY_BANDS_M = (0.01, 0.02)
SETTLED_AFTER_S = 5.0


def back_within_s(t_s: np.ndarray, error_m: np.ndarray, onset_s: float, band_m: float) -> float:
    """The last time after `onset_s` (s, from the onset) that `error_m` is outside `band_m`:
    0 if never; the flight's length after the onset if it ends outside."""
    w = t_s >= onset_s
    outside = np.nonzero(error_m[w] > band_m)[0]
    return float(t_s[w][outside[-1]] - onset_s) if len(outside) else 0.0


def recovery_figures(result: FlightResult, onset_s: float) -> dict[str, Any]:
    """How the position comes back after the first fault: the last time after the onset
    (s, from the onset) the position error is outside each band of RECOVERY_BANDS_M (0 if
    never; the flight's length after the onset if it ends outside), and the largest
    position error and altitude deviation from SETTLED_AFTER_S after the onset on (m; None
    for a flight that ends before)."""
    t, err = result.t_s, result.position_error_m
    out: dict[str, Any] = {f"position_back_within_{band * 100:g}cm_s":
                           back_within_s(t, err, onset_s, band) for band in RECOVERY_BANDS_M}
    late = t >= onset_s + SETTLED_AFTER_S
    out["max_position_error_settled_m"] = float(err[late].max()) if np.any(late) else None
    out["max_altitude_deviation_settled_m"] = float(result.altitude_error_m[late].max()) \
        if np.any(late) else None
    return out


def fault_estimate_figures(result: FlightResult, onset_s: float, *, true_mass_kg: float,
                           believed_mass_kg: float, rel: float = 0.1) -> dict[str, Any]:
    """How fast f_hat_1 comes within `rel` (the mission's fault_estimate_rel_error, 10 %
    unless it says) of the injected f_1, and the lumped thrust-channel estimate.

    f_1 and d_z both enter z'' as accelerations and both estimates integrate s_z, so
    only f_1/m + d_z is observable from z (docs/controller.md). We report both."""
    t = result.t_s
    w = t >= onset_s
    f_true, f_hat = result.fault_true[w, 0], result.fault_hat[w, 0]
    ok = (np.abs(f_true) > 1e-9) & (np.abs(f_hat - f_true) <= rel * np.abs(f_true))
    first = float(t[w][np.argmax(ok)] - onset_s) if np.any(ok) else None
    lumped_true = result.fault_true[w, 0] / true_mass_kg + result.dist_true[w, 2]
    lumped_hat = result.fault_hat[w, 0] / believed_mass_kg + result.dist_hat[w, 0]
    return {
        "fault_estimate_band": rel,
        "fault_estimate_first_within_s": first,
        "fault_estimate_rel_error_final": float(abs(f_hat[-1] - f_true[-1]) / abs(f_true[-1]))
        if len(f_true) and abs(f_true[-1]) > 1e-9 else None,
        "lumped_z_estimate_rms_error_m_s2": float(np.sqrt(np.mean(
            (lumped_hat - lumped_true) ** 2))) if len(lumped_true) else None,
    }
