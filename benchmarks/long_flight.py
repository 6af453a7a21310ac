"""A 30-minute lockstep flight over MAVLink with faults switching on and off.

    python benchmarks/long_flight.py [--minutes 30] [--json out.json] [--out DIR]

Two processes (bridge and controller) fly a circle at 2 m while faults come and
go every 20 s (U1 loss, a motor loss, a bias, a drift). While it flies, the
script samples both processes' resident memory. Afterwards it checks:

- memory: RSS growth of each process from minute 1 to the end (limit 20 MB);
- records: the bridge logged one row per tick, the controller one per tick,
  and the tlog holds every message the bridge counted as sent or received;
- the fractional operator: the SOE evaluator against an exact (FFT) Gruenwald-
  Letnikov reference on the flight's own D^beta input, over every tick, and
  how much D^beta of a one-signed input fades over the flight (docs/controller.md,
  "Fractional memory over long flights").

It prints a table and writes JSON. Nothing here is pass/fail for CI.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def fault_schedule(duration_s: float) -> list[dict]:
    kinds = [
        {"target": "U1", "kind": "loss_of_effectiveness", "rho": 0.8},
        {"target": "motor2", "kind": "loss_of_effectiveness", "rho": 0.6},
        {"target": "motor3", "kind": "bias", "bias": 0.03},
        {"target": "motor4", "kind": "drift", "rate": -0.005},
    ]
    faults, t, i = [], 10.0, 0
    while t + 10.0 < duration_s:
        faults.append({**kinds[i % len(kinds)], "start_s": t, "end_s": t + 10.0})
        t += 20.0
        i += 1
    return faults


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, help="keep the run folder here")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import subprocess

    from fosmc_link.control.fosmc.fractional import SoeGL, gl_increment_weights
    from fosmc_link.experiment.flight import merge_logs
    from fosmc_link.experiment.spec import mission_from_dict
    from fosmc_link.protocol.mavlink_udp import free_udp_port

    duration = args.minutes * 60.0
    mission = mission_from_dict({
        "name": "long-flight", "duration_s": duration, "seed": 3,
        "initial": {"position_ned_m": [1.0, 0.0, -2.0]},
        "trajectory": {"kind": "circle", "radius_m": 1.0, "period_s": 10.0,
                       "center_m": [0.0, 0.0, 2.0]},
        "faults": fault_schedule(duration),
    }, "benchmarks/long_flight.py")
    out = args.out or Path(tempfile.mkdtemp(prefix="fosmc-long-"))
    out.mkdir(parents=True, exist_ok=True)
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    (out / "sim.json").write_text(json.dumps(mission.sim_config(
        sim_port=sim_port, gcs_port=gcs_port, gcs_target=None)))
    (out / "controller.json").write_text(json.dumps(mission.controller_config()))
    py = sys.executable
    bridge = subprocess.Popen([py, "-m", "sitl.bridge", "--config", str(out / "sim.json"),
                               "--tlog", str(out / "flight.tlog"), "--csv",
                               str(out / "bridge.csv"), "--summary",
                               str(out / "bridge_summary.json")],
                              stderr=(out / "bridge.log").open("w"))
    ctl = subprocess.Popen([py, "-m", "fosmc_link.cli", "control", "--config",
                            str(out / "controller.json"), "--bridge", f"127.0.0.1:{sim_port}",
                            "--log", str(out / "controller.csv"), "--summary",
                            str(out / "controller_summary.json"), "--peer-timeout", "30"],
                           stderr=(out / "controller.log").open("w"))
    samples: list[tuple[float, float | None, float | None]] = []
    wall0 = time.perf_counter()
    while bridge.poll() is None or ctl.poll() is None:
        samples.append((time.perf_counter() - wall0, rss_mb(bridge.pid), rss_mb(ctl.pid)))
        time.sleep(1.0)
    wall = time.perf_counter() - wall0
    print(f"flight: {duration:.0f} s simulated in {wall:.0f} s of wall time; exit codes "
          f"bridge {bridge.returncode}, controller {ctl.returncode}")

    def growth(col: int) -> float:
        vals = [(t, s[col]) for t, *s in [(x[0], x[1], x[2]) for x in samples]
                if s[col] is not None]
        after_1min = [v for t, v in vals if t >= min(60.0, wall / 10)]
        return max(after_1min) - after_1min[0] if after_1min else float("nan")

    result = merge_logs(out / "controller.csv", out / "bridge.csv", {})
    n_ticks = round(duration * mission.control_hz)
    bsum = json.loads((out / "bridge_summary.json").read_text())
    from pymavlink import mavutil

    tlog_messages = 0
    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    while log.recv_msg() is not None:
        tlog_messages += 1
    counted = (bsum["sim_link"]["messages_sent"] + bsum["sim_link"]["messages_received"]
               + bsum["gcs_link"]["messages_sent"] + bsum["gcs_link"]["messages_received"])
    # the fractional operator on the flight's own input (the z channel: sat(s / layer))
    from fosmc_link.control.fosmc.law import preset

    g = preset("tuned").z
    u = np.clip(result.s[:, 0] / g.boundary_layer, -1.0, 1.0)
    h = 1.0 / mission.control_hz
    soe = SoeGL(g.beta, h, 1).run(u[:, None])[:, 0]
    from scipy.signal import fftconvolve

    du = np.diff(np.concatenate([[0.0], u]))
    ref = fftconvolve(du, gl_increment_weights(g.beta, len(u)))[: len(u)] * h ** (-g.beta)
    scale = fftconvolve(np.abs(du), gl_increment_weights(g.beta, len(u)))[: len(u)] * \
        h ** (-g.beta)
    err = np.abs(soe - ref)
    significant = scale > 1e-9  # where the input has not moved at all, both are ~0
    rel = float(np.max(err[significant] / scale[significant])) if np.any(significant) else 0.0
    # D^beta of a constant sign at 1 s and at the end of the flight
    fade = (duration ** (-g.beta)) / (1.0 ** (-g.beta))
    report = {
        "simulated_s": duration, "wall_s": wall, "real_time_factor": duration / wall,
        "exit_codes": [bridge.returncode, ctl.returncode],
        "rss_growth_mb": {"bridge": growth(0), "controller": growth(1)},
        "rss_limit_mb": 20.0,
        "ticks_expected": n_ticks, "bridge_rows": len(result.t_s),
        "controller_rows": sum(1 for _ in (out / "controller.csv").open()) - 1,
        "tlog_messages": tlog_messages, "messages_counted_by_bridge": counted,
        "fractional_max_rel_error": float(rel), "fractional_bound": 1e-6,
        "d_beta_fade_end_over_1s": fade,
        "rms_position_error_m": result.rms_position_error_m(5.0),
        "max_position_error_m": result.max_position_error_m(5.0),
        "faults": len(mission.faults), "out": str(out),
    }
    rows = [
        ("RSS growth, bridge (MB)", report["rss_growth_mb"]["bridge"], "<= 20"),
        ("RSS growth, controller (MB)", report["rss_growth_mb"]["controller"], "<= 20"),
        ("ticks: expected / bridge rows / controller rows",
         f"{n_ticks} / {report['bridge_rows']} / {report['controller_rows']}", "equal"),
        ("tlog messages / counted by the bridge", f"{tlog_messages} / {counted}", "equal"),
        ("SOE vs exact GL, max relative error", f"{rel:.2e}", "<= 1e-6"),
        ("D^beta(const) at the end / at 1 s", f"{fade:.4f}", "(fades)"),
        ("RMS / max position error (m)",
         f"{report['rms_position_error_m']:.4f} / {report['max_position_error_m']:.4f}", ""),
        ("real-time factor", f"{report['real_time_factor']:.1f}x", ""),
    ]
    print(f"load average {os.getloadavg()}")
    for name, value, limit in rows:
        print(f"  {name:<50} {value!s:>24}  {limit}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
