"""The in-process flight against its compute limit, in one run.

Usage:
    python benchmarks/bench_in_process.py [--rounds 5] [--duration-s 40] [--parts] [--json F]
    python benchmarks/bench_in_process.py --only flight|replay|plant|controller --duration-s 8

Example 2 (`paper-example-2`: 40 s, 250 Hz control, 1 kHz physics: 10,000 ticks, 40,000
physics steps), three figures per round, the rounds interleaving them so that a slow spell
of the machine falls on all three:

* flight - `fly_in_process`'s loop (the vehicle's start-up excluded: the runner times its
  loop and reports it as `wall_time_s`), per tick;
* plant - what JSBSim must do for the same ticks: a fresh plant of the same mission, fed
  the flight's commands after faults (`motor_cmd_applied`) and the disturbance's values at
  every physics step, 4 steps per tick through `JsbsimQuad.run_disturbed` (six property
  writes and one `run()` per step), per tick;
* controller - what the control law must do: a fresh controller of the same mission fed
  the states the flight saw (16 floats each) and the same references (18 floats each,
  `Trajectory.values`), through its float path `command_values`, per tick.

and, not in the limit, the two replays interleaved tick by tick in one loop: what any flight
doing both in one thread pays at least (more than their sum: alternating them costs, most
likely each one evicting the other's code and data from the caches).

Also not in the limit, the whole simulated vehicle and the whole controller step, to show
what the loop itself adds (`vehicle + step / flight`, printed beside the target's ratio, not
instead of it):

* vehicle - a fresh `SimulatedVehicle` fed the flight's commands as sent (float32, before
  faults): `run_tick` (the faults and the disturbance evaluated as the flight evaluates
  them, then JSBSim) and `tick_values`, per tick;
* step - the controller's step as the flight takes it (`runner.controller_step`:
  `command_values` and the 30 log values), per tick.

What is left between them and the flight is the loop's own work: the state read from JSBSim
and rounded to float32, the envelope check, the state's conversion, the reference, the row
and the loss monitor.

It measures the build it imports, and says which: a plain install (`pip install .`) runs the
loop and the vehicle around JSBSim compiled (setup.py), an editable one as source, the same
floats either way. The limit's two parts run the same code in both: JSBSim, and the
controller, which stays source.

limit = plant + controller; the ratio limit / flight (1 would be a flight that costs no more
than its physics and its control law). Medians over the rounds, the fastest beside them.
`--parts` also times the flight's loop part by part (after the rounds, as many times), and
the loop's own parts each alone and hot: their sum is what the loop adds at the least.

Before timing, the replay is checked: the fresh plant driven by the recorded commands must
give the flight's states bit for bit, and the fresh controller the flight's commands; the
script refuses to time a replay that differs.

`--only` runs one of the three once, for an instruction count that does not drift with the
machine's speed:
    valgrind --tool=callgrind --callgrind-out-file=/dev/null \\
        python benchmarks/bench_in_process.py --only flight --duration-s 8
(the same with --duration-s 4; the difference / 1,000 ticks is the count per tick). `plant`
and `controller` prepare the replay first (a flight and the replay's checks): subtract
`--only replay`'s count at the same duration.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from fosmc_link.control.frames import state_values_from_truth
from fosmc_link.control.registry import build_controller, build_trajectory
from fosmc_link.experiment.flight import fly_in_process
from fosmc_link.experiment.provenance import compiled_modules
from fosmc_link.experiment.spec import Mission, load_mission
from fosmc_link.protocol.state import float32_command
from sitl.config import SimConfig
from sitl.vehicle import truth_fields

MISSION = "paper-example-2"


def _mission(duration_s: float) -> Mission:
    mission = load_mission(MISSION)
    return mission if duration_s == mission.duration_s else \
        mission.with_changes({"duration_s": duration_s})


def _sim(mission: Mission) -> SimConfig:
    return SimConfig.from_dict(mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None),
                               mission.source)


def _controller(mission: Mission):  # noqa: ANN202 - any controller of the registry
    return build_controller(mission.settings or mission.controller.to_dict(),
                            mission.control_hz, model=mission.belief)


class Replay:
    """What the flight did, as the inputs of a fresh plant and a fresh controller."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.result = result = fly_in_process(mission)
        self.flight_s = result.meta["wall_time_s"]
        self.n_ticks = n = len(result.data["t_s"])
        self.commands = result.data["motor_cmd_applied"].tolist()
        self.flight_cmd = result.data["motor_cmd"]
        sim = _sim(mission)
        self.steps_per_tick = sim.steps_per_tick
        vehicle = sim.build_vehicle()
        values_at, dt = vehicle.disturbance.sim_values, vehicle.plant.dt_s
        self.disturbance = [[values_at((k * self.steps_per_tick + j) * dt)
                             for j in range(self.steps_per_tick)] for k in range(n)]
        # the states the flight saw, from a plant driven by the recorded inputs
        self.states, positions = [], []
        for k in range(n):
            truth = truth_fields(vehicle.state())
            values = state_values_from_truth(truth.time_usec, truth.position_ned_m,
                                             truth.velocity_ned_m_s, truth.quaternion_wxyz,
                                             truth.body_rate_frd_rad_s)
            self.states.append(values)
            positions.append(values[1:4])
            vehicle.plant.run_disturbed(self.commands[k], self.disturbance[k])
        vehicle.close()
        if not np.array_equal(np.array(positions), result.data["position_m"]):
            raise SystemExit("the plant replay does not give the flight's states: not timed")
        trajectory = build_trajectory(mission.trajectory.to_dict())
        self.refs = [trajectory.values(v[0]) for v in self.states]
        controller = _controller(mission)
        controller.reset()
        cmds = [float32_command(controller.command_values(v, r))
                for v, r in zip(self.states, self.refs, strict=True)]
        if not np.array_equal(np.array(cmds), self.flight_cmd.astype(np.float32)):
            raise SystemExit("the controller replay does not give the flight's commands")
        # the vehicle's replay: the commands as sent, before faults
        self.sent = [float32_command(c) for c in self.flight_cmd.tolist()]
        vehicle = sim.build_vehicle()
        applied = []
        for k in range(n):
            vehicle.run_tick(self.sent[k], self.steps_per_tick)
            applied.append(vehicle.tick_values()[0])
        vehicle.close()
        if not np.array_equal(np.array(applied), result.data["motor_cmd_applied"]):
            raise SystemExit("the vehicle replay does not give the flight's applied commands")

    def time_flight(self) -> float:
        return fly_in_process(self.mission).meta["wall_time_s"] / self.n_ticks

    def time_plant(self) -> float:
        vehicle = _sim(self.mission).build_vehicle()
        run = vehicle.plant.run_disturbed
        commands, disturbance = self.commands, self.disturbance
        t0 = time.perf_counter()
        for k in range(self.n_ticks):
            run(commands[k], disturbance[k])
        dt = time.perf_counter() - t0
        vehicle.close()
        return dt / self.n_ticks

    def time_interleaved(self) -> float:
        """The plant's and the controller's replays tick by tick in one loop, nothing else."""
        vehicle = _sim(self.mission).build_vehicle()
        run = vehicle.plant.run_disturbed
        controller = _controller(self.mission)
        controller.reset()
        command = controller.command_values
        states, refs, commands, disturbance = self.states, self.refs, self.commands, \
            self.disturbance
        t0 = time.perf_counter()
        for k in range(self.n_ticks):
            command(states[k], refs[k])
            run(commands[k], disturbance[k])
        dt = time.perf_counter() - t0
        vehicle.close()
        return dt / self.n_ticks

    def time_vehicle(self) -> float:
        vehicle = _sim(self.mission).build_vehicle()
        run_tick, tick_values = vehicle.run_tick, vehicle.tick_values
        sent, steps = self.sent, self.steps_per_tick
        t0 = time.perf_counter()
        for k in range(self.n_ticks):
            run_tick(sent[k], steps)
            tick_values()
        dt = time.perf_counter() - t0
        vehicle.close()
        return dt / self.n_ticks

    def time_step(self) -> float:
        from fosmc_link.experiment.runner import controller_step

        controller = _controller(self.mission)
        controller.reset()
        step = controller_step(controller)
        states, refs = self.states, self.refs
        t0 = time.perf_counter()
        for k in range(self.n_ticks):
            step(states[k], refs[k])
        return (time.perf_counter() - t0) / self.n_ticks

    def time_controller(self) -> float:
        controller = _controller(self.mission)
        controller.reset()
        command = controller.command_values
        states, refs = self.states, self.refs
        t0 = time.perf_counter()
        for k in range(self.n_ticks):
            command(states[k], refs[k])
        return (time.perf_counter() - t0) / self.n_ticks


