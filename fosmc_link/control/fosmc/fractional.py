"""Streaming Riemann-Liouville fractional derivative D^beta, 0 <= beta < 1 (Grünwald-Letnikov).

The signal f is sampled every ``step_s`` seconds, f_n = f(n h), and is taken as 0 before the
first sample, so the memory starts at t = 0 and the jump of the first sample counts
(D^beta of a constant 1 is about t^-beta / Gamma(1 - beta)). With increments
Delta f_j = f_j - f_{j-1} (f_{-1} = 0) the Grünwald-Letnikov sum is

    D_n = h^-beta * sum_{k=0}^{n} b_k Delta f_{n-k},
    b_k = Gamma(k + 1 - beta) / (Gamma(1 - beta) k!),   b_0 = 1,  b_k = b_{k-1} (k - beta) / k,

which is first-order accurate, D_n = D^beta f(t_n) + O(h). Units: if f is in [u] and h in
seconds, D_n is in [u] s^-beta.

Two implementations with the same call shape:

* :class:`FullMemoryGL` keeps every increment: exact GL sum, O(n) work per step (reference).
* :class:`SoeGL` keeps the most recent 33 to 64 increments with their exact weights and
  represents all older weights by a sum of exponentials (SOE), b_k ~ sum_l c_l lambda_l^k,
  so each step costs O(1). The b_k are completely monotone,

      b_k = (sin(pi beta) / pi) int_0^1 t^k t^-beta (1 - t)^(beta - 1) dt,

  and with t = exp(-e^x) a trapezoid rule in x gives positive weights c_l and nodes
  lambda_l in (0, 1) (Beylkin-Monzon; Jiang et al., CiCP 2017). Nodes closer to t = 1 than
  the fit horizon needs are merged by a 4-point Gauss rule of their discrete measure, and
  nodes whose contribution at lag K0 is negligible are dropped. The fit is checked against
  the exact b_k for K0 < k <= max_steps and cached per (beta, rel_tol, max_steps).

beta = 0 gives the identity (D^0 f = f) in both classes: the integer-order baseline.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "FullMemoryGL",
    "SoeGL",
    "fractional_derivative",
    "gl_increment_weights",
]

FloatArray = npt.NDArray[np.float64]

#: K0 of :class:`SoeGL`: lags k <= K0 always use exact weights; the SOE is fitted for k > K0.
EXACT_LAGS = 32
#: Exponential states are advanced in blocks of this many steps; between two block updates
#: the newest increments sit in a buffer with their exact weights, so lags up to
#: EXACT_LAGS + ABSORB_BLOCK - 1 = 63 use exact weights part of the time.
ABSORB_BLOCK = 32
#: Gauss nodes that replace the trapezoid nodes with lambda closest to 1.
_GAUSS_NODES = 4
#: Below this index the weights come from the long-double recurrence, above it from
#: scipy.special.poch (asymptotic branch, relative error ~1e-15).
_RECURRENCE_LIMIT = 16384
_MAX_FIT_ATTEMPTS = 4
#: States smaller than this (in the units of the input) are set to 0 at each block update:
#: decaying states would otherwise pass through float64 subnormals, which are ~100x slower.
#: Their contribution to D^beta is below 1e-280 h^-beta [u] s^-beta.
_FLUSH_BELOW = 1e-280
#: Up to this many channels the finiteness of a sample is checked in Python (faster).
_PYTHON_CHECK_CHANNELS = 16


# ---------------------------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------------------------


def _check_beta(beta: float) -> float:
    try:
        order = float(beta)
    except (TypeError, ValueError):
        raise ValueError(f"beta must be a real number in [0, 1), got {beta!r}") from None
    if not (0.0 <= order < 1.0):
        raise ValueError(f"beta must be in [0, 1), got {beta!r}")
    return order


def _check_step(step_s: float) -> float:
    try:
        step = float(step_s)
    except (TypeError, ValueError):
        raise ValueError(f"step_s must be a positive number of seconds, got {step_s!r}") from None
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step_s must be a finite positive number of seconds, got {step_s!r}")
    return step


def _check_channels(channels: int) -> int:
    if isinstance(channels, bool) or not isinstance(channels, int | np.integer):
        raise ValueError(f"channels must be an integer >= 1, got {channels!r}")
    if channels < 1:
        raise ValueError(f"channels must be an integer >= 1, got {channels!r}")
    return int(channels)


def _checked_floats(values: list[float], channels: int) -> list[float]:
    """`values` if it holds `channels` finite real numbers, else ValueError."""
    try:
        ok = len(values) == channels and all(map(math.isfinite, values))
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"values must be {channels} finite floats, got {values!r}")
    return values


def _coerce_sample(value: npt.ArrayLike, channels: int, scalar_buffer: FloatArray) -> FloatArray:
    """Return ``value`` as a finite float64 array of shape (channels,), or raise ValueError.

    A Python/NumPy scalar is accepted only when ``channels == 1``; it is written into
    ``scalar_buffer`` to avoid an allocation. Arrays are not copied.
    """
    if channels == 1 and isinstance(value, float | int) and not isinstance(value, bool):
        scalar = float(value)
        if not math.isfinite(scalar):
            raise ValueError(f"value must be finite, got {scalar!r}")
        scalar_buffer[0] = scalar
        return scalar_buffer
    try:
        sample = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"value must be a float or an array of shape ({channels},), got {value!r}"
        ) from None
    if sample.shape != (channels,):
        if channels == 1 and sample.shape == ():
            sample = sample.reshape(1)
        else:
            raise ValueError(
                f"value must have shape ({channels},) (one entry per channel), "
                f"got shape {sample.shape}"
            )
    # For a few channels a Python-level check is ~4x cheaper than np.isfinite(x).all().
    finite = (
        all(map(math.isfinite, sample.tolist()))
        if channels <= _PYTHON_CHECK_CHANNELS
        else bool(np.isfinite(sample).all())
    )
    if not finite:
        raise ValueError(f"value must be finite (no NaN or inf), got {sample!r}")
    return sample


def _coerce_batch(values: npt.ArrayLike, channels: int) -> FloatArray:
    """Return ``values`` as a finite float64 array of shape (n, channels), or raise ValueError."""
    try:
        batch = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"values must be an array of shape (n, {channels}), got {type(values).__name__}"
        ) from None
    if batch.ndim == 1 and channels == 1:
        batch = batch.reshape(-1, 1)
    if batch.ndim != 2 or batch.shape[1] != channels:
        raise ValueError(f"values must have shape (n, {channels}), got shape {batch.shape}")
    if not np.isfinite(batch).all():
        raise ValueError("values must be finite (no NaN or inf)")
    return batch


# ---------------------------------------------------------------------------------------------
# Weights
# ---------------------------------------------------------------------------------------------


def gl_increment_weights(beta: float, n: int) -> FloatArray:
    """Increment weights b_0..b_{n-1} of the GL sum (dimensionless).

    b_k = Gamma(k + 1 - beta) / (Gamma(1 - beta) k!): b_0 = 1, positive, decreasing,
    b_k ~ k^-beta / Gamma(1 - beta). The first 16384 come from the recurrence
    b_k = b_{k-1} (k - beta) / k in long double, the rest from ``scipy.special.poch``;
    both are accurate to a few ulp. beta = 0 gives all ones.
    """
    order = _check_beta(beta)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    count = int(n)
    weights = np.empty(count, dtype=np.float64)
    if count == 0:
        return weights
    head = min(count, _RECURRENCE_LIMIT)
    lag = np.arange(1, head, dtype=np.longdouble)
    weights[0] = 1.0
    weights[1:head] = np.cumprod((lag - np.longdouble(order)) / lag)
    if count > head:
        from scipy import special  # here: importing scipy costs a process 0.2 s (issue 7)

        far = np.arange(head, count, dtype=np.float64)
        weights[head:] = special.poch(far + 1.0, -order) / special.gamma(1.0 - order)
    return weights


def _weights_at(beta: float, lags: npt.NDArray[np.int64]) -> FloatArray:
    """b_k at arbitrary (possibly huge) lags k, same accuracy as gl_increment_weights."""
    from scipy import special

    head = gl_increment_weights(beta, _RECURRENCE_LIMIT)
    out = np.empty(lags.shape, dtype=np.float64)
    near = lags < _RECURRENCE_LIMIT
    out[near] = head[lags[near]]
    far = lags[~near].astype(np.float64)
    out[~near] = special.poch(far + 1.0, -beta) / special.gamma(1.0 - beta)
    return out


class _SoeKernel(NamedTuple):
    """b_k ~ sum_l weight_l * decay_l**k for lags k > EXACT_LAGS (all entries read-only)."""

    decay: FloatArray  # lambda_l in (0, 1], dimensionless, per step
    weight: FloatArray  # c_l > 0, dimensionless
    max_rel_error: float  # max |b~_k / b_k - 1| seen on the check grid, K0 < k <= max_steps


def _trapezoid_nodes(beta: float, spacing: float, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Trapezoid weight and rate mu = -ln(lambda) = e^x of the nodes x (t = exp(-e^x))."""
    rate = np.exp(x)
    # (sin(pi b)/pi) t^-b (1-t)^(b-1) |dt/dx| with t = exp(-mu), written to stay accurate
    # for mu -> 0, where 1 - t = -expm1(-mu).
    weight = (
        spacing
        * (math.sin(math.pi * beta) / math.pi)
        * rate**beta
        * np.exp(-(1.0 - beta) * rate)
        * (rate / -np.expm1(-rate)) ** (1.0 - beta)
    )
    return weight, rate


