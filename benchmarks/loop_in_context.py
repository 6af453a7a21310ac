"""What each of the in-process loop's own parts costs inside the loop, against alone.

Usage:
    python benchmarks/loop_in_context.py [--rounds 8] [--duration-s 10] [--json F]

The base loop is the flight without its own work: a fresh vehicle's `run_tick` on the
flight's commands as sent (faults, disturbance, JSBSim) and the controller's whole step
(`runner.controller_step`) on the flight's recorded states and references
(bench_in_process.Replay, checked bit for bit). Each variant adds one of the loop's parts
to it, computed on the live vehicle or the recorded floats and then dropped: the wire
state, the envelope check (with the wire state), the state's conversion (with the wire
state), the reference, the tick values, the row (with the tick values), the loss monitor,
and all of them. The variants alternate within each round. Per tick: what each adds to the
base loop (the median over the rounds of its difference from that round's base loop, so
that the machine's drift cancels), beside what the same part costs alone and hot
(bench_in_process.time_parts_alone).

A part that costs several times its hot cost inside the loop runs from cold caches: after
the vehicle's JSBSim steps and the controller's step, its code and data are no longer there.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from bench_in_process import Replay, _controller, _mission, _sim, time_parts_alone

from fosmc_link.control.frames import state_values_from_wire
from fosmc_link.control.registry import build_trajectory
from fosmc_link.experiment.runner import controller_step
from fosmc_link.experiment.tick_rows import TICK_ROW
from fosmc_link.protocol.envelope import plausible_values
from fosmc_link.protocol.loss import monitor_from_config

#: variant -> the parts it adds (w wire state, e envelope, s state values, r reference,
#: t tick values, o row, l loss monitor)
VARIANTS = {"base loop": "", "+ wire state": "w", "+ envelope": "we", "+ state values": "ws",
            "+ reference": "r", "+ tick values": "t", "+ row": "to", "+ loss monitor": "l",
            "+ all": "wesrtol"}


def time_variant(replay: Replay, parts: str) -> float:
    """Seconds per tick of the base loop with `parts` added."""
    mission = replay.mission
    vehicle = _sim(mission).build_vehicle()
    controller = _controller(mission)
    controller.reset()
    step = controller_step(controller)
    reference = build_trajectory(mission.trajectory.to_dict()).values
    loss = monitor_from_config(mission.loss.monitor_settings(
        mission.world.terrain_below_home_m, mission.truth()), mission.source)
    states, refs, sent, steps = replay.states, replay.refs, replay.sent, replay.steps_per_tick
    wire, run_tick, tick_values = vehicle.wire_values, vehicle.run_tick, vehicle.tick_values
    rows = bytearray()
    keep, pack = rows.extend, TICK_ROW.pack
    w = applied = ()
    t0 = time.perf_counter()
    for k in range(replay.n_ticks):
        values, ref = states[k], refs[k]
        if "w" in parts:
            w = wire()
        if "e" in parts:
            plausible_values(*w[1:])
        if "s" in parts:
            state_values_from_wire(*w)
        if "r" in parts:
            reference(values[0])
        out = step(values, ref)
        run_tick(sent[k], steps)
        if "t" in parts:
            applied, fault_u, dist, clipped, _ = tick_values()
        if "o" in parts:
            keep(pack(*values, *ref, *out, *applied, *fault_u, *dist, clipped))
        if "l" in parts:
            loss.update(values[0], values[1:4], values[4:7], values[7:10], ref[0:3])
    dt = time.perf_counter() - t0
    vehicle.close()
    return dt / replay.n_ticks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--duration-s", type=float, default=10.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()}")
    replay = Replay(_mission(args.duration_s))
    rows: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for _ in range(args.rounds):
        for name, parts in VARIANTS.items():
            rows[name].append(time_variant(replay, parts))
    alone = time_parts_alone(replay)
    med = {name: statistics.median(v) * 1e6 for name, v in rows.items()}
    hot = {"+ wire state": alone["wire state"],
           "+ envelope": alone["wire state"] + alone["envelope"],
           "+ state values": alone["wire state"] + alone["state values"],
           "+ reference": alone["reference"], "+ tick values": alone["tick values"],
           "+ row": alone["tick values"] + alone["row"], "+ loss monitor": alone["loss monitor"],
           "+ all": sum(v for k, v in alone.items() if k != "command rounding")}
    base = med["base loop"]
    print(f"{replay.n_ticks} ticks, {args.rounds} rounds; base loop median {base:.1f} us/tick "
          f"(fastest {min(rows['base loop']) * 1e6:.1f})")
    print(f"{'variant':<16} {'adds, us':>9} {'alone, us':>10} {'ratio':>6}")
    for name in list(VARIANTS)[1:]:  # each round against its own base loop: drift cancels
        added = statistics.median(x - b for x, b in zip(rows[name], rows["base loop"],
                                                         strict=True)) * 1e6
        cold = hot[name] * 1e6
        print(f"{name:<16} {added:9.1f} {cold:10.2f} {added / cold:6.1f}")
    print(f"load average {os.getloadavg()}")
    if args.json:
        args.json.write_text(json.dumps({"us_per_tick": {k: [x * 1e6 for x in v]
                                                        for k, v in rows.items()},
                                         "alone_us": {k: v * 1e6 for k, v in alone.items()}},
                                        indent=1))


if __name__ == "__main__":
    main()
