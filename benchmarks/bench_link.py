"""Benchmark of the MAVLink link: lockstep round trip between two processes, and closed-loop speed.

Usage: python benchmarks/bench_link.py [--json out.json] [--quick]

(d) Round trip, unsigned and signed (MAVLink 2 signing, a 32-byte key), both ends polling
their sockets for up to 2 ms before blocking as flights do (spin_wait_s), and unsigned with
plain blocking reads (no polling) to show the cost of waking a process. Process A (this one)
plays the bridge: per tick it packs the state datagram's ODOMETRY with
fosmc_link.protocol.wire.Packer
(as sitl.bridge does; the bridge's HIL_STATE_QUATERNION and HIL_SENSOR go in a second datagram
the controller does not wait for, so they are left out here), sends it in one datagram with
fosmc_link.protocol.mavlink_udp.MavlinkEndpoint and waits for the HIL_ACTUATOR_CONTROLS
stamped with that
tick's time. Process B (multiprocessing, spawn) plays the controller with the project's own
transport, fosmc_link.transport.hil_mavlink.HilMavlinkLink: receive_state() parses the
datagram into a
StateSample and send_motors() answers. No control law runs: the figure is the link alone.
Figure: median microseconds per round trip over >= 5,000 ticks after 500 warm-up
ticks (p90 and p99 beside it). Breakdown, measured in this process: packing the state
frame (and, for comparison, pymavlink's encode + pack of the same), MavlinkEndpoint.parse of
that datagram, packing HIL_ACTUATOR_CONTROLS and its parse (medians over blocks, fresh frames
for every parse so signed frames are never replays). The rest of a round trip is two
sendto/recvfrom pairs and two hand-offs between processes. No target is set for (d): ratio '-'.

(e) Closed loop: fosmc_link.experiment.flight.fly_mission of "paper-example-2" (40 s, FOSMC tuned,
lockstep, physics 1 kHz) at control 250 Hz and 500 Hz, two processes over UDP, figures off.
meta["wall_time_s"] runs from spawning both processes until both have exited, so it contains
their start-up (interpreter, imports, JSBSim load) and shutdown. Start-up estimate = wall time
of the same mission with duration_s = 0.1 (25 or 50 ticks, a few ms of flying). Real-time
factor = 40 s / (wall - start-up), targets 25x at 250 Hz and 12x at 500 Hz; the start-up target
is <= 1.5 s. Also shown: 40 s / wall (start-up included) and the
controller process's own figure (t_end / its wall time from the first wait for the bridge).
Flights: three rounds of (start-up flight, 250 Hz, 500 Hz, whole job), interleaved; each
figure is the median of its three, the fastest run beside it (1 shorter flight each with
--quick). The whole job is `fosmc-link run --no-figures --quiet` of the 40 s mission at
250 Hz in a new interpreter, timed from its start to its exit: what a user waits for, with
the merge of the two logs and the report after the flight. It has no target. Before each
round, a machine probe times fixed work in this process (bare JSBSim run() steps per second,
as bench_plant.py measures them): this VM's speed drifts over minutes, and the probe shows
that drift beside the flights of the same round. It has no target either. When its slowest
round reads under PROBE_STEADY (0.85) of its fastest, the run says so after the table: its
medians then mix rounds flown at different speeds.

(f) Peak memory: each flight process reports its own peak resident memory (VmHWM) in its
summary; the figure is the largest over the flights, for the bridge and for the controller.

Ratios: rates and factors figure / limit, times limit / figure, so ratio >= 1 always means the
target is met. The load average is printed at the start and at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from fosmc_link.protocol.wire import Packer
from fosmc_link.transport.hil_mavlink import (
    BRIDGE_SYSTEM_ID,
    CONTROLLER_COMPONENT_ID,
    CONTROLLER_SYSTEM_ID,
    HilMavlinkLink,
)
from sitl.hil import ODOMETRY_TAIL

BRIDGE_COMPONENT_ID = 1  # sitl.config.BRIDGE_COMPONENT_ID
LOCALHOST = "127.0.0.1"
TICK_USEC = 4_000  # 250 Hz
WARMUP_TICKS = 500
KEY = bytes(range(32))
RTF_TARGETS = {250: 25.0, 500: 12.0}
SPIN_S = 0.002  # what flights use (sitl.config.SimConfig.spin_wait_s, --spin-wait)
STARTUP_LIMIT_S = 1.5
MISSION = "paper-example-2"


# -- the two ends ---------------------------------------------------------------------
def responder(bridge: tuple[str, int], key: bytes | None, spin_s: float, conn) -> None:
    """Process B: the controller's transport, answering every state with motors."""
    link = HilMavlinkLink(bridge, (LOCALHOST, 0), signing_key=key, spin_wait_s=spin_s)
    conn.send(link.endpoint.address)
    cmd = np.array([0.51, 0.52, 0.53, 0.54])
    try:
        while True:
            sample = link.receive_state(10.0)
            if sample is None:  # STATUSTEXT "flight complete"
                break
            link.send_motors(sample.time_usec, cmd, True)
    finally:
        conn.send(link.endpoint.counters.as_dict())
        link.close()


