"""The wind-driven Dryden turbulence against its closed forms (MIL-F-8785C low altitude)."""

import math

import numpy as np
import pytest

from sitl.turbulence import (
    FT_M,
    MIN_ALTITUDE_M,
    MIN_REFERENCE_SPEED_M_S,
    DrydenTurbulence,
    TurbulenceSettings,
    autocorrelation,
    low_altitude_scales,
)


def test_low_altitude_scales_follow_mil_f_8785c():
    """At 100 ft and W20 = 10 m/s: L_w = 100 ft, L_u = 100 / (0.177 + 0.0823)^1.2 ft,
    sigma_w = 1 m/s, sigma_u = 1 / (0.2593)^0.4 m/s."""
    s = low_altitude_scales(100 * FT_M, 10.0)
    k = 0.177 + 0.000823 * 100
    assert s.length_m[2] == pytest.approx(100 * FT_M)
    assert s.length_m[0] == s.length_m[1] == pytest.approx(100 / k**1.2 * FT_M)
    assert s.sigma_m_s[2] == pytest.approx(1.0)
    assert s.sigma_m_s[0] == s.sigma_m_s[1] == pytest.approx(1.0 / k**0.4)
    # below 10 ft the model holds at 10 ft
    assert low_altitude_scales(0.5, 10.0) == low_altitude_scales(MIN_ALTITUDE_M, 10.0)
    with pytest.raises(ValueError, match="altitude_m must be in"):
        low_altitude_scales(400.0, 10.0)
    with pytest.raises(ValueError, match="wind_at_20ft_m_s"):
        low_altitude_scales(10.0, -1.0)


def _series(dt_s: float, n: int, seed: int = 3) -> tuple[DrydenTurbulence, np.ndarray]:
    d = DrydenTurbulence((6.0, 8.0, 0.0), 5.0, 2.0, dt_s, seed)
    return d, d.components(n)


# V = 10 m/s at 10 ft: T_u = T_v = 2.3 s, T_w = 0.30 s. The sampling is exact at any dt, so
# dt = 0.05 s and 10^6 samples (5e4 s) span 20,000 T_u: the standard error of a sample
# variance is sqrt(2 T / 5e4 s) = 1 % of sigma^2 for u, less for v and w.
DT_S = 0.05
N = 1_000_000


def test_each_component_has_the_variance_sigma_squared():
    d, y = _series(DT_S, N)
    assert d.reference_speed_m_s == 10.0
    assert d.time_constants_s[2] == pytest.approx(MIN_ALTITUDE_M / 10.0)
    for c in range(3):
        var = float(np.mean(y[:, c] ** 2))
        assert var == pytest.approx(d.scales.sigma_m_s[c] ** 2, rel=0.05), c


@pytest.mark.parametrize("component", [0, 1, 2])
def test_autocorrelation_has_the_dryden_shape(component):
    """u: sigma^2 e^(-tau/T); v, w: sigma^2 e^(-tau/T) (1 - tau/(2T)), which crosses zero
    at tau = 2T; normalised, within 0.05 at every lag (sampling error about 0.01)."""
    d, y = _series(DT_S, N)
    t, sigma = d.time_constants_s[component], d.scales.sigma_m_s[component]
    x = y[:, component]
    for lag_t in (0.25, 0.5, 1.0, 2.0, 3.0):
        k = round(lag_t * t / DT_S)
        measured = float(np.mean(x[:-k] * x[k:])) / sigma**2
        expected = float(autocorrelation(component, sigma, t, k * DT_S)) / sigma**2
        assert measured == pytest.approx(expected, abs=0.05), (component, lag_t)
    if component:  # the lateral/vertical shape goes negative past 2T, the u shape never
        k = round(3.0 * t / DT_S)
        assert float(np.mean(x[:-k] * x[k:])) < 0


def test_psd_matches_the_closed_form():
    """Welch's PSD of u and w against MIL-F-8785C's one-sided Phi(omega), converted to
    per hertz (2 pi Phi), within 20 % at frequencies inside the band (the estimate's
    scatter is about 5 %)."""
    from scipy.signal import welch

    d, y = _series(DT_S, N)
    f, p = welch(y, fs=1.0 / DT_S, nperseg=4096, axis=0)
    v = d.reference_speed_m_s
    for c, (length, sigma) in enumerate(zip(d.scales.length_m, d.scales.sigma_m_s,
                                            strict=True)):
        if c == 1:
            continue  # v has the same form as w
        for f_hz in (0.02, 0.1, 0.5):
            i = int(np.argmin(np.abs(f - f_hz)))
            x = length * 2 * math.pi * f[i] / v
            if c == 0:
                phi = sigma**2 * 2 * length / (math.pi * v) / (1 + x**2)
            else:
                phi = sigma**2 * length / (math.pi * v) * (1 + 3 * x**2) / (1 + x**2) ** 2
            assert p[i, c] == pytest.approx(2 * math.pi * phi, rel=0.2), (c, f_hz)


def test_starts_stationary():
    """No start-up transient: the first sample across 2000 seeds already has variance
    sigma^2 (standard error 3 %)."""
    d = DrydenTurbulence((5.0, 0.0, 0.0), 5.0, 2.0, 0.001, 0)
    first = []
    for seed in range(2000):
        d.seed = seed
        d.restart()
        first.append(d.components(1)[0])
    first = np.array(first)
    sigma = low_altitude_scales(2.0, 5.0).sigma_m_s
    np.testing.assert_allclose(first.var(axis=0), np.square(sigma), rtol=0.12)


def test_deterministic_and_seeded():
    a = DrydenTurbulence((5.0, 0.0, 0.0), 5.0, 2.0, 0.001, 1)
    b = DrydenTurbulence((5.0, 0.0, 0.0), 5.0, 2.0, 0.001, 1)
    whole = a.take(5000)
    pieces = b.take(3) + b.take(2044) + b.take(2953)  # across the generator's blocks
    assert whole == pieces
    a.restart()
    assert a.take(10) == whole[:10]
    other = DrydenTurbulence((5.0, 0.0, 0.0), 5.0, 2.0, 0.001, 2).take(10)
    assert other != whole[:10]


def test_axes_follow_the_mean_wind():
    """u along the wind's horizontal direction, v to its right, w down; a still mean wind
    takes north and the reference-speed floor."""
    d = DrydenTurbulence((0.0, 5.0, 0.0), 5.0, 2.0, 0.01, 1)  # blowing east
    np.testing.assert_allclose(d.axes_ned, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-15)
    u = d.components(1000)
    d.restart()
    ned = np.array(d.take(1000))
    np.testing.assert_allclose(ned, u @ d.axes_ned, atol=1e-15)
    still = DrydenTurbulence((0.0, 0.0, 0.0), 5.0, 2.0, 0.01, 1)
    assert still.reference_speed_m_s == MIN_REFERENCE_SPEED_M_S
    np.testing.assert_allclose(still.axes_ned, np.eye(3))


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="turbulence kind must be one of"):
        TurbulenceSettings("storm")
    with pytest.raises(ValueError, match="severity"):
        TurbulenceSettings("jsbsim-dryden", 5.0, 9)
    with pytest.raises(ValueError, match="mean_wind_ned_m_s"):
        DrydenTurbulence((1.0, float("nan"), 0.0), 5.0, 2.0, 0.001, 1)
