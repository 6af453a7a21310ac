"""Tests of fosmc_link.control.fosmc.fractional and soe_fit: GL accuracy, SOE accuracy, Lemma 3.1,
Eq. 32, validation.

Error metric used for SoeGL against the exact GL sum (stated once, used everywhere):

    err_n = |D_soe,n - D_ref,n| / (h^-beta * sum_k b_k |Delta f_{n-k}|),

i.e. relative to the sum of the absolute terms of the GL sum at the same sample n. For a
constant input this is the pointwise relative error; it never uses a maximum over the
record, so late, small outputs are held to the same relative standard as early, large ones.
The reference D_ref is the exact GL sum, computed as a linear (zero-padded) FFT convolution
of b_k with the increments in float64.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from patience import patience_s
from scipy import integrate, special
from scipy.signal import fftconvolve

from fosmc_link.control.fosmc.fractional import (
    FullMemoryGL,
    SoeGL,
    fractional_derivative,
    gl_increment_weights,
)

LONG_RECORD = 1_800_000
SOE_LIMIT = 1e-6


def gl_reference(beta: float, step_s: float, values: np.ndarray) -> tuple[np.ndarray, ...]:
    """Exact GL sum D_ref (n, C), its absolute-term sum (n, C), and the mask of samples
    before the first nonzero increment (where D is exactly 0)."""
    count = values.shape[0]
    weights = gl_increment_weights(beta, count)
    increments = np.diff(values, axis=0, prepend=np.zeros((1, values.shape[1])))
    both = np.concatenate([increments, np.abs(increments)], axis=1)
    conv = fftconvolve(weights[:, None], both, axes=0)[:count] * step_s**-beta
    channels = values.shape[1]
    silent = np.cumsum(np.abs(increments), axis=0) == 0.0
    return conv[:, :channels], conv[:, channels:], silent


def soe_error(beta: float, step_s: float, values: np.ndarray, output: np.ndarray) -> np.ndarray:
    """Max over the record of err_n (see module docstring), one number per channel."""
    reference, scale, silent = gl_reference(beta, step_s, values)
    assert np.all(output[silent] == 0.0)
    err = np.abs(output - reference) / np.where(silent, 1.0, scale)
    return np.where(silent, 0.0, err).max(axis=0)


def make_signals(step_s: float, count: int) -> np.ndarray:
    """Constant, switching sign (3.3 periods over the record), smooth multi-scale signal."""
    t = np.arange(count) * step_s
    duration = count * step_s
    constant = np.ones(count)
    switching = np.sign(np.sin(2.0 * np.pi * t / (duration / 3.3)))
    smooth = 0.3 + np.sin(2.0 * np.pi * t / 7.7) + 0.5 * np.sin(2.0 * np.pi * t / (duration / 2.1))
    return np.stack([constant, switching, smooth], axis=1)


# --------------------------------------------------------------------------------------------
# Weights and closed forms
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("beta", [0.0, 0.1, 0.4, 0.9])
def test_weights_match_gamma_ratio(beta: float) -> None:
    count = 40_000  # crosses the recurrence / poch boundary at 16384
    weights = gl_increment_weights(beta, count)
    lags = np.array([0, 1, 2, 10, 1000, 16383, 16384, 16385, 39_999])
    log_exact = (
        special.gammaln(lags + 1 - beta) - special.gammaln(1 - beta) - special.gammaln(lags + 1.0)
    )
    assert np.max(np.abs(weights[lags] / np.exp(log_exact) - 1.0)) < 1e-10
    ratio = weights[1:] / weights[:-1]
    expected = (np.arange(1, count) - beta) / np.arange(1, count)
    assert np.max(np.abs(ratio / expected - 1.0)) < 1e-13
    assert weights[0] == 1.0


def sin_reference(beta: float, t: float) -> float:
    """D^beta sin at t = (1/Gamma(1-beta)) int_0^t cos(tau) (t - tau)^-beta dtau (sin 0 = 0)."""
    value, _ = integrate.quad(
        np.cos, 0.0, t, weight="alg", wvar=(0.0, -beta), epsabs=1e-13, epsrel=1e-12
    )
    return value / special.gamma(1.0 - beta)


@pytest.mark.parametrize("beta", [0.2, 0.4, 0.7])
def test_full_gl_closed_forms_first_order(beta: float) -> None:
    errors: dict[tuple[float, float], np.ndarray] = {}
    for step_s in (1e-3, 5e-4):
        operator = FullMemoryGL(beta, step_s, channels=3)
        marks = {round(1.0 / step_s): 1.0, round(2.0 / step_s): 2.0}
        for n in range(max(marks) + 1):
            t = n * step_s
            out = operator.step(np.array([1.0, t, math.sin(t)]))
            if n in marks:
                when = marks[n]
                exact = np.array(
                    [
                        when**-beta / special.gamma(1 - beta),
                        when ** (1 - beta) / special.gamma(2 - beta),
                        sin_reference(beta, when),
                    ]
                )
                errors[(step_s, when)] = out - exact
                # first order: |error| <= 0.5 h (1/s) for these O(1) signals
                assert np.all(np.abs(out - exact) <= 0.5 * step_s)
    for when in (1.0, 2.0):
        ratio = np.abs(errors[(1e-3, when)]) / np.abs(errors[(5e-4, when)])
        assert np.all((ratio > 1.6) & (ratio < 2.4)), (beta, when, ratio)


# --------------------------------------------------------------------------------------------
# SoeGL against the exact GL sum
# --------------------------------------------------------------------------------------------


def test_soe_step_long_record_matches_exact_sum() -> None:
    """1.8e6 calls of SoeGL.step (h = 1 ms, 30 min) against the exact GL sum."""
    beta, step_s = 0.4, 1e-3
    values = make_signals(step_s, LONG_RECORD)
    operator = SoeGL(beta, step_s, channels=3)
    output = np.empty_like(values)
    step = operator.step
    for n in range(LONG_RECORD):
        output[n] = step(values[n])
    assert operator.n_steps == LONG_RECORD
    err = soe_error(beta, step_s, values, output)
    print(f"beta={beta} h={step_s} step(): err per channel {err}")
    assert np.all(err <= SOE_LIMIT)


@pytest.mark.parametrize("step_s", [2.5e-4, 1e-3, 1e-2])
@pytest.mark.parametrize("beta", [0.1, 0.4, 0.9])
def test_soe_run_long_record_matches_exact_sum(beta: float, step_s: float) -> None:
    values = make_signals(step_s, LONG_RECORD)
    operator = SoeGL(beta, step_s, channels=3)
    output = operator.run(values)
    err = soe_error(beta, step_s, values, output)
    print(f"beta={beta} h={step_s} run(): err per channel {err}")
    assert np.all(err <= SOE_LIMIT)


def test_run_equals_repeated_step() -> None:
    rng = np.random.default_rng(7)
    count = 5_000
    values = np.cumsum(rng.normal(size=(count, 4)), axis=0) + rng.normal(size=(count, 4))
    stepped = SoeGL(0.55, 2e-3, channels=4)
    batched = SoeGL(0.55, 2e-3, channels=4)
    by_step = np.array([stepped.step(v) for v in values])
    by_run = np.concatenate([batched.run(values[:1234]), batched.run(values[1234:])])
    _, scale, _ = gl_reference(0.55, 2e-3, values)
    assert np.max(np.abs(by_run - by_step) / scale) < 1e-13
    assert batched.n_steps == stepped.n_steps == count
    # same state afterwards: continuing either way gives the same numbers
    tail = rng.normal(size=(100, 4))
    after_step = np.array([stepped.step(v) for v in tail])
    after_run = np.array([batched.step(v) for v in tail])
    assert np.max(np.abs(after_run - after_step)) < 1e-12 * np.max(np.abs(after_step))


def test_soe_kernel_fit_tolerance_and_size() -> None:
    """At the default tolerance and horizon the fit succeeds for every beta in (0, 1): a
    mission's check accepts any such beta without fitting, so the flight's fit must not
    fail."""
    for beta in (1e-6, 1e-3, *np.linspace(0.01, 0.99, 50), 0.999, 1.0 - 1e-6):
        operator = SoeGL(float(beta), 1e-3)
        assert operator.kernel_rel_error <= 1e-8
        assert 20 <= operator.n_exponentials <= 60
        assert operator.exact_lags == 32


def test_the_shipped_kernels_are_fits_that_meet_their_tolerance() -> None:
    """control/fosmc/kernels.py (written by `python -m fosmc_link.control.fosmc.soe_fit
    --write-kernels`) holds a fresh fit's numbers for every key of SHIPPED_KERNELS, each
    within its rel_tol of the exact weights, and SoeGL uses them."""
    from fosmc_link.control.fosmc import soe_fit
    from fosmc_link.control.fosmc.kernels import KERNELS

    assert sorted(KERNELS) == sorted(soe_fit.SHIPPED_KERNELS)
    for (beta, rel_tol, max_steps), (decay, weight, error) in KERNELS.items():
        fresh = soe_fit._fit_soe_kernel(beta, rel_tol, max_steps)
        np.testing.assert_allclose(decay, fresh.decay, rtol=1e-13, atol=0.0)
        np.testing.assert_allclose(weight, fresh.weight, rtol=1e-11, atol=0.0)
        lags = soe_fit._check_lags(max_steps)
        exact = soe_fit._weights_at(beta, lags)
        measured = np.max(np.abs(soe_fit._soe_values(np.array(decay), np.array(weight), lags)
                                 / exact - 1.0))
        assert measured <= rel_tol and measured == pytest.approx(error, rel=1e-6)
        operator = SoeGL(beta, 1e-3, rel_tol=rel_tol, max_steps=max_steps)
        assert operator.kernel_rel_error == error


def test_every_preset_flies_on_a_shipped_kernel_without_scipy() -> None:
    """Each FOSMC preset's beta is shipped, so a controller process never imports scipy
    (checked in a new interpreter: the tuned preset built and stepped)."""
    import subprocess
    import sys

    from fosmc_link.control.fosmc import soe_fit
    from fosmc_link.control.fosmc.law import PRESETS

    betas = {g.channel(n).beta for g in PRESETS.values() for n in ("z", "phi", "theta", "psi")}
    assert {b for b in betas if b > 0} <= {k[0] for k in soe_fit.SHIPPED_KERNELS}
    code = ("import sys\n"
            "from fosmc_link.control.registry import build_controller\n"
            "from fosmc_link.control.frames import state_values_from_truth\n"
            "from fosmc_link.control.trajectories import make_trajectory\n"
            "c = build_controller({'kind': 'fosmc', 'preset': 'tuned'}, 250)\n"
            "c.reset()\n"
            "ref = make_trajectory('hover', position_m=[0.0, 0.0, 2.0]).values(0.0)\n"
            "v = state_values_from_truth(0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), "
            "(1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))\n"
            "for _ in range(40):\n"
            "    c.command_values(v, ref)\n"
            "assert 'scipy' not in sys.modules, sorted(m for m in sys.modules if 'scipy' in m)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=patience_s(60))
    assert proc.returncode == 0, proc.stderr


def test_soe_beyond_max_steps_keeps_working() -> None:
    """Constant input, so D_n = h^-beta b_n exactly; fit horizon 10_000 steps, run 100_000."""
    beta, step_s = 0.4, 1e-3
    operator = SoeGL(beta, step_s, max_steps=10_000)
    output = operator.run(np.ones(100_000))[:, 0]
    exact = gl_increment_weights(beta, 100_000) * step_s**-beta
    rel = np.abs(output / exact - 1.0)
    assert np.all(np.isfinite(output)) and np.all(output > 0.0)
    assert rel[:30_000].max() <= 1e-8  # documented: within rel_tol up to 3 * max_steps
    assert rel[-1] <= 1e-4  # documented: ~5e-6 at 10 * max_steps


def test_long_memory_fade_constant_sign() -> None:
    """D^beta of a constant sign input at t = 1800 s versus 1 s, beta = 0.4, h = 10 ms.

    The continuous ratio is 1800^-0.4 (about 1/20). GL at h = 10 ms carries its own O(h)
    error, b_n = n^-beta / Gamma(1-beta) (1 - beta (1-beta) / (2 n) + O(n^-2)), which is 1.2e-3
    at t = 1 s (n = 100); so the 1e-4 check is made against the exact GL ratio and against the
    continuous ratio corrected by that first-order term, and the raw ratio is shown to be 1/20.
    """
    beta, step_s = 0.4, 1e-2
    operator = SoeGL(beta, step_s)
    output = operator.run(np.ones(180_001))[:, 0]
    assert operator.n_steps == 180_001
    ratio = output[180_000] / output[100]
    weights = gl_increment_weights(beta, 180_001)
    assert abs(ratio / (weights[180_000] / weights[100]) - 1.0) <= 1e-4
    first_order = (1 - beta * (1 - beta) / (2 * 180_000)) / (1 - beta * (1 - beta) / (2 * 100))
    assert abs(ratio / (1800.0**-beta * first_order) - 1.0) <= 1e-4
    assert abs(ratio / 1800.0**-beta - 1.0) <= 2e-3
    assert abs(ratio * 20.0 - 1.0) <= 2e-3


# --------------------------------------------------------------------------------------------
# Paper facts: Lemma 3.1 and the Eq. 32 reaching time
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["full", "soe"])
@pytest.mark.parametrize("beta", [0.1, 0.4, 0.9])
def test_lemma_3_1_sign_preserved(method: str, beta: float) -> None:
    step_s = 1e-3
    zeta = np.sin(np.arange(20_001) * step_s)  # 6 switches in 20 s
    signs = np.sign(zeta)
    operator = fractional_derivative(beta, step_s, method=method)
    output = np.array([operator.step(float(s))[0] for s in signs])
    nonzero = zeta != 0.0
    assert np.count_nonzero(np.diff(signs[nonzero])) == 6
    assert np.all(np.sign(output[nonzero]) == signs[nonzero])
    after_switch = np.nonzero(np.diff(signs) != 0)[0] + 1
    assert np.all(np.sign(output[after_switch]) == signs[after_switch])


@pytest.mark.parametrize("method", ["full", "soe"])
def test_eq32_reaching_time(method: str) -> None:
    alpha, beta, gain, s0, step_s = 0.5, 0.4, 2.0, 1.0, 1e-4
    t_reach = (
        abs(s0) ** (1 - alpha) * (1 - beta) * special.gamma(1 - beta) / (gain * (1 - alpha))
    ) ** (1 / (1 - beta))
    assert abs(t_reach - 0.828902) < 1e-6
    operator = fractional_derivative(beta, step_s, method=method)
    s, n = s0, 0
    while s > 0.0 and n < 20_000:
        d_sign = operator.step(float(np.sign(s)))[0]
        s -= step_s * gain * abs(s) ** alpha * d_sign
        n += 1
    assert abs(n * step_s / t_reach - 1.0) <= 0.01


# --------------------------------------------------------------------------------------------
# beta = 0, validation, reset, factory
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [FullMemoryGL, SoeGL])
def test_beta_zero_is_identity(cls: type) -> None:
    values = np.random.default_rng(3).normal(size=(500, 2)) * 1e3
    operator = cls(0.0, 1e-3, channels=2)
    output = np.array([operator.step(v) for v in values])
    assert np.array_equal(output, values)
    assert operator.n_steps == 500
    if cls is SoeGL:
        assert operator.n_exponentials == 0
        assert np.array_equal(SoeGL(0.0, 1e-3, channels=2).run(values), values)


@pytest.mark.parametrize("cls", [FullMemoryGL, SoeGL])
def test_bad_construction_raises(cls: type) -> None:
    for beta in (-0.1, 1.0, 1.5, math.nan, math.inf, "half"):
        with pytest.raises(ValueError, match="beta"):
            cls(beta, 1e-3)
    for step_s in (0.0, -1e-3, math.inf, math.nan, None):
        with pytest.raises(ValueError, match="step_s"):
            cls(0.4, step_s)
    for channels in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="channels"):
            cls(0.4, 1e-3, channels)


def test_bad_soe_options_and_method_raise() -> None:
    with pytest.raises(ValueError, match="rel_tol"):
        SoeGL(0.4, 1e-3, rel_tol=0.0)
    with pytest.raises(ValueError, match="max_steps"):
        SoeGL(0.4, 1e-3, max_steps=0)
    with pytest.raises(ValueError, match="rel_tol"):  # below the float64 floor at 1e10 steps
        SoeGL(0.4, 1e-3, rel_tol=1e-14, max_steps=10_000_000_000)
    with pytest.raises(ValueError, match="method"):
        fractional_derivative(0.4, 1e-3, method="fft")
    with pytest.raises(ValueError, match="n must"):
        gl_increment_weights(0.4, -1)


@pytest.mark.parametrize("cls", [FullMemoryGL, SoeGL])
def test_bad_values_raise_without_touching_state(cls: type) -> None:
    operator = cls(0.6, 1e-3, channels=3)
    twin = cls(0.6, 1e-3, channels=3)
    good = np.array([0.5, -1.0, 2.0])
    operator.step(good)
    twin.step(good)
    bad_values = [
        np.array([1.0, 2.0]),
        np.ones((3, 1)),
        1.0,
        np.array([1.0, math.nan, 0.0]),
        np.array([math.inf, 0.0, 0.0]),
        "abc",
        None,
    ]
    for bad in bad_values:
        with pytest.raises(ValueError, match=r"shape|finite|value"):
            operator.step(bad)
    assert operator.n_steps == 1
    for n in range(100):
        value = good * math.cos(0.1 * n)
        assert np.array_equal(operator.step(value), twin.step(value))
    single = cls(0.6, 1e-3)
    for bad in (math.nan, -math.inf, np.array([1.0, 2.0])):
        with pytest.raises(ValueError):
            single.step(bad)
    assert single.n_steps == 0
    assert single.step(1.0).shape == (1,)
    assert single.step(np.array([1.0])).shape == (1,)


@pytest.mark.parametrize("cls", [FullMemoryGL, SoeGL])
@pytest.mark.parametrize("beta", [0.0, 0.5, 0.9])
def test_step_floats_equals_step(cls: type, beta: float) -> None:
    """The control law's float path gives step()'s numbers exactly, across SoeGL's block
    absorptions (1,000 steps), and rejects bad input without changing the state."""
    a, b = cls(beta, 4e-3, channels=4), cls(beta, 4e-3, channels=4)
    rng = np.random.default_rng(7)
    for _ in range(1000):
        v = rng.uniform(-1.0, 1.0, 4).tolist()
        out = b.step_floats(v)
        assert type(out) is list and all(type(x) is float for x in out)
        assert out == a.step(np.array(v)).tolist()
    for bad in ([1.0, 2.0, 3.0], [0.0, math.nan, 0.0, 0.0], [math.inf, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, "x"], None):
        with pytest.raises(ValueError, match="4 finite floats"):
            b.step_floats(bad)  # type: ignore[arg-type]
    assert b.n_steps == a.n_steps == 1000
    v = [0.25, -0.5, 0.75, 1.0]
    assert b.step_floats(v) == a.step(np.array(v)).tolist()


def test_soe_run_rejects_bad_batches_without_touching_state() -> None:
    operator = SoeGL(0.3, 1e-3, channels=2)
    values = np.ones((50, 2))
    values[40, 1] = math.nan
    with pytest.raises(ValueError, match="finite"):
        operator.run(values)
    with pytest.raises(ValueError, match="shape"):
        operator.run(np.ones((50, 3)))
    assert operator.n_steps == 0
    np.testing.assert_array_equal(operator.run(np.ones((3, 2)))[0], 1e-3**-0.3 * np.ones(2))


@pytest.mark.parametrize("method", ["full", "soe"])
def test_reset_restarts_memory(method: str) -> None:
    operator = fractional_derivative(0.4, 1e-3, channels=2, method=method)
    first = np.array([operator.step(np.array([1.0, -2.0])) for _ in range(200)])
    operator.reset()
    assert operator.n_steps == 0
    again = np.array([operator.step(np.array([1.0, -2.0])) for _ in range(200)])
    assert np.array_equal(first, again)
    assert first[0, 0] == pytest.approx(1e-3**-0.4, rel=1e-15)


def test_factory_types() -> None:
    assert isinstance(fractional_derivative(0.4, 1e-3), SoeGL)
    assert isinstance(fractional_derivative(0.4, 1e-3, 2, method="full"), FullMemoryGL)