PARTS = ("wire state", "envelope", "state values", "reference", "controller", "tick",
         "tick values", "row", "loss monitor")


def time_parts(replay: Replay) -> dict[str, float]:
    """The flight's loop (`runner.fly`, written out with a clock stamp between its parts:
    about 0.1 us each), per tick, per part; its rows must be the flight's, bit for bit."""
    from fosmc_link.control.frames import state_values_from_wire
    from fosmc_link.experiment.runner import controller_step
    from fosmc_link.experiment.tick_rows import TICK_ROW, series
    from fosmc_link.protocol.envelope import plausible_values
    from fosmc_link.protocol.logs import SERIES
    from fosmc_link.protocol.loss import monitor_from_config

    mission = replay.mission
    sim, controller = _sim(mission), _controller(mission)
    trajectory = build_trajectory(mission.trajectory.to_dict())
    loss = monitor_from_config(mission.loss.monitor_settings(
        mission.world.terrain_below_home_m, mission.truth()), mission.source)
    vehicle = sim.build_vehicle()
    controller.reset()
    step, spent, rows, labels = controller_step(controller), [0.0] * len(PARTS), bytearray(), []
    keep, pack = rows.extend, TICK_ROW.pack
    wire, reference, run_tick = vehicle.wire_values, trajectory.values, vehicle.run_tick
    tick_values, steps_per_tick = vehicle.tick_values, sim.steps_per_tick
    clock = time.perf_counter
    for _ in range(replay.n_ticks):
        t0 = clock()
        w = wire()
        t_usec, n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r = w
        t1 = clock()
        if not plausible_values(n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r):
            raise SystemExit("the written-out loop left the envelope")
        t2 = clock()
        values = state_values_from_wire(t_usec, n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r)
        t3 = clock()
        ref = reference(values[0])
        t4 = clock()
        out = step(values, ref)
        t5 = clock()
        run_tick(float32_command(out[1:5]), steps_per_tick)
        t6 = clock()
        applied, fault_u, dist, clipped, active = tick_values()
        t7 = clock()
        keep(pack(*values, *ref, *out, *applied, *fault_u, *dist, clipped))
        labels.append(";".join(active))
        t8 = clock()
        loss.update(values[0], values[1:4], values[4:7], values[7:10], ref[0:3])
        t9 = clock()
        for i, (a, b) in enumerate(((t0, t1), (t1, t2), (t2, t3), (t3, t4), (t4, t5),
                                    (t5, t6), (t6, t7), (t7, t8), (t8, t9))):
            spent[i] += b - a
    vehicle.close()
    kept = series(rows)
    if any(not np.array_equal(kept[k], replay.result.data[k]) for k in SERIES):
        raise SystemExit("the written-out loop does not give the flight's rows")
    return {name: x / replay.n_ticks for name, x in zip(PARTS, spent, strict=True)}