Q = [0.9998, 0.012, -0.008, 0.015]
RATES = (0.01, -0.02, 0.003)
POS, VEL = (0.01, -0.02, -2.0), (0.05, -0.01, 0.02)
TRUTH = (*POS, *Q, *VEL, *RATES)  # ODOMETRY's wire order, as sitl.plant.JsbsimQuad.truth
COVARIANCE_UNKNOWN = [math.nan] + [0.0] * 20


def state_messages(mav: mavlink2.MAVLink, time_usec: int) -> list:
    """The state datagram's message as a pymavlink object (the comparison in the breakdown)."""
    return [mav.odometry_encode(time_usec, mavlink2.MAV_FRAME_LOCAL_NED,
                                mavlink2.MAV_FRAME_LOCAL_NED, *POS, Q, *VEL, *RATES,
                                COVARIANCE_UNKNOWN, COVARIANCE_UNKNOWN, 0,
                                mavlink2.MAV_ESTIMATOR_TYPE_UNKNOWN, 100)]


class StatePacker:
    """The state datagram's frame as the bridge packs it (sitl.hil.HilFrames.state_frame)."""

    def __init__(self, mav: mavlink2.MAVLink) -> None:
        self.odometry = Packer(mav, mavlink2.MAVLink_odometry_message).with_fixed_tail(
            ODOMETRY_TAIL)

    def frames(self, time_usec: int) -> list[bytes]:
        return [self.odometry(time_usec, *TRUTH)]


class Pair:
    """Process A's endpoint and a responder process B for one variant (unsigned or signed)."""

    def __init__(self, key: bytes | None, spin_s: float) -> None:
        ctx = mp.get_context("spawn")
        self.ep = MavlinkEndpoint((LOCALHOST, 0), system_id=BRIDGE_SYSTEM_ID,
                                  component_id=BRIDGE_COMPONENT_ID, signing_key=key)
        self.ep.spin_s = spin_s
        self.packer = StatePacker(self.ep.mav)
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=responder, args=(self.ep.address, key, spin_s, child),
                                daemon=True)
        self.proc.start()
        self.peer: tuple[str, int] | None = None
        self.k = 0
        self.resends = 0
        self.times: list[float] = []
        self.peer_counters: dict[str, object] = {}

    def connect(self) -> None:
        if not self.conn.poll(30.0):
            raise RuntimeError("the responder process did not start within 30 s")
        self.peer = tuple(self.conn.recv())

    def run(self, ticks: int, record: bool) -> None:
        ep, frames, peer = self.ep, self.packer.frames, self.peer
        perf = time.perf_counter
        for _ in range(ticks):
            t_usec = self.k * TICK_USEC
            self.k += 1
            start = perf()
            ep.send_frames(frames(t_usec), peer)
            while True:
                msgs, addr = ep.receive(1.0)
                if addr is None:  # lost datagram (should not happen on localhost): resend
                    self.resends += 1
                    if self.resends > 20:
                        raise RuntimeError("the responder stopped answering")
                    ep.send_frames(frames(t_usec), peer)
                    continue
                if any(m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_usec
                       for m in msgs):
                    break
            if record:
                self.times.append(perf() - start)

    def close(self) -> None:
        try:
            if self.peer is not None and self.proc.is_alive():
                self.ep.send([self.ep.mav.statustext_encode(mavlink2.MAV_SEVERITY_NOTICE,
                                                            b"flight complete")], self.peer)
                self.peer_counters = self.conn.recv() if self.conn.poll(10.0) else {}
            self.proc.join(10.0)
        finally:
            if self.proc.is_alive():
                self.proc.terminate()
                self.proc.join(5.0)
            self.ep.close()

    def summary(self) -> dict[str, object]:
        us = np.array(self.times) * 1e6
        return {"ticks": len(us), "median_us": float(np.median(us)),
                "p90_us": float(np.percentile(us, 90)), "p99_us": float(np.percentile(us, 99)),
                "mean_us": float(us.mean()), "resends": self.resends,
                "a_counters": self.ep.counters.as_dict(), "b_counters": self.peer_counters}


