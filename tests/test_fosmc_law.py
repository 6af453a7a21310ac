"""The FOSMC law on its own: presets, Eq. 11-40 against the model, adaptation, guards."""

import math

import numpy as np
import pytest

from fosmc_link.control.base import NonFiniteStateError
from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.law import (
    CHANNELS,
    PRESETS,
    ChannelGains,
    FosmcLaw,
    preset,
)
from fosmc_link.control.frames import VehicleState
from fosmc_link.control.mixer import Mixer
from fosmc_link.control.model import QuadModel, paper_dynamics
from fosmc_link.control.smc import PRESETS as SMC_PRESETS
from fosmc_link.control.trajectories import Hover

MODEL = QuadModel.default()


def test_paper_preset_is_section_iv_exactly():
    p = preset("paper")
    assert [p.channel(c).c for c in CHANNELS] == [25, 2.5, 12, 14]
    assert [p.channel(c).k for c in CHANNELS] == [2, 80, 80, 0.5]
    for c in CHANNELS:
        ch = p.channel(c)
        assert (ch.lam, ch.alpha, ch.beta) == (0.002, 0.5, 0.4)
        # every option the tuned preset adds is off
        assert ch.linear_gain == 0 and ch.boundary_layer == 0
        assert ch.switching_limit == math.inf and ch.estimate_limit == (math.inf, math.inf)


def test_beta0_and_smc_presets_are_the_same_law_reconfigured():
    assert all(preset("tuned-beta0").channel(c).beta == 0 for c in CHANNELS)
    smc = SMC_PRESETS["smc"]  # the smc kind's gains: the same law, reconfigured
    for c in CHANNELS:
        ch = smc.channel(c)
        assert ch.alpha == 0 and ch.beta == 0 and ch.l_fault == 0 and ch.l_dist == 0
    assert set(PRESETS) >= {"paper", "tuned", "paper-beta0", "tuned-beta0"}


HOVER_REF = ((2.0, 0.0, 0.0, 0.0), (0.0,) * 4, (0.0,) * 4)  # z, phi, theta, psi; rates; accels


def step(law, y, y_rate=(0.0,) * 4, ref=HOVER_REF, omega_sum=0.0):
    """law.step on the hover reference: (u, s, e1, switching) as arrays."""
    out = law.step([float(v) for v in y], [float(v) for v in y_rate], *ref, float(omega_sum))
    return tuple(np.array(v) for v in out)


def test_equivalent_control_makes_sdot_zero_on_the_model():
    """With lambda = l = 0, U of Eq. 37-40 applied to Eq. 9-10 gives ds/dt = 0 per channel."""
    gains = preset("paper").with_overrides({"lam": 0.0})
    law = FosmcLaw(MODEL, gains, 0.004)
    x = np.array([0.1, -0.2, 1.7, 0.05, -0.04, 0.3, 0.2, 0.1, -0.3, 0.4, -0.2, 0.1])
    ref = ((2.0, 0.01, 0.02, 0.25), (0.0,) * 4, (0.0,) * 4)
    omega = np.full(4, 203.0)
    for _ in range(30):  # the gyroscopic term uses Omega: iterate to the consistent speeds
        law.reset()
        u, *_ = step(law, x[[2, 3, 4, 5]], x[[8, 9, 10, 11]], ref,
                     -omega[0] + omega[1] - omega[2] + omega[3])
        omega_sq = Mixer(MODEL).omega_sq(u)
        omega = np.sqrt(omega_sq)
    assert np.all(omega_sq > 0)
    dx = paper_dynamics(MODEL, x, np.sqrt(omega_sq))
    ck = np.array([gains.channel(c).c + gains.channel(c).k for c in CHANNELS])
    sdot = dx[[8, 9, 10, 11]] + ck * x[[8, 9, 10, 11]]  # e1'' + (c+k) e1' with static refs
    np.testing.assert_allclose(sdot, 0.0, atol=1e-9)


def test_adaptive_estimates_integrate_their_rates():
    g = preset("tuned").with_overrides({"estimate_limit": [1e9, 1e9]})
    law = FosmcLaw(MODEL, g, 0.01)
    _, s, e, _ = step(law, (1.9, 0.0, 0.0, 0.0))  # 10 cm low: s_z < 0
    s_z = s[0]
    assert e[0] == pytest.approx(-0.1)
    assert s_z == pytest.approx(-0.1 * (g.z.c + g.z.k))
    assert law.fault_hat_values[0] == pytest.approx(0.01 * g.z.l_fault * s_z)  # cos = 1
    assert law.dist_hat_values[0] == pytest.approx(0.01 * g.z.l_dist * s_z)
    assert law.fault_hat_values[0] < 0  # a thrust deficit is believed: U_1 will rise


