"""Benchmark of fosmc_link.control.fosmc.fractional: construction time, per-step cost,
long-record accuracy.

Usage: python benchmarks/bench_fractional.py [--json out.json] [--figure errors.png]

* construction: SoeGL(beta, 1 ms) with the kernel-fit cache cleared (a new beta), median of 5;
* per-step cost (microseconds per call, 4 channels) of SoeGL.step_floats and
  FullMemoryGL.step_floats (a list of floats in and out: the control law's path; `step`, the
  array API, wraps it) after n = 1e3, 1e4, 1e5 samples of history: median over blocks of
  calls (block time / calls); FullMemoryGL only while it stays under 5 ms per step;
* accuracy: SoeGL over 1.8e6 steps at h = 1 ms against the exact GL sum (FFT convolution),
  error_n = |D_soe - D_ref| / (h^-beta sum_k b_k |Delta f_{n-k}|), max over channels and over
  n, in all and for n in each decade (the error against n);
* closed forms: D^beta 1 = t^-beta / Gamma(1 - beta) and D^beta t = t^(1-beta) / Gamma(2 - beta)
  (Riemann-Liouville from t = 0), relative error at t_n = n h, n = 10 ... 1e6, of the exact GL
  sum (in closed form too: h^-beta b_n and h^(1-beta) poch(n, 1 - beta) / Gamma(2 - beta), from
  scipy.special, not from fosmc_link) and of SoeGL: the first-order error of the GL
  definition itself, which SoeGL must reproduce, not improve on.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from scipy import special
from scipy.signal import fftconvolve

from fosmc_link.control.fosmc import soe_fit
from fosmc_link.control.fosmc.fractional import FullMemoryGL, SoeGL, gl_increment_weights

BETAS = (0.1, 0.2, 0.4, 0.6, 0.8, 0.9)
HISTORY_STEPS = (1_000, 10_000, 100_000)
CHANNELS = 4
LONG_RECORD = 1_800_000
#: n at which the closed forms are compared, and the decades of the long record's error
CLOSED_FORM_STEPS = (10, 100, 1_000, 10_000, 100_000, 1_000_000)
DECADES = (10, 100, 1_000, 10_000, 100_000, 1_000_000, LONG_RECORD)
FULL_LIMIT_US = 5_000.0


def construction_times() -> list[dict[str, float]]:
    rows = []
    for beta in BETAS:
        fresh = []
        for _ in range(5):
            # a new process's first operator of this beta: a fit, or the shipped kernel
            soe_fit.soe_kernel.cache_clear()
            soe_fit._fit_soe_kernel.cache_clear()
            start = time.perf_counter()
            operator = SoeGL(beta, 1e-3, CHANNELS)
            fresh.append(time.perf_counter() - start)
        cached = []
        for _ in range(5):
            start = time.perf_counter()
            SoeGL(beta, 1e-3, CHANNELS)
            cached.append(time.perf_counter() - start)
        rows.append(
            {
                "beta": beta,
                "construction_ms": 1e3 * statistics.median(fresh),
                "construction_cached_ms": 1e3 * statistics.median(cached),
                "n_exponentials": operator.n_exponentials,
                "exact_lags": operator.exact_lags,
                "kernel_rel_error": operator.kernel_rel_error,
                "shipped": (beta, 1e-8, 10_000_000) in soe_fit.SHIPPED_KERNELS,
            }
        )
    return rows


def per_step_us(
    operator: FullMemoryGL | SoeGL, sample: np.ndarray, block: int, blocks: int
) -> float:
    step, sample = operator.step_floats, sample.tolist()
    costs = []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(block):
            step(sample)
        costs.append((time.perf_counter() - start) / block)
    return 1e6 * statistics.median(costs)


def step_costs() -> list[dict[str, float | int | None]]:
    rng = np.random.default_rng(0)
    sample = rng.normal(size=CHANNELS)
    rows = []
    full: FullMemoryGL | None = FullMemoryGL(0.4, 1e-3, CHANNELS)
    for n in HISTORY_STEPS:
        soe = SoeGL(0.4, 1e-3, CHANNELS)
        soe.run(rng.normal(size=(n, CHANNELS)))
        soe_us = per_step_us(soe, sample, block=1_000, blocks=30)
        full_us = None
        if full is not None:
            while full.n_steps < n:
                full.step(rng.normal(size=CHANNELS))
            full_us = per_step_us(full, sample, block=50, blocks=11)
            if full_us > FULL_LIMIT_US:
                full = None
        rows.append({"history_steps": n, "soe_step_us": soe_us, "full_step_us": full_us})
    return rows


def signals(step_s: float, count: int) -> np.ndarray:
    t = np.arange(count) * step_s
    duration = count * step_s
    switching = np.sign(np.sin(2.0 * np.pi * t / (duration / 3.3)))
    smooth = 0.3 + np.sin(2.0 * np.pi * t / 7.7) + 0.5 * np.sin(2.0 * np.pi * t / (duration / 2.1))
    return np.stack([np.ones(count), switching, smooth], axis=1)


def long_record_errors(step_s: float = 1e-3) -> list[dict[str, float]]:
    values = signals(step_s, LONG_RECORD)
    increments = np.diff(values, axis=0, prepend=np.zeros((1, values.shape[1])))
    both = np.concatenate([increments, np.abs(increments)], axis=1)
    silent = np.cumsum(np.abs(increments), axis=0) == 0.0
    rows = []
    for beta in (0.1, 0.4, 0.9):
        operator = SoeGL(beta, step_s, values.shape[1])
        start = time.perf_counter()
        output = operator.run(values)
        run_s = time.perf_counter() - start
        weights = gl_increment_weights(beta, LONG_RECORD)
        conv = fftconvolve(weights[:, None], both, axes=0)[:LONG_RECORD] * step_s**-beta
        reference, scale = conv[:, :3], conv[:, 3:]
        err = np.where(silent, 0.0, np.abs(output - reference) / np.where(silent, 1.0, scale))
        worst = err.max(axis=1)
        rows.append(
            {
                "beta": beta,
                "step_s": step_s,
                "steps": LONG_RECORD,
                "max_rel_error": float(worst.max()),
                # n from the decade's start (0 for the first) to below its end
                "max_rel_error_by_n": [
                    {"n_from": lo, "n_to": hi, "max_rel_error": float(worst[lo:hi].max())}
                    for lo, hi in zip((0, *DECADES[:-1]), DECADES, strict=True)],
                "run_us_per_step": 1e6 * run_s / LONG_RECORD,
            }
        )
    return rows


def closed_form_errors(step_s: float = 1e-3) -> list[dict[str, object]]:
    """Relative errors against the closed forms of D^beta 1 and D^beta t at n h (see above),
    for n on a grid of 16 points per decade from 1 to 1e6 that holds CLOSED_FORM_STEPS."""
    count = CLOSED_FORM_STEPS[-1] + 1
    grid = np.unique(np.round(np.logspace(0, 6, 97)).astype(int))
    assert set(CLOSED_FORM_STEPS) <= set(grid.tolist())
    n = grid.astype(float)
    t = n * step_s
    rows = []
    for beta in (0.1, 0.4, 0.9):
        operator = SoeGL(beta, step_s, 2)
        samples = np.stack([np.ones(count), np.arange(count) * step_s], axis=1)
        soe = operator.run(samples)[grid, :]
        exact = {"1": t**-beta / special.gamma(1 - beta),
                 "t": t ** (1 - beta) / special.gamma(2 - beta)}
        gl = {"1": step_s**-beta * special.poch(n + 1, -beta) / special.gamma(1 - beta),
              "t": step_s ** (1 - beta) * special.poch(n, 1 - beta) / special.gamma(2 - beta)}
        for column, signal in enumerate(("1", "t")):
            rows.append({
                "beta": beta, "signal": signal, "step_s": step_s,
                "n": grid.tolist(),
                "gl_rel_error": (np.abs(gl[signal] - exact[signal]) / exact[signal]).tolist(),
                "soe_rel_error": (np.abs(soe[:, column] - exact[signal])
                                  / exact[signal]).tolist(),
                "soe_vs_gl_rel": (np.abs(soe[:, column] - gl[signal]) / gl[signal]).tolist(),
            })
    return rows


def write_figure(rows: list[dict[str, object]], path: Path) -> None:
    """The closed-form errors against n, one panel per signal, log-log (matplotlib's
    object-oriented API on the Agg canvas, as fosmc_link.experiment.plots draws)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    colours = {0.1: "tab:blue", 0.4: "tab:orange", 0.9: "tab:green"}
    titles = {"1": r"$D^\beta\,1 = t^{-\beta}/\Gamma(1-\beta)$",
              "t": r"$D^\beta\,t = t^{1-\beta}/\Gamma(2-\beta)$"}
    for ax, signal in zip(axes, ("1", "t"), strict=True):
        for row in rows:
            if row["signal"] != signal:
                continue
            n, c, b = row["n"], colours[row["beta"]], row["beta"]
            ax.loglog(n, row["gl_rel_error"], color=c, lw=1.6,
                      label=rf"exact GL sum, $\beta$ = {b:g}")
            ax.loglog(n[::6], row["soe_rel_error"][::6], "o", color=c, ms=4, mfc="none",
                      label=rf"SoeGL, $\beta$ = {b:g}")
            # SoeGL's weights are exact for lags up to 32-63 (EXACT_LAGS, ABSORB_BLOCK): there
            # it differs from the sum by rounding only; a zero difference is left out
            gap = np.where(np.asarray(row["soe_vs_gl_rel"]) > 0, row["soe_vs_gl_rel"], np.nan)
            ax.loglog(n, gap, ":", color=c, lw=1.2, label=rf"|SoeGL - GL| / GL, $\beta$ = {b:g}")
        ax.set_title(titles[signal], fontsize=10)
        ax.set_xlabel("step n (t = n h, h = 1 ms)")
        ax.grid(True, which="major", lw=0.4, alpha=0.5)
    axes[0].set_ylabel("relative error")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=7, frameon=False)
    fig.suptitle("Grünwald-Letnikov D$^\\beta$ against closed forms: the exact sum's error is "
                 "$\\beta(1-\\beta)/(2n)$\n(so $\\beta$ = 0.1 and 0.9 coincide), and SoeGL "
                 "reproduces the sum to within 2e-9", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)


