"""The sum-of-exponentials (SOE) kernel of `fosmc_link.control.fosmc.fractional.SoeGL`: the
Grünwald-Letnikov weights b_k and their fit b_k ~ sum_l c_l lambda_l^k for lags k > EXACT_LAGS.

The b_k are completely monotone,

    b_k = (sin(pi beta) / pi) int_0^1 t^k t^-beta (1 - t)^(beta - 1) dt,

and with t = exp(-e^x) a trapezoid rule in x gives positive weights c_l and nodes
lambda_l in (0, 1) (Beylkin-Monzon; Jiang et al., CiCP 2017). Nodes closer to t = 1 than
the fit horizon needs are merged by a 4-point Gauss rule of their discrete measure, and
nodes whose contribution at lag K0 is negligible are dropped. The fit is checked against
the exact b_k for K0 < k <= max_steps and cached per (beta, rel_tol, max_steps).

The kernels every FOSMC preset needs are shipped, fitted once, in
`fosmc_link/control/fosmc/kernels.py`; `python -m fosmc_link.control.fosmc.soe_fit
--write-kernels` writes that file again (without the flag it prints it).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from fosmc_link.control.fosmc.gl_checks import FloatArray, check_beta

#: K0 of SoeGL: lags k <= K0 always use exact weights; the SOE is fitted for k > K0.
EXACT_LAGS = 32
#: Gauss nodes that replace the trapezoid nodes with lambda closest to 1.
_GAUSS_NODES = 4
#: Below this index the weights come from the long-double recurrence, above it from
#: scipy.special.poch (asymptotic branch, relative error ~1e-15).
_RECURRENCE_LIMIT = 16384
_MAX_FIT_ATTEMPTS = 4


def gl_increment_weights(beta: float, n: int) -> FloatArray:
    """Increment weights b_0..b_{n-1} of the GL sum (dimensionless).

    b_k = Gamma(k + 1 - beta) / (Gamma(1 - beta) k!): b_0 = 1, positive, decreasing,
    b_k ~ k^-beta / Gamma(1 - beta). The first 16384 come from the recurrence
    b_k = b_{k-1} (k - beta) / k in long double, the rest from ``scipy.special.poch``;
    both are accurate to a few ulp. beta = 0 gives all ones.
    """
    order = check_beta(beta)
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
        from scipy import special  # here: importing scipy costs a process 0.2 s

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


class SoeKernel(NamedTuple):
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
def soe_kernel(beta: float, rel_tol: float, max_steps: int) -> SoeKernel:
    """The kernel SoeGL uses: the shipped fit (`fosmc_link.control.fosmc.kernels`, generated by
    `python -m fosmc_link.control.fosmc.soe_fit --write-kernels`) when there is one for these
    three arguments, else a fresh `_fit_soe_kernel`. Every FOSMC preset's beta is shipped: a
    process that flies one never imports scipy, which was most of the controller's
    start-up. tests/test_fractional.py checks the shipped kernels against a fresh fit and
    against the exact weights."""
    from fosmc_link.control.fosmc.kernels import KERNELS

    shipped = KERNELS.get((float(beta), float(rel_tol), int(max_steps)))
    if shipped is None:
        return _fit_soe_kernel(beta, rel_tol, max_steps)
    decay, weight = np.array(shipped[0]), np.array(shipped[1])
    decay.setflags(write=False)
    weight.setflags(write=False)
    return SoeKernel(decay=decay, weight=weight, max_rel_error=shipped[2])


#: the kernels shipped in fosmc_link/control/fosmc/kernels.py: every preset's beta, SoeGL's defaults
SHIPPED_KERNELS = ((0.4, 1e-8, 10_000_000),)


def kernels_module_text() -> str:
    """fosmc_link/control/fosmc/kernels.py as `--write-kernels` writes it: fresh fits of
    SHIPPED_KERNELS, every float in repr form (exact)."""
    lines = ['"""Fitted SOE kernels of `fosmc_link.control.fosmc.fractional` (decay, weight,',
             "max relative error) per (beta, rel_tol, max_steps). Generated by",
             "`python -m fosmc_link.control.fosmc.soe_fit",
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
def _fit_soe_kernel(beta: float, rel_tol: float, max_steps: int) -> SoeKernel:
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
            return SoeKernel(decay=decay, weight=weight, max_rel_error=error)
        budget /= 10.0
    raise ValueError(
        f"cannot fit the GL kernel for beta={beta} to rel_tol={rel_tol:g} over "
        f"max_steps={max_steps} in float64 (best {best_error:.2e}); raise rel_tol or lower "
        "max_steps"
    )


def main() -> None:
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
    main()
