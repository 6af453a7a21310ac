"""Where a lockstep tick's time goes: the bridge's and the controller's critical paths, traced.

Usage: python benchmarks/tick_breakdown.py [--json out.json] [--control-hz 250] [--raw DIR]

Flies paper-example-2 (40 s, lockstep, physics 1 kHz) as `fosmc-link run` does, two processes
over UDP, but each process is started through a small bootstrap that wraps a few functions
with perf_counter stamps (one list append per stamp, a few microseconds per tick in all):

* bridge: MavlinkEndpoint.parse (the actuator datagram), Bridge.handle_sim,
  SimulatedVehicle.run_tick (faults, disturbance, JSBSim steps), JsbsimQuad.truth (the 13
  values the controller needs), HilFrames.state_frame (ODOMETRY), MavlinkEndpoint.send_frames
  (sendto + tlog);
* controller: MavlinkEndpoint.parse (the state datagram), state_values_from_truth,
  FosmcController.command_values (the control step up to the motor commands; the offboard
  process logs the step from floats after the send), HilMavlinkLink.send_motors.

A tick's critical path is the bridge from the actuator datagram's parse to the state datagram's
sendto, then the controller from the state datagram's parse to its sendto; what each process
does after its send (the full state, the tick's record, logging, the ground-truth datagram, the
next reference) overlaps the other's work, and is timed too. When that work outlasts the
other process's critical path, the next datagram waits for it: the last lines say, for each
direction, how often the receiver was still busy when the datagram left and by how much on
average (both processes stamp with CLOCK_MONOTONIC, so their stamps compare). That tells which
process bounds the period: the two critical paths in sequence, or one process's whole tick.
Figures: medians over the ticks after the first 1,000; the period is the median of 500-tick
block means (the fastest block beside it), from the controller's sends. The same functions
measured alone in one process (bench_controller.py, bench_plant.py) run faster than inside the
ping-pong: compare them with these. Nothing here is pass/fail.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Installed in each child before it runs: wraps functions, dumps the stamps at exit.
BOOTSTRAP = r'''
import atexit, json, sys, time
pc = time.perf_counter
rec = []
def wrap(obj, name, tag):
    f = getattr(obj, name)
    def w(*a, **k):
        rec.append((tag + "0", pc()))
        r = f(*a, **k)
        rec.append((tag + "1", pc()))
        return r
    setattr(obj, name, w)
from fosmc_link.protocol import mavlink_udp as link
_parse = link.MavlinkEndpoint.parse
def parse(self, data):  # tagged by what it held: the lockstep frame, or anything else
    t0 = pc()
    r = _parse(self, data)
    t1 = pc()
    name = type(r[0]).__name__.upper() if r else ""
    tag = "parse" if ("ODOMETRY" in name or "ACTUATOR" in name) else "other"
    rec.append((tag + "0", t0))
    rec.append((tag + "1", t1))
    return r
link.MavlinkEndpoint.parse = parse
wrap(link.MavlinkEndpoint, "send_frames", "send")
wrap(link.MavlinkEndpoint, "receive", "recv")
out, role = sys.argv[1], sys.argv[2]
if role == "bridge":
    from sitl import bridge, bridge_log, gcs, hil, plant, vehicle
    wrap(bridge.Bridge, "handle_sim", "handle")
    wrap(vehicle.SimulatedVehicle, "run_tick", "advance")
    wrap(plant.JsbsimQuad, "truth", "truth")
    wrap(hil.HilFrames, "state_frame", "frames")
    wrap(plant.JsbsimQuad, "state_values", "xstate")
    wrap(bridge.Bridge, "send_ground_truth", "xgt")
    wrap(vehicle.SimulatedVehicle, "tick_values", "xtick")
    wrap(bridge_log.BridgeLog, "write", "xlog")
    wrap(gcs.GroundStation, "send_telemetry", "xgcs")
    wrap(vehicle.SimulatedVehicle, "prepare_tick", "xprep")
    from sitl.bridge import main
else:
    from fosmc_link import offboard
    from fosmc_link.control.fosmc import controller
    from fosmc_link.transport import hil_mavlink as transport
    wrap(offboard, "state_values_from_truth", "vstate")
    wrap(controller.FosmcController, "command_values", "control")
    wrap(transport.HilMavlinkLink, "send_motors", "motors")
    wrap(controller.FosmcController, "last_output_values", "xout")
    wrap(offboard, "controller_row_values", "xrow")
    from fosmc_link.control import trajectories
    wrap(trajectories.PaperHelix, "values", "xref")
    from fosmc_link.cli import main
atexit.register(lambda: json.dump(rec, open(out, "w")))
sys.exit(main(sys.argv[3:]))
'''

BRIDGE_STEPS = [("parse", "actuator datagram parse"), ("handle", "handle_sim (checks)"),
                ("advance", "run_tick (faults, disturbance, JSBSim)"),
                ("truth", "truth() (13 values)"), ("frames", "state frame (ODOMETRY pack)"),
                ("send", "sendto state datagram + tlog")]
BRIDGE_AFTER = [("xstate", "state_values (30 floats)"),
                ("xgt", "ground-truth datagram (pack + sendto)"),
                ("xtick", "tick_values (the tick's record)"), ("xlog", "CSV row"),
                ("xgcs", "ground-station check"), ("xprep", "next tick's disturbance")]
CONTROLLER_AFTER = [("xout", "last_output_values (the step's record as floats)"),
                    ("xrow", "CSV row's values"), ("xref", "next reference")]
CONTROLLER_STEPS = [("parse", "state datagram parse"), ("vstate", "state floats (Eq. 5)"),
                    ("control", "command_values (the step)"),
                    ("motors", "send_motors (pack + sendto)")]


def _ticks(rec: list, first: str, last: str) -> list[dict[str, float]]:
    """Per tick: the stamps from the last `first`0 before a `last`1 (earlier ones, such as the
    controller's parse of the sensor datagram, are overwritten)."""
    ticks, cur = [], {}
    for tag, t in rec:
        if tag == first + "0":
            cur = {tag: t}
        elif cur:
            cur.setdefault(tag, t)
            if tag == last + "1":
                ticks.append(cur)
                cur = {}
    return ticks[1000:-10]


def _median_us(ticks, a: str, b: str) -> float:
    vals = [x[b] - x[a] for x in ticks if a in x and b in x]
    return statistics.median(vals) * 1e6 if vals else float("nan")


def call_medians(rec: list, steps) -> list[tuple[str, float]]:
    """Median duration of each traced call (the work after a send: not tied to one tick)."""
    open_: dict[str, float] = {}
    spans: dict[str, list[float]] = {}
    for tag, t in rec:
        name, edge = tag[:-1], tag[-1]
        if edge == "0":
            open_[name] = t
        elif name in open_:
            spans.setdefault(name, []).append(t - open_.pop(name))
    return [(label, statistics.median(spans[tag][1000:]) * 1e6 if len(spans.get(tag, ())) > 1000
             else float("nan")) for tag, label in steps]


def lateness(b_rec: list, c_rec: list) -> dict[str, tuple[float, float, float]]:
    """For each hand-off, from the sender's send of its lockstep datagram to the receiver's
    parse of it: (median µs, share of ticks in which the receiver was still busy with its
    own work when the send was done, mean µs it was late: its receive call started after
    the sendto returned). Both processes stamp with CLOCK_MONOTONIC (perf_counter), so
    their stamps compare."""
    events = sorted([(t, "B", tag) for tag, t in b_rec] + [(t, "C", tag) for tag, t in c_rec])
    other = {"B": "C", "C": "B"}
    armed = {"B": False, "C": False}
    sending: dict[str, bool] = {"B": False, "C": False}  # inside the lockstep send
    sent: dict[str, list[float]] = {}  # receiver -> [send start, send end]
    ready: dict[str, float] = {}
    out: dict[str, list[tuple[float, float]]] = {"bridge -> controller": [],
                                                  "controller -> bridge": []}
    names = {"B": "bridge", "C": "controller"}
    for t, who, tag in events:
        if tag == "parse0":
            got = sent.pop(who, None)
            if got is not None and len(got) == 2:
                t_send, t_done = got
                late = max(0.0, ready.get(who, t_done) - t_done)
                out[f"{names[other[who]]} -> {names[who]}"].append((t - t_send, late))
            armed[who] = True
        elif tag == "recv0":
            ready[who] = t
        elif tag == "send0" and armed[who]:  # the first send after the lockstep parse
            sent[other[who]] = [t]
            sending[who] = True
            armed[who] = False
        elif tag == "send1" and sending[who]:
            sending[who] = False
            if other[who] in sent:
                sent[other[who]].append(t)
    result = {}
    for k, v in out.items():
        v = v[1000:]
        result[k] = (statistics.median([x for x, _ in v]) * 1e6,
                     sum(1 for _, y in v if y > 0) / len(v),
                     statistics.mean([y for _, y in v]) * 1e6)
    return result


def waiting_us(rec: list, start: float, end: float, n_ticks: int) -> float:
    """Time per tick a process spent in receive calls between `start` and `end` (polling,
    and the system call that gets the datagram): how much of the period it had nothing
    else to do. Near zero, the process bounds the period by its own work."""
    total, t0 = 0.0, None
    for tag, t in rec:
        if not start <= t <= end:
            continue
        if tag == "recv0":
            t0 = t
        elif tag == "recv1" and t0 is not None:
            total += t - t0
            t0 = None
    return total / n_ticks * 1e6


def breakdown(ticks, steps) -> list[tuple[str, float]]:
    rows = [(label, _median_us(ticks, tag + "0", tag + "1")) for tag, label in steps]
    rows.append(("critical path, first stamp to last",
                 _median_us(ticks, steps[0][0] + "0", steps[-1][0] + "1")))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--control-hz", type=int, default=250)
    parser.add_argument("--raw", type=Path, help="also save both processes' stamps here")
    args = parser.parse_args()
    from fosmc_link.experiment.spec import prepare_mission

    load = os.getloadavg()
    print(f"load average (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on "
          f"{os.cpu_count()} CPUs")
    mission = prepare_mission("paper-example-2").with_changes(
        {"sim.control_hz": args.control_hz})
    with tempfile.TemporaryDirectory(prefix="tick-breakdown-") as tmp:
        d = Path(tmp)
        (d / "sim.json").write_text(json.dumps(mission.sim_config(sim_port=0, gcs_port=0,
                                                                  gcs_target=None)))
        (d / "controller.json").write_text(json.dumps(mission.controller_config()))
        boot = d / "boot.py"
        boot.write_text(BOOTSTRAP)
        py = sys.executable
        bridge = subprocess.Popen(
            [py, str(boot), str(d / "bridge.json"), "bridge", "--config", str(d / "sim.json"),
             "--csv", str(d / "bridge.csv"), "--tlog", str(d / "flight.tlog"),
             "--ports-file", str(d / "ports.json")], stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 30
        while not (d / "ports.json").exists() or not (d / "ports.json").read_text():
            if time.monotonic() > deadline or bridge.poll() is not None:
                raise SystemExit("the bridge did not start")
            time.sleep(0.02)
        port = json.loads((d / "ports.json").read_text())["sim"]
        ctl = subprocess.run(
            [py, str(boot), str(d / "controller.json.out"), "controller", "control",
             "--config", str(d / "controller.json"), "--bridge", f"127.0.0.1:{port}",
             "--log", str(d / "controller.csv")], stderr=subprocess.DEVNULL, timeout=600)
        bridge.wait(60)
        if ctl.returncode or bridge.returncode:
            raise SystemExit(f"exit codes: bridge {bridge.returncode}, controller "
                             f"{ctl.returncode}")
        b_rec = json.loads((d / "bridge.json").read_text())
        c_rec = json.loads((d / "controller.json.out").read_text())
        if args.raw is not None:
            args.raw.mkdir(parents=True, exist_ok=True)
            (args.raw / "bridge.json").write_text(json.dumps(b_rec))
            (args.raw / "controller.json").write_text(json.dumps(c_rec))
    b_ticks = _ticks(b_rec, "parse", "send")
    c_ticks = _ticks(c_rec, "parse", "motors")
    sends = [x["motors1"] for x in c_ticks]
    blocks = [(sends[i + 500] - sends[i]) / 500 * 1e6 for i in range(0, len(sends) - 500, 500)]
    period, fastest = statistics.median(blocks), min(blocks)
    b_rows, c_rows = breakdown(b_ticks, BRIDGE_STEPS), breakdown(c_ticks, CONTROLLER_STEPS)
    tick_s = 1.0 / args.control_hz
    print(f"\npaper-example-2, lockstep, physics 1 kHz, control {args.control_hz} Hz: "
          f"median microseconds per tick over {len(c_ticks)} ticks")
    for title, rows in (("bridge", b_rows), ("controller", c_rows)):
        print(f"  {title}")
        for label, us in rows:
            print(f"    {label:<40} {us:8.1f} us")
    rest = period - b_rows[-1][1] - c_rows[-1][1]
    print(f"  tick period (median of 500-tick blocks)   {period:8.1f} us  "
          f"(fastest block {fastest:.1f} us)")
    print(f"  hand-offs and the rest                     {rest:8.1f} us")
    print(f"  real-time factor at this period          {tick_s / (period * 1e-6):8.1f} x  "
          f"(fastest block {tick_s / (fastest * 1e-6):.1f} x)")
    b_after, c_after = call_medians(b_rec, BRIDGE_AFTER), call_medians(c_rec, CONTROLLER_AFTER)
    print("  after the send (overlaps the other process; too long and the next datagram waits)")
    for title, rows in (("bridge", b_after), ("controller", c_after)):
        print(f"    {title}: " + ", ".join(f"{label} {us:.1f}" for label, us in rows) + " us")
    w0, w1 = sends[0], sends[-1]  # the ticks the medians cover
    waits = [waiting_us(r, w0, w1, len(sends) - 1) for r in (b_rec, c_rec)]
    print(f"  time in receive calls per tick (waiting): bridge {waits[0]:.1f} us, "
          f"controller {waits[1]:.1f} us")
    late = lateness(b_rec, c_rec)
    for k, (med, share, mean_late) in late.items():
        print(f"  {k}: send to parse {med:6.1f} us median; the receiver was still busy in "
              f"{share:.0%} of ticks, {mean_late:.1f} us late on average")
    if args.json is not None:
        args.json.write_text(json.dumps({
            "benchmark": "tick_breakdown", "loadavg": load, "control_hz": args.control_hz,
            "bridge_us": dict(b_rows), "controller_us": dict(c_rows), "period_us": period,
            "bridge_after_send_us": dict(b_after), "controller_after_send_us": dict(c_after),
            "waiting_us": {"bridge": waits[0], "controller": waits[1]},
            "handoffs": {k: {"median_us": m, "receiver_busy_share": sh, "mean_late_us": ml}
                         for k, (m, sh, ml) in late.items()},
            "fastest_block_us": fastest}, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
