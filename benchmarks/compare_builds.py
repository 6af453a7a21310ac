"""Speed of two builds of fosmc-link, interleaved in one run: before and after a change.

Usage:
    python benchmarks/compare_builds.py OLD_PYTHON NEW_PYTHON [--rounds 6] [--json F]

Each PYTHON is the interpreter of a venv where one build is installed (for a refactor:
`pip install .` of the commit before in one venv, of the commit after in another). Every
figure is measured in a fresh process of that interpreter, and the two builds alternate
within each round (ABAB, then BABA), so that a slow spell of the machine falls on both:

* step_us - the FOSMC `tuned` controller's `update(state, ref)` at 250 Hz, hovering with
  small perturbations: median of 10 block means of 1,000 steps after 2,000 warm-up steps;
* in_process_rtf - Example 2 (`fosmc-link run paper-example-2 --in-process`), the
  real-time factor of its closed loop as summary.json reports it;
* mavlink_rtf - the same flight in lockstep over UDP between the two processes.

The result is new / old for each figure, from the pairs of each round (their median), with
step_us inverted so that every ratio >= 1 means the new build is as fast or faster. Builds
of the flat layout (fosmc_link.controller, fosmc_link.factory) and of the layered one
(fosmc_link.control) are both understood.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

STEP_SNIPPET = r"""
import math, statistics, time
try:
    from fosmc_link.control.registry import build_controller
    from fosmc_link.control.frames import VehicleState
    from fosmc_link.control.trajectories import Hover
except ImportError:  # the flat layout
    from fosmc_link.factory import build_controller
    from fosmc_link.frames import VehicleState
    from fosmc_link.trajectories import Hover
import numpy as np
ctl = build_controller({"kind": "fosmc", "preset": "tuned"}, 250)
ref_traj = Hover((0.0, 0.0, 2.0))
states = []
for k in range(2500):
    t = k / 250
    a = 2 * math.pi * 0.1 * t
    pos = np.array([0.02 * math.sin(a), 0.02 * math.cos(3 * a), 2 + 0.02 * math.sin(2 * a)])
    vel = np.array([0.02 * 0.2 * math.pi * math.cos(a), -0.02 * 0.6 * math.pi * math.sin(3 * a),
                    0.02 * 0.4 * math.pi * math.cos(2 * a)])
    eul = np.radians([1.5 * math.sin(a), 1.5 * math.cos(a), 1.5 * math.sin(3 * a)])
    rate = np.radians([0.3 * math.cos(a), -0.3 * math.sin(a), 0.9 * math.cos(3 * a)])
    states.append(VehicleState(t, pos, vel, eul, rate, rate.copy()))
refs = [ref_traj.update(s.t_s) for s in states]
for k in range(2000):
    ctl.update(states[k % 2500], refs[k % 2500])
blocks = []
k = 2000
for _ in range(10):
    t0 = time.perf_counter()
    for _ in range(1000):
        ctl.update(states[k % 2500], refs[k % 2500])
        k += 1
    blocks.append((time.perf_counter() - t0) / 1000 * 1e6)
print(statistics.median(blocks))
"""


def step_us(python: str) -> float:
    out = subprocess.run([python, "-c", STEP_SNIPPET], capture_output=True, text=True,
                         check=True, timeout=600)
    return float(out.stdout.strip().splitlines()[-1])


def flight_rtf(python: str, in_process: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [python, "-m", "fosmc_link.cli", "run", "paper-example-2", "--no-figures",
               "--quiet", "--out", str(Path(tmp) / "run")]
        if in_process:
            cmd.append("--in-process")
        subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=600, cwd=tmp)
        return float(json.loads((Path(tmp) / "run" / "summary.json").read_text())
                     ["real_time_factor"])


MEASURES = {"step_us": step_us,
            "in_process_rtf": lambda py: flight_rtf(py, True),
            "mavlink_rtf": lambda py: flight_rtf(py, False)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old_python")
    parser.add_argument("new_python")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    figures: dict[str, dict[str, list[float]]] = {m: {"old": [], "new": []} for m in MEASURES}
    for r in range(args.rounds):
        order = [("old", args.old_python), ("new", args.new_python)]
        if r % 2:
            order.reverse()
        for name, fn in MEASURES.items():
            for build, py in order:
                figures[name][build].append(fn(py))
        print(f"round {r + 1}/{args.rounds}: " + ", ".join(
            f"{n} old {v['old'][-1]:.4g} new {v['new'][-1]:.4g}" for n, v in figures.items()),
            flush=True)
    summary = {}
    print(f"\n{'figure':<16} {'old median':>11} {'new median':>11} {'new/old (pairs)':>16}")
    for name, v in figures.items():
        pairs = [(o / n) if name == "step_us" else (n / o)
                 for o, n in zip(v["old"], v["new"], strict=True)]
        ratio = statistics.median(pairs)
        summary[name] = {"old": v["old"], "new": v["new"], "ratio_median": ratio,
                         "ratio_definition": "old/new for step_us, new/old for the rest: "
                                             ">= 1 means the new build is as fast or faster"}
        print(f"{name:<16} {statistics.median(v['old']):>11.4g} "
              f"{statistics.median(v['new']):>11.4g} {ratio:>16.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