def round_trips(variants: dict[str, tuple[bytes | None, float]], ticks: int,
                chunk: int = 500) -> dict[str, dict[str, object]]:
    """The variants (name -> signing key, polling time) run side by side, alternating chunks
    of ticks, so a change in the machine's load hits all alike."""
    pairs = {name: Pair(key, spin) for name, (key, spin) in variants.items()}
    try:
        for pair in pairs.values():
            pair.connect()
        for pair in pairs.values():
            pair.run(WARMUP_TICKS, record=False)
        for _ in range(0, ticks, chunk):
            for pair in pairs.values():
                pair.run(chunk, record=True)
    finally:
        for pair in pairs.values():
            pair.close()
    return {name: pair.summary() for name, pair in pairs.items()}


# -- in-process breakdown ---------------------------------------------------------------
class Codec:
    """Both ends' encode/pack and parse, in this process, for one variant."""

    def __init__(self, key: bytes | None) -> None:
        self.bridge = MavlinkEndpoint((LOCALHOST, 0), system_id=BRIDGE_SYSTEM_ID,
                                      component_id=BRIDGE_COMPONENT_ID, signing_key=key)
        self.ctl = MavlinkEndpoint((LOCALHOST, 0), system_id=CONTROLLER_SYSTEM_ID,
                                   component_id=CONTROLLER_COMPONENT_ID, signing_key=key)
        self.controls = [0.51, 0.52, 0.53, 0.54] + [0.0] * 12
        self.k = 0
        self.state_packer = StatePacker(self.bridge.mav)
        self.actuator_packer = Packer(self.ctl.mav, mavlink2.MAVLink_hil_actuator_controls_message)

    def pack_state(self) -> bytes:
        self.k += 1
        return b"".join(self.state_packer.frames(self.k * TICK_USEC))

    def pack_state_pymavlink(self) -> bytes:
        self.k += 1
        mav = self.bridge.mav
        return b"".join(self.bridge.pack(m) for m in state_messages(mav, self.k * TICK_USEC))

    def pack_actuator(self) -> bytes:
        self.k += 1
        return self.actuator_packer.frame(self.k * TICK_USEC, self.controls,
                                          mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, 1)

    def rejected(self) -> int:
        c1, c2 = self.ctl.counters, self.bridge.counters
        return c1.bad_signature + c2.bad_signature + c1.bad_data + c2.bad_data

    def close(self) -> None:
        self.bridge.close()
        self.ctl.close()


def _block_us(fn, args: list) -> float:
    start = time.perf_counter()
    for a in args:
        fn(a)
    return 1e6 * (time.perf_counter() - start) / len(args)