def test_estimates_stay_within_their_limits():
    """The projection: a large, lasting error drives each estimate to its bound, no further."""
    g = preset("tuned")
    law = FosmcLaw(MODEL, g, 0.004)
    for _ in range(2000):
        step(law, (1.0, 0.3, -0.3, 0.3))  # 1 m low, every angle off: s > 0 or < 0 for good
    for i, name in enumerate(CHANNELS):
        f_lim, d_lim = g.channel(name).estimate_limit
        assert abs(law.fault_hat_values[i]) <= f_lim
        assert abs(law.dist_hat_values[i]) == pytest.approx(d_lim)  # l_dist > 0 everywhere


def test_switching_term_is_limited_and_adds_the_linear_gain():
    g = preset("tuned")
    law = FosmcLaw(MODEL, g, 0.004)
    _, s, _, switching = step(law, (1.0, 0.3, -0.3, 0.3))  # the first D^beta is h^-beta
    for i, name in enumerate(CHANNELS):
        ch = g.channel(name)
        assert switching[i] == pytest.approx(math.copysign(ch.switching_limit, s[i])
                                             + ch.linear_gain * s[i])


def test_low_altitude_raises_thrust_and_signs_of_each_channel():
    law = FosmcLaw(MODEL, preset("tuned"), 0.004)
    hover = step(law, (2.0, 0, 0, 0))[0]
    law.reset()
    low = step(law, (1.9, 0, 0, 0))[0]
    assert low[0] > hover[0]
    for axis in (1, 2, 3):
        law.reset()
        y = np.zeros(4)
        y[0] = 2.0
        y[axis] = 0.1  # angle above its reference: the torque must push back
        assert step(law, y)[0][axis] < 0


def test_channels_with_different_betas_get_their_own_operator():
    """One fractional operator per distinct beta; beta = 0 is the integer-order law, whose
    D^0 sign(s) is sign(s) itself."""
    g = SMC_PRESETS["smc"].with_overrides({"phi.beta": 0.4, "phi.alpha": 0.5})
    law = FosmcLaw(MODEL, g, 0.004)
    _, s, _, switching = step(law, (1.9, 0.05, 0.0, 0.1))
    for i, ch in ((0, g.z), (3, g.psi)):
        assert switching[i] == pytest.approx(ch.lam * math.copysign(1.0, s[i])
                                             + ch.linear_gain * s[i])
    # the first sample's D^beta of sign(s) is h^-beta sign(s)
    assert s[1] > 0
    assert switching[1] == pytest.approx(g.phi.lam * s[1] ** 0.5 * 0.004 ** -0.4
                                         + g.phi.linear_gain * s[1])
    assert switching[2] == 0.0  # s = 0: sign(0) = 0


def test_cos_phi_cos_theta_near_zero_stays_finite():
    law = FosmcLaw(MODEL, preset("tuned"), 0.004)
    u = step(law, (2.0, math.pi / 2 - 1e-12, 0.0, 0.0))[0]
    assert np.all(np.isfinite(u))
    assert u[0] <= MODEL.mass_kg / 0.1 * 30  # bounded by the 0.1 floor on cos*cos


def test_nan_state_raises_before_any_state_changes():
    ctl = FosmcController(MODEL, preset("tuned"), 0.004)
    good = VehicleState(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    ctl.update(good, Hover((0, 0, 0)).update(0.0))
    before = (list(ctl.law.fault_hat_values), list(ctl.law.dist_hat_values),
              ctl.position.integral.copy())
    bad = VehicleState(0.004, np.array([np.nan, 0, 0]), np.zeros(3), np.zeros(3), np.zeros(3),
                       np.zeros(3))
    with pytest.raises(NonFiniteStateError, match="non-finite"):
        ctl.update(bad, Hover((0, 0, 0)).update(0.004))
    after = (ctl.law.fault_hat_values, ctl.law.dist_hat_values, ctl.position.integral)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [dict(alpha=1.0), dict(beta=-0.1), dict(lam=float("nan")),
                                 dict(c=0.0, k=0.0), dict(l_dist=-1.0)])
def test_bad_gains_are_rejected(bad):
    base = dict(c=1.0, k=1.0, lam=1.0, alpha=0.5, beta=0.4, l_fault=0.0, l_dist=0.0)
    with pytest.raises(ValueError):
        ChannelGains(**{**base, **bad})


def test_overrides_name_the_bad_key():
    with pytest.raises(ValueError, match="unknown gain 'lamda'"):
        preset("tuned").with_overrides({"lamda": 1.0})
    with pytest.raises(ValueError, match="unknown channel 'yaw'"):
        preset("tuned").with_overrides({"yaw.lam": 1.0})
    with pytest.raises(ValueError, match="unknown FOSMC preset 'best'"):
        preset("best")
    assert preset("tuned").with_overrides({"phi.lam": 7.0}).phi.lam == 7.0
