"""Benchmark of the JSBSim plant (sitl.plant.JsbsimQuad): physics step rate, state() cost, memory.

Usage: python benchmarks/bench_plant.py [--json out.json] [--quick]

What is measured (one JsbsimQuad at 1 kHz, 100 m above the terrain, default vehicle):

* bare JSBSim: `plant._fdm.run()` called directly with the motor commands held (the floor
  that no wrapper can beat);
* wrapper: `plant.step(cmd)` with a new 4-value Python list every call (hover command plus a
  small sinusoid per motor), which is what the bridge does at every physics step; also the
  same with a (4,) numpy array, the type the fault injector hands over;
* `plant.state()`: microseconds per call after a step (the bridge calls it once per control
  tick; a second call in the same step reuses the reading): blocks of step(None) + state()
  minus blocks of step(None) alone;
* peak memory of this process (resource.getrusage ru_maxrss) at the end.

Each figure is the median over repeats of a timed block (after one warm-up block); the
vehicle is reset outside the timed region before every block so that it is always near
hover (a held or perturbed command makes it drift away within seconds).

Target (plant throughput): wrapper `step(cmd)` >= 40,000 steps/s. The ratio column is
figure / limit for rates, so ratio >= 1 means the target is met; the bare rate is shown against
the same limit for reference. There is no limit for state() and memory (ratio '-').
The machine may be busy: the load average is printed first so a reader can judge.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from sitl.plant import JsbsimQuad

TARGET_STEPS_PER_S = 40_000.0


def make_commands(hover: float, count: int) -> list[list[float]]:
    """A changing command per step: hover +- 2 % sinusoids, a different phase per motor."""
    return [[hover + 0.02 * math.sin(2.0 * math.pi * (k / 500.0) + i) for i in range(4)]
            for k in range(count)]


def timed_blocks(plant: JsbsimQuad, body, repeats: int) -> list[float]:
    """Seconds per block: one warm-up block, then `repeats` timed ones, reset between."""
    times = []
    for r in range(repeats + 1):
        plant.reset()
        start = time.perf_counter()
        body()
        elapsed = time.perf_counter() - start
        if r:
            times.append(elapsed)
    return times


def bench(block: int, repeats: int) -> dict[str, object]:
    plant = JsbsimQuad(terrain_below_home_m=100.0)
    hover = plant.params.hover_command
    cmds = make_commands(hover, block)
    cmds_np = [np.array(c) for c in cmds]
    fdm_run = plant._fdm.run
    step = plant.step

    def bare() -> None:
        for _ in range(block):
            fdm_run()

    def wrapper_list() -> None:
        for c in cmds:
            step(c)

    def wrapper_numpy() -> None:
        for c in cmds_np:
            step(c)

    bare_t = timed_blocks(plant, bare, repeats)
    list_t = timed_blocks(plant, wrapper_list, repeats)
    numpy_t = timed_blocks(plant, wrapper_numpy, repeats)

    calls = 2_000
    state = plant.state

    # state() reads JSBSim once per step (a second call in the same step reuses that
    # reading), so each call follows a step, and the steps alone are timed and subtracted
    def steps_states() -> None:
        for _ in range(calls):
            step(None)
            state()

    def steps_only() -> None:
        for _ in range(calls):
            step(None)

    both_t = timed_blocks(plant, steps_states, repeats)
    steps_t = timed_blocks(plant, steps_only, repeats)
    state_t = [max(0.0, a - b) for a, b in zip(sorted(both_t), sorted(steps_t), strict=True)]
    plant.step(cmds[0])
    s = plant.state()
    assert np.all(np.isfinite(s.position_ned_m)), "plant state is not finite"
    clamped = plant.counters.clamped_commands
    plant.close()

    bare_rate = block / statistics.median(bare_t)
    list_rate = block / statistics.median(list_t)
    numpy_rate = block / statistics.median(numpy_t)
    return {
        "block_steps": block,
        "repeats": repeats,
        "bare_run_steps_per_s": bare_rate,
        "step_list_steps_per_s": list_rate,
        "step_numpy_steps_per_s": numpy_rate,
        "step_list_overhead_us": 1e6 * (1.0 / list_rate - 1.0 / bare_rate),
        "state_us": 1e6 * statistics.median(state_t) / calls,
        "bare_run_spread": [block / max(bare_t), block / min(bare_t)],
        "step_list_spread": [block / max(list_t), block / min(list_t)],
        "clamped_commands": clamped,
    }


def peak_rss_mib() -> float:
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux, bytes on macOS
    return kib / 1024.0 / (1024.0 if sys.platform == "darwin" else 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--quick", action="store_true", help="fewer repeats (under 20 s)")
    args = parser.parse_args()

    load = os.getloadavg()
    print(f"load average (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
          f" on {os.cpu_count()} CPUs; python {platform.python_version()}")
    block, repeats = (5_000, 5) if args.quick else (10_000, 21)
    r = bench(block, repeats)
    r["peak_rss_mib"] = peak_rss_mib()

    rows = [
        ("bare JSBSim run(), commands held", r["bare_run_steps_per_s"], "steps/s",
         TARGET_STEPS_PER_S),
        ("wrapper step(list), changing cmd", r["step_list_steps_per_s"], "steps/s",
         TARGET_STEPS_PER_S),
        ("wrapper step(ndarray), changing cmd", r["step_numpy_steps_per_s"], "steps/s",
         TARGET_STEPS_PER_S),
        ("wrapper overhead over bare run()", r["step_list_overhead_us"], "us/step", None),
        ("state()", r["state_us"], "us/call", None),
        ("peak memory (ru_maxrss)", r["peak_rss_mib"], "MiB", None),
    ]
    r["table"] = []
    print(f"\nJsbsimQuad at 1 kHz: median of {repeats} blocks of {block} steps"
          " (ratio = figure / limit, >= 1 meets the target)")
    print(f"{'measure':<38} {'figure':>11} {'unit':<8} {'limit':>8} {'ratio':>6}")
    for name, value, unit, limit in rows:
        ratio = None if limit is None else value / limit
        lim = "-" if limit is None else f"{limit:,.0f}"
        rat = "-" if ratio is None else f"{ratio:.2f}"
        print(f"{name:<38} {value:>11,.1f} {unit:<8} {lim:>8} {rat:>6}")
        r["table"].append({"measure": name, "figure": value, "unit": unit, "limit": limit,
                           "ratio": ratio, "ratio_definition": "figure / limit"})
    lo, hi = r["step_list_spread"]
    print(f"(step(list) spread over repeats: {lo:,.0f} .. {hi:,.0f} steps/s)")

    end_load = os.getloadavg()
    print(f"load average at the end: {end_load[0]:.2f} {end_load[1]:.2f} {end_load[2]:.2f}")

    if args.json is not None:
        out = {"benchmark": "plant", "loadavg": load, "loadavg_end": end_load,
               "quick": args.quick, "results": r}
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