def _gauss_rule(rate: FloatArray, mass: FloatArray, nodes: int) -> tuple[FloatArray, FloatArray]:
    """Gauss rule of the discrete positive measure sum_i mass_i delta(rate_i) (Stieltjes)."""
    scale = float(rate.max())
    x = rate / scale
    alpha = np.zeros(nodes)
    offdiag_sq = np.zeros(nodes)
    p_prev = np.zeros_like(x)
    p_curr = np.ones_like(x)
    norm_prev = 1.0
    for j in range(nodes):
        norm = float(np.sum(mass * p_curr * p_curr))
        alpha[j] = float(np.sum(mass * x * p_curr * p_curr)) / norm
        if j > 0:
            offdiag_sq[j] = norm / norm_prev
        p_next = (x - alpha[j]) * p_curr - offdiag_sq[j] * p_prev
        p_prev, p_curr, norm_prev = p_curr, p_next, norm
    from scipy import linalg

    eigval, eigvec = linalg.eigh_tridiagonal(alpha, np.sqrt(offdiag_sq[1:]))
    return eigval * scale, float(mass.sum()) * eigvec[0] ** 2


def _build_soe(beta: float, budget: float, horizon: int, spacing: float) -> tuple[FloatArray, ...]:
    """SOE nodes (lambda) and weights (c) for b_k, K0 < k <= horizon, error budget ``budget``."""
    gauss_degree = 2 * _GAUSS_NODES
    # Rates below mu_c = u / horizon are merged into the Gauss rule; its error is about
    # mass * (k mu_c)^(2G) / (2G)!, relative to b_k about u^(2G + beta) / (2G)!.
    merge_ratio = min(1.0, (budget * math.factorial(gauss_degree)) ** (1.0 / (gauss_degree + beta)))
    x_merge = math.log(merge_ratio / horizon)
    # Trapezoid nodes above x_merge, up to where lambda^K0 underflows.
    x_top = math.log(800.0 / EXACT_LAGS)
    upper = np.arange(1, int(math.ceil((x_top - x_merge) / spacing)) + 2)
    weight, rate = _trapezoid_nodes(beta, spacing, x_merge + upper * spacing)
    # Drop the fastest nodes while their summed contribution at lag K0 stays below budget.
    at_k0 = weight * np.exp(-EXACT_LAGS * rate)
    tail_from_top = np.cumsum(at_k0[::-1])[::-1]
    b_k0 = float(gl_increment_weights(beta, EXACT_LAGS + 1)[EXACT_LAGS])
    keep = np.nonzero(tail_from_top > budget * b_k0)[0]
    last = int(keep.max()) + 1 if keep.size else 0
    weight, rate = weight[:last], rate[:last]
    # Discrete measure of the nodes at and below x_merge: explicit atoms down to 50/spacing
    # steps, then the geometric remainder (there weight = spacing sin(pi b)/pi mu^b exactly).
    lower = np.arange(0, int(math.ceil(50.0 / spacing)))
    low_weight, low_rate = _trapezoid_nodes(beta, spacing, x_merge - lower * spacing)
    rem_rate = math.exp(x_merge - (lower[-1] + 1) * spacing)
    rem_mass = (
        spacing
        * (math.sin(math.pi * beta) / math.pi)
        * rem_rate**beta
        / -math.expm1(-beta * spacing)
    )
    low_weight = np.append(low_weight, rem_mass)
    low_rate = np.append(low_rate, rem_rate)
    gauss_rate, gauss_weight = _gauss_rule(low_rate, low_weight, _GAUSS_NODES)
    rates = np.concatenate([gauss_rate, rate])
    weights = np.concatenate([gauss_weight, weight])
    return np.exp(-rates), weights


