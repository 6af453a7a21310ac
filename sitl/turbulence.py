"""Dryden turbulence carried by the mean wind: gusts that act on a hovering vehicle.

JSBSim's own Dryden takes the vehicle's airspeed as its reference speed, so in hover its
gusts vanish (a high-severity hover moved the vehicle by 3e-8 m). Here the turbulence is
a frozen field carried past the vehicle by the mean wind (Taylor's hypothesis), so the
reference speed is the mean wind speed V, floored at `MIN_REFERENCE_SPEED_M_S` (a still
mean wind would otherwise stretch every correlation time without bound).

Forms and scales: MIL-F-8785C, 3.7.2 (also MIL-HDBK-1797), low altitude (h in feet,
W20 the wind speed at 20 ft):

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)
    Phi_v(w) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2

(one-sided PSDs over w >= 0, rad/s; Phi_w as Phi_v with L_w, sigma_w). The low-altitude
model holds for 10 ft <= h <= 1000 ft: a lower height uses 10 ft (`MIN_ALTITUDE_M`), a
higher one is refused. u is along the mean wind's horizontal direction (north when it
has none), v horizontal to its right, w down (NED).

Each component is the output of its shaping filter driven by unit white noise, T = L / V:
G_u(s) = sigma sqrt(2 T) / (1 + T s) and G_v(s) = sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2,
whose output variance is sigma^2 and autocorrelation sigma^2 e^(-|tau|/T) and
sigma^2 e^(-|tau|/T) (1 - |tau| / (2 T)). Both are written as a two-state Jordan chain
(x2' = -x2/T + white noise, x1' = -x1/T + x2) and sampled exactly at the physics step dt
(Van Loan: x_{k+1} = Phi x_k + e_k, e_k ~ N(0, Q) with Q the integral of the noise over a
step), starting in the stationary distribution: the samples have the continuous process's
variance and autocorrelation at every lag k dt, with no start-up transient. The
recursion is two first-order filters (scipy.signal.lfilter) per block of steps.

Seeded (numpy's PCG64, `seed`), deterministic: the same seed and settings give the same
series, however it is taken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

FT_M = 0.3048
#: MIL-F-8785C's low-altitude model holds from 10 ft to 1000 ft
MIN_ALTITUDE_M = 10.0 * FT_M
MAX_ALTITUDE_M = 1000.0 * FT_M
#: the reference speed when the mean wind is slower (m/s)
MIN_REFERENCE_SPEED_M_S = 1.0
#: samples generated at a time (the series does not depend on it)
_BLOCK = 2048
#: JSBSim's own turbulence (atmosphere/turb-type 3, Milspec Dryden, and 4, Tustin): its
#: reference speed is the vehicle's airspeed, so its gusts vanish in hover
JSBSIM_TURBULENCE_TYPES = {"none": 0, "jsbsim-dryden": 3, "jsbsim-tustin": 4}
#: "dryden" is this module's, driven by the mean wind
TURBULENCE_KINDS = ("none", "dryden", "jsbsim-dryden", "jsbsim-tustin")


@dataclass(frozen=True)
class TurbulenceSettings:
    """Which turbulence acts: `kind` of `TURBULENCE_KINDS`; `wind_at_20ft_m_s` sets the
    intensities; `severity` is JSBSim's probability-of-exceedance index (its kinds only);
    `altitude_m` the height of the scales and intensities ("dryden" only)."""

    kind: str = "none"
    wind_at_20ft_m_s: float = 0.0
    severity: int = 3
    altitude_m: float = MIN_ALTITUDE_M

    def __post_init__(self) -> None:
        if self.kind not in TURBULENCE_KINDS:
            raise ValueError(f"turbulence kind must be one of {TURBULENCE_KINDS}, got "
                             f"{self.kind!r}")
        low_altitude_scales(self.altitude_m, self.wind_at_20ft_m_s)  # the checks
        if not (isinstance(self.severity, int) and 0 <= self.severity <= 7):
            raise ValueError(f"severity must be an integer in 0..7, got {self.severity!r}")


def jsbsim_properties(kind: str, wind_at_20ft_m_s: float, severity: int) -> dict[str, float]:
    """The JSBSim properties that select its own turbulence `kind` ("none", "jsbsim-dryden"
    or "jsbsim-tustin"); ValueError names a bad value."""
    if kind not in JSBSIM_TURBULENCE_TYPES:
        raise ValueError(f"JSBSim turbulence kind must be one of "
                         f"{sorted(JSBSIM_TURBULENCE_TYPES)}, got {kind!r}")
    if not (math.isfinite(wind_at_20ft_m_s) and wind_at_20ft_m_s >= 0):
        raise ValueError("wind_at_20ft_m_s must be a finite number >= 0")
    if not (isinstance(severity, int) and 0 <= severity <= 7):
        raise ValueError("severity must be an integer in 0..7")
    return {"atmosphere/turb-type": JSBSIM_TURBULENCE_TYPES[kind],
            "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps": wind_at_20ft_m_s / FT_M,
            "atmosphere/turbulence/milspec/severity": severity}


class GustSource(Protocol):
    """Gusts added to the mean wind, one value per physics step (what the plant takes)."""

    def take(self, n: int) -> list[tuple[float, float, float]]: ...  # NED, m/s

    def restart(self) -> None: ...


class DrydenScales(NamedTuple):
    """MIL-F-8785C low-altitude scale lengths (m) and intensities (m/s) of u, v, w."""

    length_m: tuple[float, float, float]
    sigma_m_s: tuple[float, float, float]


def low_altitude_scales(altitude_m: float, wind_at_20ft_m_s: float) -> DrydenScales:
    """Scale lengths and intensities at `altitude_m` (floored at 10 ft) for a wind of
    `wind_at_20ft_m_s` at 20 ft."""
    if not (math.isfinite(altitude_m) and 0.0 <= altitude_m <= MAX_ALTITUDE_M):
        raise ValueError(f"altitude_m must be in [0, {MAX_ALTITUDE_M:g}] m (the low-altitude "
                         f"model holds to 1000 ft), got {altitude_m!r}")
    if not (math.isfinite(wind_at_20ft_m_s) and wind_at_20ft_m_s >= 0.0):
        raise ValueError(f"wind_at_20ft_m_s must be a finite number >= 0, got "
                         f"{wind_at_20ft_m_s!r}")
    h_ft = max(altitude_m, MIN_ALTITUDE_M) / FT_M
    k = 0.177 + 0.000823 * h_ft
    l_uv_m = h_ft / k**1.2 * FT_M
    sigma_w = 0.1 * wind_at_20ft_m_s
    sigma_uv = sigma_w / k**0.4
    return DrydenScales((l_uv_m, l_uv_m, h_ft * FT_M), (sigma_uv, sigma_uv, sigma_w))


def autocorrelation(component: int, sigma_m_s: float, time_constant_s: float,
                    lag_s: np.ndarray) -> np.ndarray:
    """The closed-form autocorrelation (m^2/s^2) of component 0 (u) or 1, 2 (v, w) at
    `lag_s`, for T = L / V = `time_constant_s`."""
    x = np.abs(np.asarray(lag_s, dtype=float)) / time_constant_s
    shape = np.ones_like(x) if component == 0 else 1.0 - 0.5 * x
    return sigma_m_s**2 * np.exp(-x) * shape


def _chain(component: int, sigma: float, t_s: float, dt_s: float):  # noqa: ANN202
    """(a, the two noise factors, c1, c2, the stationary factor) of one component's Jordan
    chain sampled at dt_s: x2 <- a x2 + e2, x1 <- a x1 + a dt x2 + e1, y = c1 x1 + c2 x2."""
    # scipy only when turbulence is flown: importing scipy.signal costs every start-up a second
    from scipy.linalg import expm, solve_continuous_lyapunov

    lam = 1.0 / t_s
    a_c = np.array([[-lam, 1.0], [0.0, -lam]])
    bb = np.array([[0.0, 0.0], [0.0, 1.0]])
    m = expm(np.block([[-a_c, bb], [np.zeros((2, 2)), a_c.T]]) * dt_s)
    phi = m[2:, 2:].T
    q = phi @ m[:2, 2:]
    noise = np.linalg.cholesky(0.5 * (q + q.T))
    stationary = np.linalg.cholesky(solve_continuous_lyapunov(a_c, -bb))
    if component == 0:
        c1, c2 = 0.0, sigma * math.sqrt(2.0 * lam)
    else:
        c1, c2 = sigma * (1.0 - math.sqrt(3.0)) * lam**1.5, sigma * math.sqrt(3.0 * lam)
    return float(phi[0, 0]), noise, c1, c2, stationary


class DrydenTurbulence:
    """The gust velocity (NED, m/s) at each physics step of `dt_s`, for a mean wind of
    `mean_wind_ned_m_s`; `take(n)` gives the next n steps' values."""

    def __init__(self, mean_wind_ned_m_s: tuple[float, float, float], wind_at_20ft_m_s: float,
                 altitude_m: float, dt_s: float, seed: int) -> None:
        wind = np.asarray(mean_wind_ned_m_s, dtype=float)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise ValueError(f"mean_wind_ned_m_s must be 3 finite numbers, got "
                             f"{mean_wind_ned_m_s!r}")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        self.scales = low_altitude_scales(altitude_m, wind_at_20ft_m_s)
        self.reference_speed_m_s = max(float(np.linalg.norm(wind)), MIN_REFERENCE_SPEED_M_S)
        self.time_constants_s = tuple(L / self.reference_speed_m_s for L in self.scales.length_m)
        self.dt_s = float(dt_s)
        self.seed = int(seed)
        horizontal = math.hypot(wind[0], wind[1])
        cu, su = (wind[0] / horizontal, wind[1] / horizontal) if horizontal > 0 else (1.0, 0.0)
        #: rows: the u, v, w directions in NED (along the wind, to its right, down)
        self.axes_ned = np.array([[cu, su, 0.0], [-su, cu, 0.0], [0.0, 0.0, 1.0]])
        chains = [_chain(i, s, t, self.dt_s) for i, (s, t) in
                  enumerate(zip(self.scales.sigma_m_s, self.time_constants_s, strict=True))]
        self._a = np.array([c[0] for c in chains])
        self._noise = np.array([c[1] for c in chains])  # (3, 2, 2)
        self._c = np.array([[c[2], c[3]] for c in chains])  # (3, 2)
        self._stationary = np.array([c[4] for c in chains])
        from scipy.signal import lfilter  # as in _chain: only a flight with turbulence pays

        self._lfilter = lfilter
        self.restart()

    def restart(self) -> None:
        """Back to t = 0: the series starts again, the same."""
        self._rng = np.random.default_rng(self.seed)
        z = self._rng.standard_normal((3, 2))
        self._x = np.einsum("cij,cj->ci", self._stationary, z)  # (3, 2): x1, x2 per component
        self._buffer: list[tuple[float, float, float]] = []
        self._next = 0

    def components(self, n: int) -> np.ndarray:
        """The next `n` samples of (u, v, w) (m/s), as an (n, 3) array."""
        z = self._rng.standard_normal((n, 3, 2))  # time-major: blocks do not change the stream
        e = np.einsum("cij,ncj->cin", self._noise, z)  # (3, 2, n): e1, e2 per component
        out = np.empty((3, n))
        dt = self.dt_s
        lfilter = self._lfilter
        for c in range(3):
            a = self._a[c]
            x1_0, x2_0 = self._x[c]
            x2_next = lfilter([1.0], [1.0, -a], e[c, 1], zi=[a * x2_0])[0]
            x2 = np.concatenate(([x2_0], x2_next[:-1]))
            x1_next = lfilter([1.0], [1.0, -a], a * dt * x2 + e[c, 0], zi=[a * x1_0])[0]
            x1 = np.concatenate(([x1_0], x1_next[:-1]))
            out[c] = self._c[c, 0] * x1 + self._c[c, 1] * x2
            self._x[c] = (x1_next[-1], x2_next[-1])
        return out.T

    def take(self, n: int) -> list[tuple[float, float, float]]:
        """The gusts (north, east, down, m/s) of the next `n` physics steps."""
        while len(self._buffer) - self._next < n:
            u, v, w = self.components(_BLOCK).T
            (cu, su, _), _, _ = self.axes_ned
            # elementwise, not a matrix product: BLAS's threads would spin on the plant's core
            block = zip((u * cu - v * su).tolist(), (u * su + v * cu).tolist(), w.tolist(),
                        strict=True)
            self._buffer = self._buffer[self._next:] + list(block)
            self._next = 0
        start = self._next
        self._next += n
        return self._buffer[start:self._next]

    def __repr__(self) -> str:
        return (f"DrydenTurbulence(sigma_m_s={self.scales.sigma_m_s}, "
                f"length_m={self.scales.length_m}, "
                f"reference_speed_m_s={self.reference_speed_m_s:g}, seed={self.seed})")