def _n_label(n: int) -> str:
    """10 -> '1e1', 1_800_000 -> '1.8e6'."""
    mantissa, exponent = f"{n:.1e}".split("e")
    return f"{mantissa.removesuffix('.0')}e{int(exponent)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--figure", type=Path,
                        help="draw the errors against the closed forms into this PNG")
    args = parser.parse_args()

    results = {
        "construction": construction_times(),
        "step_cost": step_costs(),
        "accuracy": long_record_errors(),
        "closed_forms": closed_form_errors(),
    }

    print("SoeGL construction (new beta, h = 1 ms, 4 channels)")
    print(f"{'beta':>6} {'fresh ms':>9} {'cached ms':>10} {'L':>4} {'K0':>4} {'kernel err':>11}"
          "  kernel")
    for row in results["construction"]:
        print(
            f"{row['beta']:6.2f} {row['construction_ms']:9.2f}"
            f" {row['construction_cached_ms']:10.3f} {row['n_exponentials']:4d}"
            f" {row['exact_lags']:4d} {row['kernel_rel_error']:11.2e}"
            f"  {'shipped (no fit)' if row['shipped'] else 'fitted'}"
        )
    print("\nPer-step cost, 4 channels, beta = 0.4 (median, us per call)")
    print(f"{'history n':>10} {'SoeGL':>11} {'FullMemoryGL':>18}  (step_floats, us)")
    for row in results["step_cost"]:
        full = "-" if row["full_step_us"] is None else f"{row['full_step_us']:.1f}"
        print(f"{row['history_steps']:10d} {row['soe_step_us']:11.2f} {full:>18}")
    print(f"\nSoeGL vs exact GL sum over {LONG_RECORD} steps at h = 1 ms (3 signals)")
    print(f"{'beta':>6} {'max rel err':>12} {'run() us/step':>14}")
    for row in results["accuracy"]:
        print(f"{row['beta']:6.2f} {row['max_rel_error']:12.2e} {row['run_us_per_step']:14.3f}")
    print("\nThe same error against n: max rel err for n below ...")
    print(f"{'beta':>6}" + "".join(f"{_n_label(hi):>9}" for hi in DECADES))
    for row in results["accuracy"]:
        print(f"{row['beta']:6.2f}" + "".join(f"{d['max_rel_error']:9.1e}"
                                             for d in row["max_rel_error_by_n"]))
    print("\nAgainst closed forms at t = n h, h = 1 ms: D^beta 1 = t^-beta / Gamma(1 - beta), "
          "D^beta t = t^(1-beta) / Gamma(2 - beta);\nrelative error of the exact GL sum (its "
          "first-order error), of SoeGL, and SoeGL against the exact GL sum")
    print(f"{'beta':>6} {'f':>2} {'method':>9}"
          + "".join(f"{'n=' + _n_label(k):>9}" for k in CLOSED_FORM_STEPS))
    for row in results["closed_forms"]:
        at = [row["n"].index(k) for k in CLOSED_FORM_STEPS]
        for key, label in (("gl_rel_error", "GL"), ("soe_rel_error", "SoeGL"),
                           ("soe_vs_gl_rel", "SoeGL-GL")):
            print(f"{row['beta']:6.2f} {row['signal']:>2} {label:>9}"
                  + "".join(f"{row[key][i]:9.1e}" for i in at))

    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    if args.figure is not None:
        write_figure(results["closed_forms"], args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