def _check_lags(horizon: int) -> npt.NDArray[np.int64]:
    first = EXACT_LAGS + 1
    dense = np.arange(first, min(horizon, 4096) + 1, dtype=np.int64)
    sparse = np.unique(np.round(np.geomspace(first, max(horizon, first), 4000)).astype(np.int64))
    return np.union1d(dense, sparse[sparse <= horizon])


def _soe_values(decay: FloatArray, weight: FloatArray, lags: npt.NDArray[np.int64]) -> FloatArray:
    """sum_l weight_l decay_l**k at the lags k, evaluated with the float64 decay values."""
    return np.exp(np.outer(lags.astype(np.float64), np.log(decay))) @ weight


@lru_cache(maxsize=32)
def _soe_kernel(beta: float, rel_tol: float, max_steps: int) -> _SoeKernel:
    """The kernel SoeGL uses: the shipped fit (`fosmc_link.control.fosmc.kernels`, generated by
    `python -m fosmc_link.control.fosmc.fractional --write-kernels`) when there is one for
    these three
    arguments, else a fresh `_fit_soe_kernel`. Every FOSMC preset's beta is shipped: a
    process that flies one never imports scipy, which was most of the controller's
    start-up (issue 7). tests/test_fractional.py checks the shipped kernels against a
    fresh fit and against the exact weights."""
    from fosmc_link.control.fosmc.kernels import KERNELS

    shipped = KERNELS.get((float(beta), float(rel_tol), int(max_steps)))
    if shipped is None:
        return _fit_soe_kernel(beta, rel_tol, max_steps)
    decay, weight = np.array(shipped[0]), np.array(shipped[1])
    decay.setflags(write=False)
    weight.setflags(write=False)
    return _SoeKernel(decay=decay, weight=weight, max_rel_error=shipped[2])


