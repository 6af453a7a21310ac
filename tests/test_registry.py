"""The controller registry: one entry per kind, each flying under its logged name."""

import dataclasses

import numpy as np
import pytest

from fosmc_link.control.fosmc.law import PRESETS, TUNED
from fosmc_link.control.frames import VehicleState
from fosmc_link.control.pd import PdController, PdGains
from fosmc_link.control.registry import (
    CONTROLLERS,
    SpecError,
    build_controller,
    controller_label,
    controller_settings,
    estimate_description,
)
from fosmc_link.control.smc import PRESETS as SMC_PRESETS
from fosmc_link.control.smc import SMC_ETA
from fosmc_link.control.trajectories import Hover


@pytest.mark.parametrize("spec, name, label", [
    ({"kind": "fosmc"}, "fosmc:tuned", ("fosmc", "tuned")),
    ({"kind": "fosmc", "preset": "tuned-beta0"}, "fosmc:tuned-beta0", ("fosmc", "tuned-beta0")),
    ({"kind": "smc"}, "smc:smc", ("smc", "smc")),
    ({"kind": "pid"}, "pid", ("pid", "default")),
    ({"kind": "pd"}, "pd", ("pd", "default")),
    ({}, "fosmc:tuned", ("fosmc", "tuned")),
])
def test_each_kind_builds_under_the_name_its_logs_use(spec, name, label):
    assert controller_label(spec) == label
    ctl = build_controller(spec, 250)
    assert ctl.name == name and ctl.dt_s == 1.0 / 250
    state = VehicleState(0.0, np.array([0.0, 0.0, 2.0]), np.zeros(3), np.zeros(3), np.zeros(3),
                         np.zeros(3))
    out = ctl.update(state, Hover((0.0, 0.0, 2.0)).update(0.0))
    # at rest on the reference, every controller asks for about the hover thrust
    assert out.u_demand[0] == pytest.approx(ctl.model.mass_kg * ctl.model.gravity_m_s2,
                                            rel=0.02)


def test_smc_is_the_classic_eta_sign_s_law():
    """smc: TUNED's surfaces and U_eq, alpha = beta = 0, eta = (3, 20, 20, 5), no
    adaptation, boundary layer or linear term: U = U_eq - eta*sign(s). The linear reaching
    term -k_s*s is the separate preset 'linear-reaching'."""
    gains = SMC_PRESETS["smc"]
    assert next(iter(SMC_PRESETS)) == "smc"  # the kind's default
    assert "smc" not in PRESETS  # one home: the smc kind, not a FOSMC preset
    linear = SMC_PRESETS["linear-reaching"]
    for ch, eta in zip(("z", "phi", "theta", "psi"), SMC_ETA, strict=True):
        g, t, lin = gains.channel(ch), TUNED.channel(ch), linear.channel(ch)
        assert (g.lam, g.alpha, g.beta, g.l_fault, g.l_dist) == (eta, 0.0, 0.0, 0.0, 0.0)
        assert (g.c, g.k, g.linear_gain) == (t.c, t.k, 0.0)
        assert g.boundary_layer == 0.0 and g.switching_limit == float("inf")
        assert t.linear_gain > 0 and lin.linear_gain == t.linear_gain
        assert dataclasses.replace(lin, linear_gain=0.0) == g  # nothing else differs


@pytest.mark.parametrize("spec, estimates", [
    ({"kind": "fosmc"}, True),
    ({"kind": "fosmc", "preset": "tuned-beta0"}, True),
    ({"kind": "fosmc", "preset": "paper"}, False),  # the paper gives no l_ij: l_11 = 0
    ({"kind": "fosmc", "gains": {"z.l_fault": 0.0}}, False),
    ({"kind": "smc"}, False),
    ({"kind": "smc", "preset": "linear-reaching"}, False),
    ({"kind": "smc", "gains": {"z.l_fault": 10.0}}, False),  # still held at its bound 0
    ({"kind": "smc", "gains": {"z.l_fault": 10.0, "z.estimate_limit": [5.0, 0.0]}},
     True),  # the gains decide, not the name
    ({"kind": "pid"}, False),
    ({"kind": "pd"}, False),
])
def test_whether_a_controller_estimates_the_thrust_fault(spec, estimates):
    settings = controller_settings(spec)
    assert settings.estimates_thrust_fault is estimates
    described = estimate_description(settings)  # the one statement the figures read too
    assert (described is not None and described["fault_hat"][0]["enabled"]) is estimates


def test_an_f1_estimate_bounded_at_zero_is_off():
    settings = controller_settings({"kind": "fosmc", "gains": {"z.estimate_limit": [0.0, 5.0]}})
    assert settings.estimates_thrust_fault is False


def test_settings_check_without_building():
    s = controller_settings({"kind": "pd", "gains": {"kp_att": 200.0},
                             "position": {"kp": 4.0}})
    assert s.gains == dataclasses.replace(PdGains(), kp_att=200.0) and s.position.kp == 4.0
    assert isinstance(build_controller(s, 250), PdController)
    with pytest.raises(SpecError, match="PD gain kd_z must be a finite number >= 0"):
        controller_settings({"kind": "pd", "gains": {"kd_z": -1.0}})
    with pytest.raises(SpecError, match="controller.preset must be one of "
                       "\\['linear-reaching', 'smc'\\]"):
        controller_settings({"kind": "smc", "preset": "tuned"})
    assert set(CONTROLLERS) == {"fosmc", "smc", "pid", "pd"}