def _calls_us(fn, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1e6 * (time.perf_counter() - start) / calls


def breakdown(variants: dict[str, bytes | None], size: int = 200,
              blocks: int = 20) -> dict[str, dict[str, float]]:
    """Medians over `blocks` blocks of `size` calls; the variants alternate block by block.
    Every parse gets a frame packed for it (after all earlier ones), so signed frames are
    never replays."""
    codecs = {name: Codec(key) for name, key in variants.items()}
    costs: dict[str, dict[str, list[float]]] = {
        name: {"state_encode_pack_us": [], "state_pymavlink_encode_pack_us": [],
               "state_parse_us": [], "actuator_encode_pack_us": [],
               "actuator_parse_us": []} for name in variants}
    sizes: dict[str, dict[str, float]] = {}
    try:
        for c in codecs.values():  # warm-up, and the signing streams get set up
            for _ in range(200):
                c.ctl.parse(c.pack_state())
                c.bridge.parse(c.pack_actuator())
        for _ in range(blocks):
            for name, c in codecs.items():
                cost = costs[name]
                cost["state_encode_pack_us"].append(_calls_us(c.pack_state, size))
                cost["state_pymavlink_encode_pack_us"].append(
                    _calls_us(c.pack_state_pymavlink, size))
                cost["actuator_encode_pack_us"].append(_calls_us(c.pack_actuator, size))
                frames = [c.pack_state() for _ in range(size)]
                cost["state_parse_us"].append(_block_us(c.ctl.parse, frames))
                sizes.setdefault(name, {})["state_datagram_bytes"] = len(frames[0])
                frames = [c.pack_actuator() for _ in range(size)]
                cost["actuator_parse_us"].append(_block_us(c.bridge.parse, frames))
                sizes[name]["actuator_datagram_bytes"] = len(frames[0])
        for name, c in codecs.items():
            if c.rejected():
                raise RuntimeError(f"{c.rejected()} frames were rejected in the {name} breakdown")
    finally:
        for c in codecs.values():
            c.close()
    return {name: {**{k: statistics.median(v) for k, v in costs[name].items()}, **sizes[name]}
            for name in variants}


# -- closed loop ----------------------------------------------------------------------------
def fly(duration_s: float | None, control_hz: int) -> dict[str, object]:
    from fosmc_link.experiment.flight import fly_mission
    from fosmc_link.experiment.spec import prepare_mission

    changes: dict[str, object] = {"sim.physics_hz": 1000, "sim.control_hz": control_hz}
    if duration_s is not None:
        changes["duration_s"] = duration_s
    mission = prepare_mission(MISSION).with_changes(changes)
    with tempfile.TemporaryDirectory(prefix="bench-link-") as tmp:
        result = fly_mission(mission, Path(tmp) / "run", figures=False)
    meta = result.flight.meta
    return {"duration_s": mission.duration_s, "control_hz": control_hz,
            "wall_time_s": meta["wall_time_s"], "real_time_factor": meta["real_time_factor"],
            "bridge_peak_rss_mib": meta.get("bridge", {}).get("peak_rss_mib"),
            "controller_peak_rss_mib": meta.get("controller_process", {}).get("peak_rss_mib"),
            "controller_rtf": meta.get("controller_process", {}).get("real_time_factor"),
            "ticks": meta.get("controller_process", {}).get("ticks"),
            "passed": result.passed}


def whole_job() -> float:
    """Wall seconds of `fosmc-link run --no-figures --quiet` of the shipped mission (40 s,
    also with --quick) as a user runs it, in a new interpreter: its start, the two
    processes' start-up, the flight, merging the logs, writing timeseries.csv and
    summary.json."""
    with tempfile.TemporaryDirectory(prefix="bench-job-") as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "fosmc_link.cli", "run", MISSION, "--no-figures",
                        "--quiet", "--out", str(Path(tmp) / "run")], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - start


#: the probe's slowest round over its fastest below which the run says the machine changed
#: speed (here about half the runs' rounds read within 10 % of each other, and in the others
#: one round or more fell in a slower spell: 0.60-0.84 over 21 runs)
PROBE_STEADY = 0.85


def machine_probe(plant, blocks: int = 5, steps: int = 4_000) -> float:  # noqa: ANN001
    """Bare JSBSim run() steps per second, the median of `blocks` blocks: the same fixed work
    timed in this process before each round of flights, so that a slow spell of the machine
    shows beside the flights it slowed (bench_plant.py's bare figure, done quickly)."""
    run = plant._fdm.run
    rates = []
    for _ in range(blocks):
        plant.reset()
        start = time.perf_counter()
        for _ in range(steps):
            run()
        rates.append(steps / (time.perf_counter() - start))
    return statistics.median(rates)