#: the kernels shipped in fosmc_link/control/fosmc/kernels.py: every preset's beta, SoeGL's defaults
SHIPPED_KERNELS = ((0.4, 1e-8, 10_000_000),)


def kernels_module_text() -> str:
    """fosmc_link/control/fosmc/kernels.py as `--write-kernels` writes it: fresh fits of
    SHIPPED_KERNELS, every float in repr form (exact)."""
    lines = ['"""Fitted SOE kernels of `fosmc_link.control.fosmc.fractional` (decay, weight,',
             "max relative error) per (beta, rel_tol, max_steps). Generated by",
             "`python -m fosmc_link.control.fosmc.fractional",
             '--write-kernels`; do not edit."""', "", "KERNELS = {"]
    for beta, rel_tol, max_steps in SHIPPED_KERNELS:
        k = _fit_soe_kernel(beta, rel_tol, max_steps)
        lines.append(f"    ({beta!r}, {rel_tol!r}, {max_steps!r}): (")
        for name in ("decay", "weight"):
            values = getattr(k, name).tolist()
            lines.append(f"        (  # {name}")
            lines += [f"            {v!r}," for v in values]
            lines.append("        ),")
        lines.append(f"        {k.max_rel_error!r},")
        lines.append("    ),")
    lines.append("}")
    return "\n".join(lines) + "\n"


