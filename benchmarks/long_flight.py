"""A 30-minute lockstep flight over MAVLink with faults switching on and off, flown by
`fosmc-link run`, and its report rebuilt by `fosmc-link report`.

    python benchmarks/long_flight.py [--minutes 30] [--logs default|full|both] [--json F]
                                     [--out DIR]

The mission flies a circle at 2 m while faults come and go (U1 loss, a motor loss, a bias, a
drift, in turn, 10 s each): every 20 s, or, on a flight longer than a mission's 16 faults
fill that way (MAX_FAULTS, all held from the start), 16 spread evenly over it. Each flight
(the default log policy, and with --full-rate-logs) runs `fosmc-link run` as a subprocess
and samples its two processes' resident memory while it flies.
Afterwards it measures and checks:

- memory: RSS growth of the bridge and the controller from minute 1 to the end (limit
  20 MB);
- the run folder's size (limit 100 MB with the default policy) and the rows of each log:
  ceil(ticks / k) for a log that keeps one tick in k;
- the tlog: its messages against the bridge's counters (all of them at full rate; about
  1 / k of the sim link's with one tick in k);
- the report: `fosmc-link report DIR` in a subprocess, its peak RSS (ru_maxrss from wait4:
  the report process or its drawing child, the larger; limit 200 MB), and that it writes
  the run's summary.json again byte for byte;
- at full rate, the fractional operator: the SOE evaluator against an exact (FFT)
  Gruenwald-Letnikov reference on the flight's own D^beta input, over every tick, and how
  much D^beta of a one-signed input fades over the flight (docs/controller.md, "Fractional
  memory over long flights").

It prints a table and writes JSON. Nothing here is pass/fail for CI.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fosmc_link.protocol.wire import MAGIC_V2, frame_len
from sitl.fault_injector import MAX_FAULTS

ROOT = Path(__file__).resolve().parent.parent
FOLDER_LIMIT_MB, REPORT_LIMIT_MB, GROWTH_LIMIT_MB = 100.0, 200.0, 20.0


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def children(pid: int) -> dict[str, int]:
    """The bridge's and the controller's pids among `pid`'s children."""
    found: dict[str, int] = {}
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return found
    for kid in kids:
        try:
            cmd = Path(f"/proc/{kid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"sitl.bridge" in cmd:
            found["bridge"] = int(kid)
        elif b"control" in cmd:
            found["controller"] = int(kid)
    return found


def fault_schedule(duration_s: float) -> list[dict]:
    kinds = [
        {"target": "U1", "kind": "loss_of_effectiveness", "rho": 0.8},
        {"target": "motor2", "kind": "loss_of_effectiveness", "rho": 0.6},
        {"target": "motor3", "kind": "bias", "bias": 0.03},
        {"target": "motor4", "kind": "drift", "rate": -0.005},
    ]
    # every 20 s from 10 s, as far as a mission's cap allows; beyond, the cap spread out
    every_s = max(20.0, (duration_s - 20.0) / MAX_FAULTS)
    faults, t, i = [], 10.0, 0
    while t + 10.0 < duration_s and i < MAX_FAULTS:
        faults.append({**kinds[i % len(kinds)], "start_s": t, "end_s": t + 10.0})
        t += every_s
        i += 1
    return faults


def mission_dict(duration_s: float) -> dict:
    return {
        "name": "long-flight", "duration_s": duration_s, "seed": 3,
        "initial": {"position_ned_m": [1.0, 0.0, -2.0]},
        "trajectory": {"kind": "circle", "radius_m": 1.0, "period_s": 10.0,
                       "center_m": [0.0, 0.0, 2.0]},
        "faults": fault_schedule(duration_s),
        "sim": {"peer_timeout_s": 30.0},
    }


def tlog_frames(path: Path) -> int:
    """The MAVLink frames of a tlog (8-byte stamp, then a MAVLink 2 frame, each)."""
    data = path.read_bytes()
    i, n, count = 0, len(data), 0
    while i + 11 <= n and data[i + 8] == MAGIC_V2:  # frame_len reads three bytes
        i += 8 + frame_len(data, i + 8)
        count += 1
    return count


def lines(path: Path) -> int:
    with path.open("rb") as fh:
        return sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 24), b"")) - 1