def closed_loop(quick: bool) -> dict[str, object]:
    """Start-up flights and full flights at each rate, interleaved round by round, so a change
    in the machine's speed (this VM's varies by tens of percent over minutes) hits all alike.
    The figure is the median; the fastest run is shown beside it."""
    duration = 5.0 if quick else None
    repeats = 1 if quick else 3
    startup_runs: list[dict[str, object]] = []
    runs: dict[int, list[dict[str, object]]] = {hz: [] for hz in RTF_TARGETS}
    jobs: list[float] = []
    probes: list[float] = []
    from sitl.plant import JsbsimQuad

    plant = JsbsimQuad(terrain_below_home_m=100.0)
    for k in range(repeats):
        probes.append(machine_probe(plant))
        startup_runs.append(fly(0.1, 250))
        for hz in RTF_TARGETS:
            runs[hz].append(fly(duration, hz))
        jobs.append(whole_job())
        print(f"  round {k + 1}/{repeats}: probe {probes[-1]:,.0f} JSBSim steps/s, "
              f"start-up {startup_runs[-1]['wall_time_s']:.2f} s, "
              + ", ".join(f"{hz} Hz wall {runs[hz][-1]['wall_time_s']:.2f} s" for hz in runs)
              + f", whole job {jobs[-1]:.2f} s", flush=True)
    startup = statistics.median(r["wall_time_s"] for r in startup_runs)
    out: dict[str, object] = {"startup_runs": startup_runs, "startup_s": startup, "rates": {},
                              "job_runs_s": jobs, "job_s": statistics.median(jobs),
                              "probe_steps_per_s": probes}
    plant.close()
    for hz, rr in runs.items():
        walls = [r["wall_time_s"] for r in rr]
        wall = statistics.median(walls)
        sim_s = rr[0]["duration_s"]
        out["rates"][hz] = {
            "runs": rr, "sim_duration_s": sim_s, "wall_time_s": wall,
            "rtf_net": sim_s / max(wall - startup, 1e-9), "rtf_with_startup": sim_s / wall,
            "rtf_net_fastest": sim_s / max(min(walls) - startup, 1e-9),
            "controller_rtf": statistics.median(r["controller_rtf"] or 0.0 for r in rr)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--quick", action="store_true",
                        help="5,000 round trips, 5 s flights once each (under 20 s)")
    args = parser.parse_args()

    load = os.getloadavg()
    print(f"load average (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
          f" on {os.cpu_count()} CPUs; python {platform.python_version()}")
    ticks = 5_000 if args.quick else 10_000
    variants = {"unsigned": None, "signed": KEY}
    results: dict[str, object] = {
        "round_trip": round_trips({"unsigned": (None, SPIN_S), "signed": (KEY, SPIN_S),
                                   "unsigned, blocking reads": (None, 0.0)}, ticks),
        "breakdown": breakdown(variants, blocks=10 if args.quick else 20),
    }
    results["closed_loop"] = closed_loop(args.quick)
    flights = [r for rate in results["closed_loop"]["rates"].values() for r in rate["runs"]]
    for who in ("bridge", "controller"):
        peaks = [r[f"{who}_peak_rss_mib"] for r in flights if r[f"{who}_peak_rss_mib"]]
        results[f"{who}_peak_rss_mib"] = max(peaks) if peaks else float("nan")

    rows: list[tuple[str, float, str, float | None, str]] = []
    for name in ("unsigned", "signed"):
        rt, bd = results["round_trip"][name], results["breakdown"][name]
        rows.append((f"(d) round trip, {name} (median)", rt["median_us"], "us", None, ""))
        rows.append((f"    p90 / p99, {name}", rt["p90_us"], "us", None,
                     f"p99 {rt['p99_us']:.0f} us"))
        rows.append((f"    state pack, {name}", bd["state_encode_pack_us"], "us", None,
                     f"{bd['state_datagram_bytes']} B, fosmc_link.protocol.wire"))
        rows.append((f"    same with pymavlink, {name}", bd["state_pymavlink_encode_pack_us"],
                     "us", None, "encode + pack"))
        rows.append((f"    state parse, {name}", bd["state_parse_us"], "us", None, ""))
        rows.append((f"    actuator pack, {name}", bd["actuator_encode_pack_us"], "us",
                     None, f"{bd['actuator_datagram_bytes']} B"))
        rows.append((f"    actuator parse, {name}", bd["actuator_parse_us"], "us", None, ""))
    rt = results["round_trip"]["unsigned, blocking reads"]
    rows.append(("(d) round trip, unsigned, blocking reads", rt["median_us"], "us", None,
                 "no polling: two process wake-ups"))
    cl = results["closed_loop"]
    rows.append(("(e) start-up (0.1 s mission wall)", cl["startup_s"], "s", STARTUP_LIMIT_S,
                 "limit / figure"))
    for hz, target in RTF_TARGETS.items():
        r = cl["rates"][hz]
        rows.append((f"(e) RTF {hz} Hz, 40 s/(wall-start-up)" if not args.quick else
                     f"(e) RTF {hz} Hz, {r['sim_duration_s']:g} s/(wall-start-up)",
                     r["rtf_net"], "x", target, f"wall {r['wall_time_s']:.2f} s"))
        rows.append((f"    fastest of {len(r['runs'])}", r["rtf_net_fastest"], "x", None, ""))
        rows.append((f"    RTF {hz} Hz incl. start-up", r["rtf_with_startup"], "x", None, ""))
        rows.append((f"    RTF {hz} Hz, controller's own", r["controller_rtf"], "x", None, ""))

    probes = cl["probe_steps_per_s"]
    rows.append(("    machine probe, bare JSBSim run()", statistics.median(probes) / 1e3,
                 "k/s", None, "steps per s before each round: "
                 + ", ".join(f"{p / 1e3:.0f}k" for p in probes)))
    rows.append(("(e) whole job, fosmc-link run, 250 Hz", cl["job_s"], "s", None,
                 "interpreter start to summary.json, figures off"))
    rows.append(("(f) peak RSS, bridge / controller process", results["bridge_peak_rss_mib"],
                 "MiB", None, f"controller {results['controller_peak_rss_mib']:.1f} MiB "
                 "(VmHWM, largest of the flights)"))
    print(f"\nMAVLink link, {ticks} round trips per variant; {MISSION} lockstep, physics"
          " 1 kHz (ratio >= 1 meets the target)")
    print(f"{'measure':<44} {'figure':>9} {'unit':<4} {'limit':>6} {'ratio':>6}  note")
    table = []
    for name, value, unit, limit, note in rows:
        ratio = None
        if limit is not None:
            ratio = limit / value if unit == "s" else value / limit
        lim = "-" if limit is None else f"{limit:g}"
        rat = "-" if ratio is None else f"{ratio:.2f}"
        print(f"{name:<44} {value:>9.2f} {unit:<4} {lim:>6} {rat:>6}  {note}")
        table.append({"measure": name.strip(), "figure": value, "unit": unit, "limit": limit,
                      "ratio": ratio, "ratio_definition": None if limit is None else
                      ("limit / figure" if unit == "s" else "figure / limit")})
    steadiness = min(probes) / max(probes)
    cl["probe_min_over_max"] = steadiness
    if steadiness < PROBE_STEADY:
        print(f"note: the machine probe's rounds differ (slowest / fastest {steadiness:.2f}): "
              "the machine's speed changed during this run, and each figure is the median of "
              "rounds that ran at different speeds; run it again to compare")
    end_load = os.getloadavg()
    print(f"load average at the end: {end_load[0]:.2f} {end_load[1]:.2f} {end_load[2]:.2f}")

    if args.json is not None:
        out = {"benchmark": "link", "loadavg": load, "loadavg_end": end_load,
               "quick": args.quick, "results": results, "table": table}
        args.json.write_text(json.dumps(out, indent=2, default=str) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