@lru_cache(maxsize=32)
def _fit_soe_kernel(beta: float, rel_tol: float, max_steps: int) -> _SoeKernel:
    """Sum-of-exponentials fit of b_k, EXACT_LAGS < k <= max_steps, relative error <= rel_tol.

    The error is measured against the exact b_k on all lags up to 4096 and 4000 log-spaced
    lags up to max_steps, using the float64-rounded lambda_l. Raises ValueError when rel_tol
    cannot be reached (float64 rounding of lambda_l near 1 limits it to roughly
    max_steps * 1e-16).
    """
    horizon = max(int(max_steps), EXACT_LAGS + 1)
    lags = _check_lags(horizon)
    exact = _weights_at(beta, lags)
    budget = rel_tol / 4.0
    best_error = math.inf
    for _ in range(_MAX_FIT_ATTEMPTS):
        # Trapezoid error ~ exp(-pi^2 / spacing): strip of analyticity of half-width pi/2.
        spacing = math.pi**2 / (math.log(1.0 / budget) + 3.0)
        decay, weight = _build_soe(beta, budget, horizon, spacing)
        error = float(np.max(np.abs(_soe_values(decay, weight, lags) / exact - 1.0)))
        best_error = min(best_error, error)
        if error <= rel_tol:
            decay.setflags(write=False)
            weight.setflags(write=False)
            return _SoeKernel(decay=decay, weight=weight, max_rel_error=error)
        budget /= 10.0
    raise ValueError(
        f"cannot fit the GL kernel for beta={beta} to rel_tol={rel_tol:g} over "
        f"max_steps={max_steps} in float64 (best {best_error:.2e}); raise rel_tol or lower "
        "max_steps"
    )


# ---------------------------------------------------------------------------------------------
# Streaming operators
# ---------------------------------------------------------------------------------------------


class _StreamingGL:
    """What both evaluators share: the checked order, step and channel count."""

    def __init__(self, beta: float, step_s: float, channels: int) -> None:
        self._beta = _check_beta(beta)
        self._step_s = _check_step(step_s)
        self._channels = _check_channels(channels)
        self._identity = self._beta == 0.0

    @property
    def beta(self) -> float:
        """Order of the derivative (dimensionless)."""
        return self._beta

    @property
    def step_s(self) -> float:
        """Sample period h in seconds."""
        return self._step_s

    @property
    def channels(self) -> int:
        """Number of channels."""
        return self._channels

    def step(self, value: npt.ArrayLike) -> FloatArray:  # pragma: no cover - overridden
        raise NotImplementedError

    def step_floats(self, values: list[float]) -> list[float]:
        """`step` for `channels` floats, as floats: the same numbers (the control law's
        path). ValueError, without changing the state, for a wrong count or a non-finite
        value."""
        return self.step(np.array(_checked_floats(values, self._channels))).tolist()