def fly(mission_file: Path, out: Path, full_rate: bool) -> dict:
    """`fosmc-link run` of the mission into `out`, its processes' memory sampled."""
    exe = shutil.which("fosmc-link") or str(Path(sys.executable).with_name("fosmc-link"))
    cmd = [exe, "run", str(mission_file), "--out", str(out), "--quiet"]
    if full_rate:
        cmd.append("--full-rate-logs")
    with (out.parent / f"{out.name}.stdout").open("w") as fh:
        run = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        samples: dict[str, list[tuple[float, float]]] = {"bridge": [], "controller": []}
        wall0 = time.perf_counter()
        while run.poll() is None:
            for name, pid in children(run.pid).items():
                rss = rss_mb(pid)
                if rss is not None:
                    samples[name].append((time.perf_counter() - wall0, rss))
            time.sleep(1.0)
    wall = time.perf_counter() - wall0

    def growth(name: str) -> float:
        after_1min = [v for t, v in samples[name] if t >= min(60.0, wall / 10)]
        return max(after_1min) - after_1min[0] if after_1min else math.nan

    return {"exit_code": run.returncode, "wall_s": wall,
            "rss_growth_mb": {k: growth(k) for k in samples}}


def report_rss(out: Path) -> dict:
    """`fosmc-link report out` in a subprocess: its peak RSS, exit code and whether it
    wrote the same summary.json."""
    exe = shutil.which("fosmc-link") or str(Path(sys.executable).with_name("fosmc-link"))
    before = (out / "summary.json").read_bytes()
    wall0 = time.perf_counter()
    with (out.parent / f"{out.name}.report.stdout").open("w") as fh:
        proc = subprocess.Popen([exe, "report", str(out)], stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    return {"peak_rss_mb": usage.ru_maxrss / 1024.0, "exit_code": proc.returncode,
            "wall_s": time.perf_counter() - wall0,
            "summary_identical": (out / "summary.json").read_bytes() == before}


def fractional_check(out: Path, duration_s: float, control_hz: int) -> dict:
    """The SOE evaluator against the exact GL sum on the flight's own input (every tick)."""
    from scipy.signal import fftconvolve

    from fosmc_link.control.fosmc.fractional import SoeGL, gl_increment_weights
    from fosmc_link.control.fosmc.law import preset
    from fosmc_link.experiment.flight import merge_logs

    result = merge_logs(out / "controller.csv", out / "bridge.csv", {})
    g = preset("tuned").z
    u = np.clip(result.s[:, 0] / g.boundary_layer, -1.0, 1.0)
    h = 1.0 / control_hz
    soe = SoeGL(g.beta, h, 1).run(u[:, None])[:, 0]
    du = np.diff(np.concatenate([[0.0], u]))
    w = gl_increment_weights(g.beta, len(u))
    ref = fftconvolve(du, w)[: len(u)] * h ** (-g.beta)
    scale = fftconvolve(np.abs(du), w)[: len(u)] * h ** (-g.beta)
    significant = scale > 1e-9  # where the input has not moved at all, both are ~0
    err = np.abs(soe - ref)
    rel = float(np.max(err[significant] / scale[significant])) if np.any(significant) else 0.0
    return {"fractional_max_rel_error": rel, "fractional_bound": 1e-6,
            "d_beta_fade_end_over_1s": duration_s ** (-g.beta)}


def measure(mission_file: Path, out: Path, duration_s: float, control_hz: int,
            full_rate: bool) -> dict:
    flight = fly(mission_file, out, full_rate)
    run = json.loads((out / "run.json").read_text())
    every = run["log_every_n_ticks"]
    ticks = round(duration_s * control_hz)
    bsum = json.loads((out / "bridge_summary.json").read_text())
    sim, gcs = bsum["sim_link"], bsum["gcs_link"]
    summary = json.loads((out / "summary.json").read_text())
    m = {
        **flight, "log_every_n_ticks": every, "log_rate_hz": run["log_rate_hz"],
        "folder_mb": sum(p.stat().st_size for p in out.iterdir() if p.is_file()) / 1e6,
        "files_mb": {p.name: p.stat().st_size / 1e6 for p in sorted(out.iterdir())
                     if p.suffix in (".csv", ".tlog")},
        "ticks": ticks, "rows_expected": math.ceil(ticks / every),
        "rows": {n: lines(out / n) for n in ("bridge.csv", "controller.csv", "timeseries.csv")},
        "tlog_messages": tlog_frames(out / "flight.tlog"),
        "sim_link_messages": sim["messages_sent"] + sim["messages_received"],
        "gcs_link_messages": gcs["messages_sent"] + gcs["messages_received"],
        "rms_position_error_m": summary["rms_position_error_m"],
        "max_position_error_m": summary["max_position_error_m"],
        "real_time_factor": summary["real_time_factor"],
        "report": report_rss(out),
    }
    if every == 1:
        m.update(fractional_check(out, duration_s, control_hz))
    return m


def print_table(name: str, m: dict) -> None:
    growth = m["rss_growth_mb"]
    rows = m["rows"]
    rep = m["report"]
    table = [
        ("logs keep one tick in", f"{m['log_every_n_ticks']} ({m['log_rate_hz']:g} Hz)", ""),
        ("run folder (MB)", f"{m['folder_mb']:.1f}",
         f"<= {FOLDER_LIMIT_MB:g}" if m["log_every_n_ticks"] > 1 else "-"),
        ("report peak RSS (MB)", f"{rep['peak_rss_mb']:.0f}", f"<= {REPORT_LIMIT_MB:g}"),
        ("report wall (s) / summary.json rebuilt byte for byte",
         f"{rep['wall_s']:.1f} / {rep['summary_identical']}", "True"),
        ("RSS growth, bridge / controller (MB)",
         f"{growth['bridge']:.1f} / {growth['controller']:.1f}", f"<= {GROWTH_LIMIT_MB:g}"),
        ("rows expected / bridge / controller / timeseries",
         f"{m['rows_expected']} / {rows['bridge.csv']} / {rows['controller.csv']} / "
         f"{rows['timeseries.csv']}", "equal"),
        ("tlog messages / counted (sim + gcs link)",
         f"{m['tlog_messages']} / {m['sim_link_messages'] + m['gcs_link_messages']}",
         "equal" if m["log_every_n_ticks"] == 1 else f"~1/{m['log_every_n_ticks']}"),
        ("RMS / max position error (m)",
         f"{m['rms_position_error_m']:.4f} / {m['max_position_error_m']:.4f}", ""),
        ("real-time factor / exit codes run, report",
         f"{m['real_time_factor']:.1f}x / {m['exit_code']}, {rep['exit_code']}", ""),
    ]
    if "fractional_max_rel_error" in m:
        table += [("SOE vs exact GL, max relative error",
                   f"{m['fractional_max_rel_error']:.2e}", "<= 1e-6"),
                  ("D^beta(const) at the end / at 1 s",
                   f"{m['d_beta_fade_end_over_1s']:.4f}", "(fades)")]
    print(f"{name}:")
    for label, value, limit in table:
        print(f"  {label:<52} {value!s:>26}  {limit}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--logs", choices=["default", "full", "both"], default="both",
                    help="which log policies to fly (default both)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, help="keep the run folders here")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    import tomli_w

    from fosmc_link.experiment.spec import mission_from_dict

    duration = args.minutes * 60.0
    data = mission_dict(duration)
    mission = mission_from_dict(data, "benchmarks/long_flight.py")
    root = args.out or Path(tempfile.mkdtemp(prefix="fosmc-long-"))
    root.mkdir(parents=True, exist_ok=True)
    mission_file = root / "long-flight.toml"
    mission_file.write_text(tomli_w.dumps(data))
    report: dict = {"simulated_s": duration, "faults": len(mission.faults), "out": str(root),
                    "limits_mb": {"folder": FOLDER_LIMIT_MB, "report_rss": REPORT_LIMIT_MB,
                                  "rss_growth": GROWTH_LIMIT_MB}}
    print(f"load average {os.getloadavg()}")
    for name in ("default", "full") if args.logs == "both" else (args.logs,):
        out = root / name
        report[name] = measure(mission_file, out, duration, mission.control_hz,
                               full_rate=name == "full")
        print_table(f"{args.minutes:g} min, {name} logs ({out})", report[name])
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
