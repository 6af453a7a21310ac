"""Benchmark of the controllers' step cost against flight length (FOSMC SOE / full GL, SMC, PID).

Usage: python benchmarks/bench_controller.py [--json out.json] [--quick]

What is measured: microseconds per `controller.update(state, ref)` at 250 Hz after a flight
of 1 s, 10 s, 60 s, 300 s and 1800 s (n = 250 ... 450,000 steps), for

* fosmc:tuned (SOE)  - the shipped `tuned` preset, O(1) sum-of-exponentials D^beta;
* fosmc:tuned (full) - the same with `fractional_method="full"` (exact GL, O(n) per step),
  stepped for real only while a step stays under 2 ms and the time budget allows (300 s); the
  1800 s figure, when shown with '*', is measured after padding the operator's history to
  n = 450,000 increments (private state of FullMemoryGL: the cost of the O(n) dot product is
  right, the controller's output is not meaningful);
* fosmc:ft           - the fault-tolerant preset: the tuned law (SOE) plus the effectiveness
  estimate, the allocation and the yaw-surrender switch (flights up to 300 s);
* smc                - the `smc` preset (alpha = beta = 0: no fractional memory);
* pid                - the PX4-style cascade (fosmc_link.control.pid.PidController).

The plant is not flown: every controller gets the same synthetic, realistic input, a cycle
of 2,500 paper-frame VehicleStates (10 s at 250 Hz) hovering at (0, 0, 2) m with small
sinusoidal perturbations (position +- 2 cm, attitude +- 1.5 deg, consistent velocities, Euler
rates and body rates), and a Hover((0, 0, 2)) reference; states are built before timing.
Each controller is stepped continuously from n = 0; at each checkpoint the last `window`
steps (10,000 for the SOE run, fewer for the others) are timed in 10 blocks and the figure is
the median of the block means (block means include the SOE's every-32-steps absorb). A
separate instance of the same controller is stepped 2,000 times first (warm-up); at each
checkpoint it is reset and timed too, its blocks alternating with the long flight's, so that
the ratio of the two (flatness against a fresh controller) holds whatever the machine's speed
in those seconds: this VM's drifts by tens of percent over minutes, which the checkpoints'
own figures, timed minutes apart, do not escape.

Targets for fosmc:tuned (SOE), flat from 1 s to 30 min: <= 100 us per step (the
controller's first target) and <= 50 us per step (the speed target); fosmc:ft's worst
checkpoint against the speed target too. The figure is the
worst checkpoint; ratio = limit / figure, so ratio >= 1 means the target is met. The load
average is printed first: on a busy 2-core machine the figures are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from fosmc_link.control.fosmc.controller import FosmcController
from fosmc_link.control.fosmc.ft_controller import FtController
from fosmc_link.control.fosmc.ft_gains import FT
from fosmc_link.control.fosmc.law import preset
from fosmc_link.control.frames import VehicleState
from fosmc_link.control.model import QuadModel
from fosmc_link.control.pid import PidController
from fosmc_link.control.smc import PRESETS as SMC_PRESETS
from fosmc_link.control.trajectories import Hover

CONTROL_HZ = 250
DT = 1.0 / CONTROL_HZ
FLIGHTS_S = (1, 10, 60, 300, 1800)
CYCLE = 2_500  # states in the input cycle (10 s: every perturbation frequency is k * 0.1 Hz)
FULL_STOP_US = 2_000.0
TARGETS_US = {"first target": 100.0, "speed target": 50.0}
HOVER_M = (0.0, 0.0, 2.0)


def synthetic_states() -> list[VehicleState]:
    """Hover at HOVER_M with periodic perturbations; paper frame (x N, y W, z up)."""
    states = []
    amp_p, f_p = (0.02, 0.02, 0.01), (0.3, 0.5, 0.2)  # m, Hz
    amp_a, f_a = (math.radians(1.5), math.radians(1.5), math.radians(1.0)), (0.7, 1.1, 0.4)
    for k in range(CYCLE):
        t = k * DT
        pos, vel, ang, dang = [], [], [], []
        for i in range(3):
            w = 2.0 * math.pi * f_p[i]
            pos.append(HOVER_M[i] + amp_p[i] * math.sin(w * t + i))
            vel.append(amp_p[i] * w * math.cos(w * t + i))
            w = 2.0 * math.pi * f_a[i]
            ang.append(amp_a[i] * math.sin(w * t + 0.5 * i))
            dang.append(amp_a[i] * w * math.cos(w * t + 0.5 * i))
        phi, theta, _ = ang
        dphi, dtheta, dpsi = dang
        # body rates from Euler rates (inverse of Eq. 5), so both views agree
        body = [
            dphi - dpsi * math.sin(theta),
            dtheta * math.cos(phi) + dpsi * math.sin(phi) * math.cos(theta),
            -dtheta * math.sin(phi) + dpsi * math.cos(phi) * math.cos(theta),
        ]
        states.append(VehicleState(t_s=t, position_m=np.array(pos), velocity_m_s=np.array(vel),
                                   euler_rad=np.array(ang), euler_rate_rad_s=np.array(dang),
                                   body_rate_rad_s=np.array(body)))
    return states


def make(kind: str, model: QuadModel):
    if kind == "fosmc:tuned (SOE)":
        return FosmcController(model, preset("tuned"), DT, name="fosmc:tuned")
    if kind == "fosmc:tuned (full)":
        gains = preset("tuned").with_overrides({"fractional_method": "full"})
        return FosmcController(model, gains, DT, name="fosmc:tuned-full")
    if kind == "fosmc:ft":
        return FtController(model, FT, DT)
    if kind == "smc":
        return FosmcController(model, SMC_PRESETS["smc"], DT, name="smc:smc")
    if kind == "pid":
        return PidController(model, DT)
    raise ValueError(kind)


class Runner:
    """Steps one controller through the state cycle, untimed or in timed blocks."""

    def __init__(self, controller, states: list[VehicleState], ref) -> None:
        self.controller = controller
        self.states = states
        self.ref = ref
        self.n = 0

    def advance(self, steps: int) -> None:
        update, states, ref = self.controller.update, self.states, self.ref
        n = self.n
        for k in range(n, n + steps):
            update(states[k % CYCLE], ref)
        self.n = n + steps

    def timed(self, steps: int, blocks: int = 10) -> list[float]:
        """Microseconds per step of each of `blocks` consecutive blocks covering `steps`."""
        size = max(1, steps // blocks)
        out = []
        for _ in range(blocks):
            start = time.perf_counter()
            self.advance(size)
            out.append(1e6 * (time.perf_counter() - start) / size)
        return out


def timed_alternately(runner: Runner, fresh: Runner, steps: int,
                      blocks: int = 10) -> tuple[list[float], list[float]]:
    """`runner.timed` and the same for `fresh`, a new instance of the same controller reset
    to n = 0 first, block by block in turn: the ratio of the two is the cost of the flight's
    length alone, whatever the machine's speed in those seconds."""
    fresh.controller.reset()
    fresh.n = 0
    size = max(1, steps // blocks)
    late, early = [], []
    for _ in range(blocks):
        late += runner.timed(size, 1)
        early += fresh.timed(size, 1)
    return late, early


def pad_full_history(controller, n: int) -> bool:
    """Make the full-memory operator(s) hold n increments (zeros), cost only. Private state."""
    try:
        ops = [op for _, op in controller.law._groups]
        for op in ops:
            cap = op._capacity
            while cap < n + 20_000:
                cap *= 2
            op._grow(cap)
            # np.zeros maps untouched pages to the kernel's one zero page, which a dot
            # product reads from cache: write them, so the padded history costs real memory
            op._history.fill(0.0)
            op._n = n
        return True
    except AttributeError:
        return False


def estimate_s(rows: list[dict[str, object]], n_now: int, n_to: int) -> float:
    """Seconds to step from n_now to n_to, from a linear fit of cost against n (>= 0 slope)."""
    if not rows:
        return (n_to - n_now) * 200e-6
    n1, c1 = rows[-1]["n_steps"], rows[-1]["us_per_step"]
    slope = 0.0
    if len(rows) >= 2:
        n0, c0 = rows[-2]["n_steps"], rows[-2]["us_per_step"]
        slope = max(0.0, (c1 - c0) / (n1 - n0))
    return (n_to - n_now) * (c1 + slope * (0.5 * (n_to + n_now) - n1)) * 1e-6


def run_controller(kind: str, model: QuadModel, states, ref, checkpoints: list[int],
                   window: int, budget_s: float) -> list[dict[str, object]]:
    fresh = Runner(make(kind, model), states, ref)  # another instance: warm-up, reference
    fresh.advance(2_000)
    runner = Runner(make(kind, model), states, ref)
    rows: list[dict[str, object]] = []
    start = time.perf_counter()
    for n in checkpoints:
        w = min(n - runner.n, window)  # the window never reaches back before the last one
        padded = False
        if rows and rows[-1]["us_per_step"] > FULL_STOP_US:
            break
        est_s = estimate_s(rows, runner.n, n)
        if time.perf_counter() - start + est_s > budget_s:
            if "full" in kind and pad_full_history(runner.controller, n - w):
                runner.n = n - w
                padded = True
                w = min(w, 1_000)
            else:
                break
        runner.advance(n - w - runner.n)
        blocks, fresh_blocks = timed_alternately(runner, fresh, w)
        cost, fresh_cost = statistics.median(blocks), statistics.median(fresh_blocks)
        rows.append({"flight_s": n / CONTROL_HZ, "n_steps": n, "window_steps": w,
                     "us_per_step": cost, "min_block_us": min(blocks),
                     "max_block_us": max(blocks), "padded_history": padded,
                     "fresh_us_per_step": fresh_cost, "over_fresh": cost / fresh_cost})
    return rows


def ft_cost_ratio(model: QuadModel, states, ref, blocks: int = 20, size: int = 500) -> float:
    """Median over `blocks` of fosmc:ft's cost per step over fosmc:tuned's, the two fresh
    and stepped in alternate blocks of `size` steps (after a warm-up of one block each)."""
    ft = Runner(make("fosmc:ft", model), states, ref)
    tuned = Runner(make("fosmc:tuned (SOE)", model), states, ref)
    ft.advance(size)
    tuned.advance(size)
    ratios = [ft.timed(size, 1)[0] / tuned.timed(size, 1)[0] for _ in range(blocks)]
    return statistics.median(ratios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--quick", action="store_true",
                        help="flights up to 60 s (SOE, full) and 10 s (smc, pid); under 20 s")
    args = parser.parse_args()

    load = os.getloadavg()
    print(f"load average (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
          f" on {os.cpu_count()} CPUs; python {platform.python_version()}")
    model = QuadModel.default()
    states = synthetic_states()
    ref = Hover(HOVER_M).update(0.0)
    all_n = [s * CONTROL_HZ for s in FLIGHTS_S]
    if args.quick:
        plan = {"fosmc:tuned (SOE)": (all_n[:3], 2_500, 30.0),
                "fosmc:tuned (full)": (all_n[:3], 1_000, 6.0),
                "fosmc:ft": (all_n[:3], 2_500, 20.0),
                "smc": (all_n[:2], 1_000, 3.0), "pid": (all_n[:2], 1_000, 3.0)}
    else:
        plan = {"fosmc:tuned (SOE)": (all_n, 10_000, 600.0),
                "fosmc:tuned (full)": (all_n, 2_500, 25.0),
                "fosmc:ft": (all_n[:4], 10_000, 300.0),
                "smc": (all_n[:3], 5_000, 5.0), "pid": (all_n[:3], 5_000, 5.0)}
    results: dict[str, list[dict[str, object]]] = {}
    for kind, (checkpoints, window, budget) in plan.items():
        t0 = time.perf_counter()
        results[kind] = run_controller(kind, model, states, ref, checkpoints, window, budget)
        print(f"  {kind}: {time.perf_counter() - t0:.1f} s", flush=True)

    print(f"\nus per update(state, ref) at {CONTROL_HZ} Hz after a flight of ... "
          "(median of 10 block means; * = padded history, cost only)")
    print(f"{'controller':<20}" + "".join(f"{f'{s} s':>10}" for s in FLIGHTS_S))
    for kind, rows in results.items():
        by_n = {r["n_steps"]: r for r in rows}
        cells = []
        for n in all_n:
            r = by_n.get(n)
            cells.append("-" if r is None else
                         f"{r['us_per_step']:.1f}{'*' if r['padded_history'] else ''}")
        print(f"{kind:<20}" + "".join(f"{c:>10}" for c in cells))

    soe = results["fosmc:tuned (SOE)"]
    worst = max(r["us_per_step"] for r in soe)
    longest = soe[-1]
    table = []
    print(f"\nTargets, fosmc:tuned (SOE), worst checkpoint from 1 s to {longest['flight_s']:g} s"
          " (ratio = limit / figure, >= 1 meets the target)")
    print(f"{'target':<28} {'figure us':>10} {'limit us':>9} {'ratio':>6}")
    for name, limit in TARGETS_US.items():
        table.append({"target": f"fosmc tuned step ({name})", "figure_us": worst,
                      "limit_us": limit, "ratio": limit / worst,
                      "ratio_definition": "limit / figure"})
        print(f"{'step cost <= ' + f'{limit:g} us ({name})':<28} {worst:>10.1f} {limit:>9.0f}"
              f" {limit / worst:>6.2f}")
    ft_worst = max(r["us_per_step"] for r in results["fosmc:ft"])
    limit = TARGETS_US["speed target"]
    table.append({"target": "fosmc ft step (speed target)", "figure_us": ft_worst,
                  "limit_us": limit, "ratio": limit / ft_worst,
                  "ratio_definition": "limit / figure"})
    print(f"{'fosmc:ft step <= ' + f'{limit:g} us':<28} {ft_worst:>10.1f} {limit:>9.0f}"
          f" {limit / ft_worst:>6.2f}")
    ft_over_tuned = ft_cost_ratio(model, states, ref)
    print(f"fosmc:ft over fosmc:tuned (SOE), fresh instances timed in alternate blocks: "
          f"{ft_over_tuned:.2f}x (a ratio holds whatever the machine's load)")
    ten_s = next((r for r in soe if r["n_steps"] == 10 * CONTROL_HZ), soe[0])
    growth = longest["us_per_step"] / ten_s["us_per_step"]
    print(f"flatness: {longest['flight_s']:g} s / {ten_s['flight_s']:g} s = {growth:.2f}x "
          "(checkpoints timed minutes apart)")
    over = [r["over_fresh"] for r in soe]
    print("flatness against a fresh controller timed in alternate blocks, per checkpoint: "
          + ", ".join(f"{x:.2f}x" for x in over) + f"; worst {max(over):.2f}x")

    end_load = os.getloadavg()
    print(f"load average at the end: {end_load[0]:.2f} {end_load[1]:.2f} {end_load[2]:.2f}")

    if args.json is not None:
        out = {"benchmark": "controller", "loadavg": load, "loadavg_end": end_load,
               "quick": args.quick, "control_hz": CONTROL_HZ, "results": results, "targets": table,
               "soe_growth_longest_over_10s": growth,
               "soe_worst_over_fresh": max(over), "ft_over_tuned": ft_over_tuned}
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
