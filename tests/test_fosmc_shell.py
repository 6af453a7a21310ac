"""The shell both FOSMC controllers share (fosmc/shell.py), and what the fault-tolerant
one keeps of it when yaw is held again."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.estimates import describe_estimates
from fosmc_link.control.fosmc.ft_controller import FtController
from fosmc_link.control.fosmc.ft_effectiveness import EffectivenessEstimator
from fosmc_link.control.fosmc.ft_gains import FT, FtGains
from fosmc_link.control.fosmc.law import FosmcLaw
from fosmc_link.control.fosmc.shell import FosmcShell
from fosmc_link.control.model import QuadModel
from fosmc_link.control.registry import build_controller

MODEL = QuadModel.default()
DT = 1.0 / 250.0


@pytest.mark.parametrize("cls", [FosmcController, FtController])
def test_both_controllers_take_update_and_the_output_layout_from_the_shell(cls):
    assert issubclass(cls, FosmcShell)
    for name in ("update", "last_output_values", "estimate_description", "track", "keep"):
        assert name not in vars(cls), name


def test_the_fault_tolerant_estimate_description_is_its_laws():
    c = build_controller({"kind": "fosmc", "preset": "ft"}, 250)
    assert c.estimate_description() == describe_estimates(FT.law, MODEL)


def _law_inputs(rng: np.random.Generator) -> tuple:
    return (list(rng.uniform(-0.2, 0.2, 4)), list(rng.uniform(-0.5, 0.5, 4)),
            tuple(rng.uniform(-0.2, 0.2, 4)), tuple(rng.uniform(-0.5, 0.5, 4)),
            tuple(rng.uniform(-1.0, 1.0, 4)), float(rng.uniform(-50.0, 50.0)))


@pytest.mark.parametrize("method", ["soe", "full"])
def test_holding_yaw_again_resets_the_law_in_place_as_a_fresh_one_but_for_z(method):
    """The law the controller restarts is the same object, and from then on steps as a new
    law given the z channel's estimates would, to the bit (fractional memory included)."""
    gains = FT.law.with_overrides({"fractional_method": method})
    c = FtController(MODEL, FtGains(law=gains), DT)
    rng = np.random.default_rng(11)
    law = c.law
    for _ in range(1100):  # past the SOE's absorb blocks and the full memory's first growth
        law.step(*_law_inputs(rng))
    fault, dist = list(law.fault_hat_values), list(law.dist_hat_values)
    c._restart_attitude_law()
    assert c.law is law
    assert law.fault_hat_values == [fault[0], 0.0, 0.0, 0.0]
    assert law.dist_hat_values == [dist[0], 0.0, 0.0, 0.0]
    fresh = FosmcLaw(MODEL, gains, DT)
    fresh.hold_estimates(fault, dist, (0,))
    for _ in range(300):
        inputs = _law_inputs(rng)
        assert law.step(*inputs) == fresh.step(*inputs)
        assert law.fault_hat_values == fresh.fault_hat_values
        assert law.dist_hat_values == fresh.dist_hat_values


def test_the_gyroscopic_rotor_speed_sum_follows_eta_as_it_is_read():
    """rotor_speed_sum keeps sqrt(eta_i) beside eta: after every read it is the sum for
    the eta just read, and after a reset for healthy rotors."""
    est = EffectivenessEstimator(MODEL, DT, FT.effectiveness_filter_s)
    cmd = [0.8, 0.6, 0.7, 0.5]
    rng = np.random.default_rng(5)
    state = (0.0,) * 16
    est.update(state, None)
    changed = 0
    for k in range(1, 60):
        state = (k * DT, *rng.uniform(-0.3, 0.3, 15).tolist())
        before = list(est.eta)
        eta = est.update(state, cmd)
        changed += eta != before
        want = MODEL.omega_max_rad_s * (-math.sqrt(eta[0]) * cmd[0] + math.sqrt(eta[1]) * cmd[1]
                                        - math.sqrt(eta[2]) * cmd[2]
                                        + math.sqrt(eta[3]) * cmd[3])
        assert est.rotor_speed_sum(cmd) == want
    assert changed > 30
    est.reset()
    assert est.rotor_speed_sum(cmd) == MODEL.omega_max_rad_s * (-0.8 + 0.6 - 0.7 + 0.5)