def time_parts_alone(replay: Replay, calls: int = 20_000) -> dict[str, float]:
    """The loop's own parts (not the vehicle's tick, not the controller's step), each timed
    alone and hot (timeit's best of 5 blocks of `calls`) on the flight's state at its middle
    tick: what they would cost with no interference at all, per tick."""
    import timeit

    from fosmc_link.control.frames import state_values_from_wire
    from fosmc_link.experiment.runner import controller_step
    from fosmc_link.experiment.tick_rows import TICK_ROW
    from fosmc_link.protocol.envelope import plausible_values
    from fosmc_link.protocol.loss import monitor_from_config

    mission, k = replay.mission, replay.n_ticks // 2
    vehicle = _sim(mission).build_vehicle()
    for j in range(k + 1):
        vehicle.run_tick(replay.sent[j], replay.steps_per_tick)
    trajectory = build_trajectory(mission.trajectory.to_dict())
    loss = monitor_from_config(mission.loss.monitor_settings(
        mission.world.terrain_below_home_m, mission.truth()), mission.source)
    controller = _controller(mission)
    controller.reset()
    step = controller_step(controller)
    for j in range(k + 1):
        out = step(replay.states[j], replay.refs[j])
    w = vehicle.wire_values()
    values, ref = replay.states[k], replay.refs[k]
    applied, fault_u, dist, clipped, active = vehicle.tick_values()

    pack = TICK_ROW.pack

    def row() -> None:
        pack(*values, *ref, *out, *applied, *fault_u, *dist, clipped)
        ";".join(active)

    plant = vehicle.plant
    parts = {  # the wire state's cost includes the plant's kinematics, computed once a step
        "wire state": lambda: (setattr(plant, "_kinematics_cache", (-1, ())),
                               vehicle.wire_values()),
        "envelope": lambda: plausible_values(*w[1:]),
        "state values": lambda: state_values_from_wire(*w),
        "reference": lambda: trajectory.values(values[0]),
        "command rounding": lambda: float32_command(out[1:5]),
        "tick values": vehicle.tick_values,
        "row": row,
        "loss monitor": lambda: loss.update(values[0], values[1:4], values[4:7], values[7:10],
                                            ref[0:3]),
    }
    alone = {name: min(timeit.repeat(f, number=calls, repeat=5)) / calls
             for name, f in parts.items()}
    vehicle.close()
    return alone


