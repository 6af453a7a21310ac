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
  so each step costs O(1); `fosmc_link.control.fosmc.soe_fit` fits that kernel.

SoeGL is what every preset flies; FullMemoryGL is the exact reference (the gain
`fractional_method = "full"`, and the tests' yardstick). `step` (an array) and
`step_floats` (a list of floats: the control law's path) take one sample through the same
update; `SoeGL.run` takes many at once.

beta = 0 gives the identity (D^0 f = f) in both classes: the integer-order baseline.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fosmc_link.control.fosmc.gl_checks import (
    FloatArray,
    check_beta,
    check_channels,
    check_step,
    checked_floats,
    coerce_batch,
    coerce_sample,
)
from fosmc_link.control.fosmc.soe_fit import EXACT_LAGS, gl_increment_weights, soe_kernel

__all__ = [
    "FullMemoryGL",
    "SoeGL",
    "fractional_derivative",
    "gl_increment_weights",
]

#: Exponential states are advanced in blocks of this many steps; between two block updates
#: the newest increments sit in a buffer with their exact weights, so lags up to
#: EXACT_LAGS + ABSORB_BLOCK - 1 = 63 use exact weights part of the time.
ABSORB_BLOCK = 32
#: States smaller than this (in the units of the input) are set to 0 at each block update:
#: decaying states would otherwise pass through float64 subnormals, which are ~100x slower.
#: Their contribution to D^beta is below 1e-280 h^-beta [u] s^-beta.
_FLUSH_BELOW = 1e-280


class _StreamingGL:
    """What both evaluators share: the checked order, step and channel count."""

    def __init__(self, beta: float, step_s: float, channels: int) -> None:
        self._beta = check_beta(beta)
        self._step_s = check_step(step_s)
        self._channels = check_channels(channels)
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
        return self.step(np.array(checked_floats(values, self._channels))).tolist()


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
        sample = coerce_sample(value, self._channels, self._scalar_buffer)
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
            kernel = soe_kernel(self._beta, self._rel_tol, self._max_steps)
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
        # step_floats' views: the memory as one row of doubles, where the buffer starts in it,
        # and the last sample
        self._flat_memory = memoryview(self._memory.reshape(-1))
        self._buffer_at = n_exp * self._channels
        self._last_floats = memoryview(self._last)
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
        sample = coerce_sample(value, self._channels, self._scalar_buffer)
        return np.array(self.step_floats(sample.tolist()))

    def step_floats(self, values: list[float]) -> list[float]:
        """`step` for `channels` floats, as floats: the implementation (the control law's
        path; `step` wraps it in arrays). ValueError, without changing the state, for a wrong
        count or a non-finite value."""
        checked_floats(values, self._channels)
        self._n += 1
        if self._identity:
            return [float(v) for v in values]
        if self._count == self._capacity:
            self._absorb()
        count = self._count
        # the increment written as floats through memoryviews: np.subtract's numbers, without
        # two conversions of a list to an array (a quarter of the step, 1.9 us against 2.5)
        flat, last = self._flat_memory, self._last_floats
        at = self._buffer_at + count * self._channels
        for i, v in enumerate(values):
            flat[at + i] = v - last[i]
            last[i] = v
        self._count = count + 1
        # ndarray.dot: the same product as @, without the ufunc machinery (half the cost)
        return self._output_rows[count + 1].dot(self._memory).tolist()

    def run(self, values: npt.ArrayLike) -> FloatArray:
        """Take n samples at once, values shape (n, channels) (or (n,) for one channel).

        Returns D^beta at those n samples, shape (n, channels), and leaves the operator in the
        same state as n calls of :meth:`step`; the results equal those of ``step`` up to
        float64 rounding (the same weights and states, summed by a matrix product instead of
        one dot product per step). Raises ValueError before any update if a value is bad.
        """
        batch = coerce_batch(values, self._channels)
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