class FullMemoryGL(_StreamingGL):
    """Exact Grünwald-Letnikov D^beta with the whole history: O(n) work per step (reference).

    Args:
        beta: order, 0 <= beta < 1 (dimensionless); 0 gives the identity.
        step_s: sample period h in seconds.
        channels: number of independent signals differentiated together.

    ``step(value)`` takes sample f_n (units [u]) and returns D^beta f at t_n = n h
    (units [u] s^-beta), shape (channels,).
    """

    def __init__(self, beta: float, step_s: float, channels: int = 1) -> None:
        super().__init__(beta, step_s, channels)
        self._scale = self._step_s**-self._beta
        self._scalar_buffer = np.zeros(1)
        self._capacity = 0
        self._weights = np.zeros(0)
        self._history = np.zeros((0, self._channels))
        self._last = np.zeros(self._channels)
        self._n = 0
        self._grow(1024)

    @property
    def n_steps(self) -> int:
        """Number of samples taken since construction or the last reset."""
        return self._n

    def _grow(self, capacity: int) -> None:
        # Increments are stored newest-first at the end of the buffer, so the GL sum is one
        # contiguous dot product with b_0..b_n.
        history = np.zeros((capacity, self._channels))
        if self._n:
            history[capacity - self._n :] = self._history[self._capacity - self._n :]
        self._history = history
        self._weights = self._scale * gl_increment_weights(self._beta, capacity)
        self._capacity = capacity

    def reset(self) -> None:
        """Forget all samples: the next sample is again the first one (t = 0)."""
        self._history[:] = 0.0
        self._last[:] = 0.0
        self._n = 0

    def step(self, value: npt.ArrayLike) -> FloatArray:
        """Take sample f_n (float, or array (channels,)); return D^beta f(t_n), shape (channels,).

        Raises ValueError, without changing the state, for a wrong shape or a non-finite value.
        """
        sample = _coerce_sample(value, self._channels, self._scalar_buffer)
        if self._identity:
            self._n += 1
            return sample.copy()
        if self._n >= self._capacity:
            self._grow(2 * self._capacity)
        slot = self._capacity - 1 - self._n
        np.subtract(sample, self._last, out=self._history[slot])
        self._last[:] = sample
        self._n += 1
        return self._weights[: self._n] @ self._history[slot:]