def _only(which: str, mission: Mission) -> None:
    if which == "flight":
        fly_in_process(mission)
        return
    replay = Replay(mission)  # flies once: "replay" alone is what to subtract from the others
    if which != "replay":
        (replay.time_plant if which == "plant" else replay.time_controller)()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--duration-s", type=float, default=40.0)
    ap.add_argument("--only", choices=("flight", "replay", "plant", "controller"))
    ap.add_argument("--parts", action="store_true",
                    help="also time the flight's loop part by part (this build's runner only)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    mission = _mission(args.duration_s)
    if args.only:
        _only(args.only, mission)
        return
    print(f"load average {os.getloadavg()}")
    compiled = compiled_modules()
    print(f"this build: {len(compiled)} modules compiled" if compiled
          else "this build: every module as source")
    replay = Replay(mission)
    print(f"{MISSION}, {args.duration_s:g} s: {replay.n_ticks} ticks, "
          f"{replay.n_ticks * replay.steps_per_tick} physics steps; replay checked")
    rows: dict[str, list[float]] = {"flight": [], "plant": [], "controller": [],
                                    "interleaved": [], "vehicle": [], "step": []}
    for i in range(args.rounds):
        rows["flight"].append(replay.time_flight())
        rows["plant"].append(replay.time_plant())
        rows["controller"].append(replay.time_controller())
        rows["interleaved"].append(replay.time_interleaved())
        rows["vehicle"].append(replay.time_vehicle())
        rows["step"].append(replay.time_step())
        limit = rows["plant"][-1] + rows["controller"][-1]
        print(f"round {i + 1}: flight {rows['flight'][-1] * 1e6:.1f} us/tick, plant "
              f"{rows['plant'][-1] * 1e6:.1f}, controller {rows['controller'][-1] * 1e6:.1f}, "
              f"limit / flight {limit / rows['flight'][-1]:.3f}")
    if args.parts:
        parts = [time_parts(replay) for _ in range(args.rounds)]
        print("the flight's loop by part, median us/tick: " + ", ".join(
            f"{name} {statistics.median(p[name] for p in parts) * 1e6:.1f}" for name in PARTS))
        alone = time_parts_alone(replay)
        print("the loop's own parts alone (hot), us: " + ", ".join(
            f"{name} {x * 1e6:.2f}" for name, x in alone.items())
            + f"; in all {sum(alone.values()) * 1e6:.1f}")
    ratios = [(p + c) / f for f, p, c in
              zip(rows["flight"], rows["plant"], rows["controller"], strict=True)]
    med = {k: statistics.median(v) for k, v in rows.items()}
    fast = {k: min(v) for k, v in rows.items()}
    print(f"median us/tick: flight {med['flight'] * 1e6:.1f} (fastest "
          f"{fast['flight'] * 1e6:.1f}), plant {med['plant'] * 1e6:.1f} "
          f"({fast['plant'] * 1e6:.1f}), controller {med['controller'] * 1e6:.1f} "
          f"({fast['controller'] * 1e6:.1f}); both interleaved {med['interleaved'] * 1e6:.1f} "
          f"({fast['interleaved'] * 1e6:.1f})")
    print(f"ratio limit / flight: median {statistics.median(ratios):.3f} "
          f"(rounds {min(ratios):.3f}-{max(ratios):.3f}; fastest of each "
          f"{(fast['plant'] + fast['controller']) / fast['flight']:.3f})")
    whole = [(v + c) / f for f, v, c in
             zip(rows["flight"], rows["vehicle"], rows["step"], strict=True)]
    print(f"not the target: vehicle {med['vehicle'] * 1e6:.1f} us/tick (fastest "
          f"{fast['vehicle'] * 1e6:.1f}), step {med['step'] * 1e6:.1f} "
          f"({fast['step'] * 1e6:.1f}); (vehicle + step) / flight: median "
          f"{statistics.median(whole):.3f} (rounds {min(whole):.3f}-{max(whole):.3f})")
    print(f"load average {os.getloadavg()}")
    if args.json:
        args.json.write_text(json.dumps({"us_per_tick": {k: [x * 1e6 for x in v]
                                                        for k, v in rows.items()},
                                         "ratio": ratios, "vehicle_step_ratio": whole,
                                         "compiled": list(compiled)},
                                        indent=1))


if __name__ == "__main__":
    main()