class SoeGL(_StreamingGL):
    """Grünwald-Letnikov D^beta in O(1) work per step (sum-of-exponentials memory).

    Args:
        beta: order, 0 <= beta < 1 (dimensionless); 0 gives the identity.
        step_s: sample period h in seconds.
        channels: number of independent signals differentiated together.
        rel_tol: relative accuracy of the kernel, |b~_k - b_k| <= rel_tol * b_k for all lags
            k <= max_steps (verified on a grid at construction; ValueError if not reachable).
        max_steps: horizon of the fit, in steps (default 1e7 steps = 2.8 h at 1 ms).

    Accuracy: for n <= max_steps the output error is bounded by
    ``rel_tol * h^-beta * sum_k b_k |Delta f_{n-k}|`` (plus float64 rounding), i.e. relative
    to the sum of the absolute terms of the GL sum. Beyond max_steps the operator keeps
    working (all lambda_l < 1, the states stay bounded) but the fitted kernel eventually
    decays faster than k^-beta. Measured kernel error at rel_tol = 1e-8, beta in [0.1, 0.9]
    (independent of max_steps): <= 1e-9 up to lag 3 * max_steps, ~2e-8 at 5 * max_steps,
    ~5e-6 at 10 * max_steps and 4-40 % too small at 100 * max_steps; the longest time
    constant 1 / (1 - max lambda_l) is 50-500 * max_steps steps, so increments older than
    that are forgotten. The default max_steps = 1e7 covers 2.8 h at 1 ms (28 h at 10 ms).

    Layout: the newest 33..64 increments are kept in a buffer with exact weights; the
    L exponential states z_l = sum_j lambda_l^j Delta f_{p-j} hold everything up to index p and
    are advanced every 32 steps by z <- lambda^32 z + sum_i lambda^(32-1-i) Delta f_{p+1+i}
    (the recursion z_l <- lambda_l z_l + Delta f, applied a block at a time). Each step is then
    one subtraction and one small dot product.
    """

    def __init__(
        self,
        beta: float,
        step_s: float,
        channels: int = 1,
        *,
        rel_tol: float = 1e-8,
        max_steps: int = 10_000_000,
    ) -> None:
        super().__init__(beta, step_s, channels)
        try:
            tol = float(rel_tol)
        except (TypeError, ValueError):
            raise ValueError(f"rel_tol must be a number in [1e-14, 0.1], got {rel_tol!r}") from None
        if not (1e-14 <= tol <= 0.1):
            raise ValueError(f"rel_tol must be in [1e-14, 0.1], got {rel_tol!r}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer):
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self._rel_tol = tol
        self._max_steps = int(max_steps)
        self._scalar_buffer = np.zeros(1)
        self._last = np.zeros(self._channels)
        self._n = 0
        self._count = 0  # increments in the buffer
        if self._identity:
            self._kernel_rel_error = 0.0
            decay = np.zeros(0)
            weight = np.zeros(0)
        else:
            kernel = _soe_kernel(self._beta, self._rel_tol, self._max_steps)
            self._kernel_rel_error = kernel.max_rel_error
            decay, weight = kernel.decay, kernel.weight
        self._setup_tables(decay, weight)

    def _setup_tables(self, decay: FloatArray, weight: FloatArray) -> None:
        n_exp = decay.size
        capacity = EXACT_LAGS + ABSORB_BLOCK
        self._capacity = capacity
        # memory = [z_1..z_L ; buffer of increments, oldest first], one contiguous block.
        self._memory = np.zeros((n_exp + capacity, self._channels))
        self._states = self._memory[:n_exp]
        self._buffer = self._memory[n_exp:]
        self._buffer_rows = [self._buffer[i] for i in range(capacity)]
        # Output weights after the buffer holds r increments (r = 1..capacity): buffer row q
        # has lag r - 1 - q (exact b), rows q >= r are unused (weight 0), state l has weight
        # c_l lambda_l^r (its newest increment has lag r). All scaled by h^-beta.
        scale = self._step_s**-self._beta
        exact = gl_increment_weights(self._beta, capacity)
        table = np.zeros((capacity + 1, n_exp + capacity))
        for r in range(1, capacity + 1):
            table[r, :n_exp] = weight * decay**r
            table[r, n_exp : n_exp + r] = exact[r - 1 :: -1][:r]
        table *= scale
        # No weight may be so small that weight * state drops into the subnormal range.
        table[np.abs(table) < 1e-25 * np.abs(table).max()] = 0.0
        self._output_rows = [np.ascontiguousarray(row) for row in table]
        self._output_table = table
        # Block update: z <- lambda^B z + V @ buffer[:B], V[l, i] = lambda_l^(B - 1 - i).
        powers = np.arange(ABSORB_BLOCK - 1, -1, -1, dtype=np.float64)
        self._absorb_matrix = decay[:, None] ** powers[None, :]
        self._block_decay = (decay**ABSORB_BLOCK)[:, None]
        self._absorb_scratch = np.zeros((n_exp, self._channels))
        self._flush_mask = np.zeros((n_exp, self._channels), dtype=bool)

    @property
    def n_steps(self) -> int:
        """Number of samples taken since construction or the last reset."""
        return self._n

    @property
    def n_exponentials(self) -> int:
        """Number L of exponential states per channel (0 for beta = 0)."""
        return self._states.shape[0]

    @property
    def exact_lags(self) -> int:
        """K0: lags k <= K0 always use exact weights, older ones the SOE (0 for beta = 0)."""
        return 0 if self._identity else EXACT_LAGS

    @property
    def max_steps(self) -> int:
        """Horizon (steps) over which the kernel fit is verified to rel_tol."""
        return self._max_steps

    @property
    def kernel_rel_error(self) -> float:
        """Largest relative kernel error |b~_k / b_k - 1| found when checking the fit."""
        return self._kernel_rel_error

    def reset(self) -> None:
        """Forget all samples: the next sample is again the first one (t = 0)."""
        self._memory[:] = 0.0
        self._last[:] = 0.0
        self._n = 0
        self._count = 0

    def _absorb(self) -> None:
        """Move the oldest ABSORB_BLOCK buffered increments into the exponential states."""
        np.matmul(self._absorb_matrix, self._buffer[:ABSORB_BLOCK], out=self._absorb_scratch)
        self._states *= self._block_decay
        self._states += self._absorb_scratch
        np.abs(self._states, out=self._absorb_scratch)
        np.less(self._absorb_scratch, _FLUSH_BELOW, out=self._flush_mask)
        self._states[self._flush_mask] = 0.0
        self._buffer[:EXACT_LAGS] = self._buffer[ABSORB_BLOCK:]
        self._count = EXACT_LAGS

    def step(self, value: npt.ArrayLike) -> FloatArray:
        """Take sample f_n (float, or array (channels,)); return D^beta f(t_n), shape (channels,).

        Raises ValueError, without changing the state, for a wrong shape or a non-finite value.
        """
        sample = _coerce_sample(value, self._channels, self._scalar_buffer)
        self._n += 1
        if self._identity:
            return sample.copy()
        return self._output_rows[self._push(sample) + 1].dot(self._memory)

    def step_floats(self, values: list[float]) -> list[float]:
        """`step` for `channels` floats, as floats: the same numbers without the array
        checks and conversions, 2.5 us against 4 (the control law's path, issue 7).
        ValueError, without changing the state, for a wrong count or a non-finite value."""
        _checked_floats(values, self._channels)
        self._n += 1
        if self._identity:
            return [float(v) for v in values]
        # ndarray.dot: the same product as @, without the ufunc machinery (half the cost)
        return self._output_rows[self._push(values) + 1].dot(self._memory).tolist()

    def _push(self, sample: npt.ArrayLike) -> int:
        """Buffer the increment of a checked sample (absorbing the oldest block when full);
        returns how many increments the buffer held before it."""
        if self._count == self._capacity:
            self._absorb()
        count = self._count
        np.subtract(sample, self._last, out=self._buffer_rows[count])
        self._last[:] = sample
        self._count = count + 1
        return count

    def run(self, values: npt.ArrayLike) -> FloatArray:
        """Take n samples at once, values shape (n, channels) (or (n,) for one channel).

        Returns D^beta at those n samples, shape (n, channels), and leaves the operator in the
        same state as n calls of :meth:`step`; the results equal those of ``step`` up to
        float64 rounding (the same weights and states, summed by a matrix product instead of
        one dot product per step). Raises ValueError before any update if a value is bad.
        """
        batch = _coerce_batch(values, self._channels)
        total = batch.shape[0]
        out = np.empty((total, self._channels))
        if total == 0:
            return out
        if self._identity:
            out[:] = batch
            self._last[:] = batch[-1]
            self._n += total
            return out
        done = 0
        while done < total:
            if self._count == self._capacity:
                self._absorb()
            count = self._count
            chunk = min(total - done, self._capacity - count)
            segment = batch[done : done + chunk]
            np.subtract(segment[0], self._last, out=self._buffer[count])
            np.subtract(segment[1:], segment[:-1], out=self._buffer[count + 1 : count + chunk])
            self._last[:] = segment[-1]
            np.matmul(
                self._output_table[count + 1 : count + chunk + 1],
                self._memory,
                out=out[done : done + chunk],
            )
            self._count = count + chunk
            done += chunk
        self._n += total
        return out


def fractional_derivative(
    beta: float, step_s: float, channels: int = 1, method: str = "soe"
) -> FullMemoryGL | SoeGL:
    """Make a streaming D^beta operator: ``method="soe"`` (O(1) per step) or ``"full"``.

    beta is dimensionless in [0, 1), step_s the sample period in seconds; the operator maps
    samples in [u] to D^beta in [u] s^-beta.
    """
    if method == "soe":
        return SoeGL(beta, step_s, channels)
    if method == "full":
        return FullMemoryGL(beta, step_s, channels)
    raise ValueError(f"method must be 'soe' or 'full', got {method!r}")


def _main() -> None:
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(description="Fit the shipped SOE kernels")
    parser.add_argument("--write-kernels", action="store_true",
                        help="overwrite fosmc_link/control/fosmc/kernels.py")
    args = parser.parse_args()
    text = kernels_module_text()
    if args.write_kernels:
        target = Path(__file__).with_name("kernels.py")
        target.write_text(text)
        print(f"wrote {target}")
    else:
        print(text, end="")


if __name__ == "__main__":
    _main()
