"""Command line: `fosmc-link run | compare | campaign | envelope | report | missions | control |
hover-check`.

    fosmc-link run                       # the built-in default: the paper's Example 2
    fosmc-link run missions/hover-motor-loss.toml --out runs/hover
    fosmc-link compare missions/comparison.toml --controllers fosmc:tuned,smc,pid,pd
    fosmc-link campaign campaigns/fault-envelope.toml --workers 2 --out runs/envelope
    fosmc-link envelope runs/envelope/results.parquet
    fosmc-link report runs/hover         # summary.json and the figures again, from the logs
    fosmc-link missions                  # the shipped missions, with their descriptions
    fosmc-link control --config controller.json --bridge 127.0.0.1:14560
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fosmc_link.protocol.bounds import UPPER_BOUNDS
from fosmc_link.protocol.ids import EXIT_CONFIG as EXIT_MISSION
from fosmc_link.protocol.ids import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from fosmc_link.protocol.ids import EXIT_LINK_LOST as EXIT_FLIGHT  # a process of a run failed


def _seconds_within(low_s: float, high_s: float, *,
                    low_included: bool = False) -> Callable[[str], float]:
    """An argparse type: a number of seconds in (low_s, high_s], or [low_s, high_s] with
    `low_included` (argparse names the option in its error)."""
    def seconds(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        above = value >= low_s if low_included else value > low_s
        if not (math.isfinite(value) and above and value <= high_s):
            raise argparse.ArgumentTypeError(
                f"must be a number of seconds {'>=' if low_included else '>'} {low_s:g} "
                f"and <= {high_s:g}, got {text}")
        return value
    return seconds


def _hover_check(args: argparse.Namespace) -> int:
    import numpy as np

    from sitl.plant import InitialState, JsbsimQuad

    with JsbsimQuad(dt_s=args.dt, initial=InitialState(position_ned_m=(0, 0, -2))) as plant:
        u = plant.params.hover_command
        for _ in range(round(args.duration / args.dt)):
            plant.step([u] * 4)
        s = plant.state()
    drift_mm = (-s.position_ned_m[2] - 2.0) * 1e3
    horizontal_m = np.hypot(*s.position_ned_m[:2])
    print(f"hover check: {args.duration:.1f} s at dt {args.dt * 1e3:.2f} ms, u = {u:.4f}")
    print(f"  altitude drift {drift_mm:+.4f} mm, horizontal {horizontal_m:.2e} m")
    return 0 if abs(drift_mm) <= 1.0 else 1


class Progress:
    """A one-line progress bar on stderr, silent when stderr is not a terminal."""

    def __init__(self, label: str, enabled: bool | None = None) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = -1

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        pct = max(0, min(100, int(fraction * 100)))
        if pct != self._last:
            self._last = pct
            bar = "#" * (pct // 4) + "." * (25 - pct // 4)
            print(f"\r{self.label} [{bar}] {pct:3d}%", end="", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


def _print_summary(s: dict[str, Any], out: Path) -> None:
    print(f"mission {s['mission']}  controller {s['controller']}:{s['preset']}  "
          f"({s['transport']}, {s['real_time_factor']:.1f}x real time)")
    print(f"  RMS position error {s['rms_position_error_m']:.4f} m, max "
          f"{s['max_position_error_m']:.4f} m (from t = {s['metrics_window_s'][0]:g} s); "
          f"RMS attitude error {s['rms_attitude_error_rad']:.4f} rad")
    print(f"  chattering U1 {s['chattering_index']['U1']:.3g} N/s; saturated "
          f"{s['saturation_fraction']:.1%} of ticks")
    print(f"  report: {out}")


def _print_outcome(result: Any) -> int:
    """The last line of `run` and `report`: PASSED, FAILED: ... or done; the exit code."""
    na = result.summary.get("expect_not_applicable") or []
    na_text = f" (n/a: {', '.join(na)})" if na else ""
    if result.failures:
        print(f"FAILED: {result.failures[0]}" + (f" (+{len(result.failures) - 1} more)"
                                                 if len(result.failures) > 1 else ""))
        return EXIT_FAILED
    print(("PASSED" if result.mission.expect else "done (no [expect] block)") + na_text)
    return EXIT_OK


def _interrupted(exc: KeyboardInterrupt) -> int:
    from fosmc_link.experiment.flight import ReportInterrupted

    if isinstance(exc, ReportInterrupted):  # the flight is over and its logs are kept
        print(f"fosmc-link: {exc}", file=sys.stderr)
    else:
        print("fosmc-link: interrupted; both processes stopped", file=sys.stderr)
    return EXIT_INTERRUPTED


def _run(args: argparse.Namespace) -> int:
    from fosmc_link.experiment.flight import default_out_dir
    from fosmc_link.experiment.spec import (
        DEFAULT_MISSION,
        MissionError,
        load_mission,
        mission_notes,
    )

    try:
        mission = _with_log_options(load_mission(args.mission or DEFAULT_MISSION), args)
    except MissionError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    for note in mission_notes(mission):
        print(f"fosmc-link: note: {note}", file=sys.stderr)
    _print_log_policy(mission)
    out = args.out or default_out_dir(mission)
    result = _fly(mission, out, args, gcs_target=args.gcs_port)
    if isinstance(result, int):
        return result
    _print_summary(result.summary, out)
    return _print_outcome(result)


def _with_log_options(mission: Any, args: argparse.Namespace) -> Any:
    """`mission` with the command line's --full-rate-logs or --log-every-n-ticks."""
    every = 1 if args.full_rate_logs else args.log_every_n_ticks
    return mission if every is None else mission.with_changes({"log.every_n_ticks": every})


def _add_log_options(parser: argparse.ArgumentParser) -> None:
    logs = parser.add_mutually_exclusive_group()
    logs.add_argument("--full-rate-logs", action="store_true", help="log every control tick "
                      "however long the flight (default: past [log] row_budget ticks, 25,000, "
                      "every k-th tick, k = ceil(ticks / row_budget))")
    logs.add_argument("--log-every-n-ticks", type=int, metavar="N", help="log every N-th "
                      "control tick (the mission's [log] every_n_ticks)")


def _fly(mission: Any, out: Path, args: argparse.Namespace, label: str = "",
         **options: Any) -> Any:
    """fly_mission under a progress bar, as run and compare fly: its result, or the exit
    code once a line has said why it failed."""
    from fosmc_link.experiment.flight import FlightError, fly_mission
    from fosmc_link.experiment.out_dir import OutDirError

    progress = Progress(label or mission.name, None if not args.quiet else False)
    try:
        result = fly_mission(mission, out, transport="in-process" if args.in_process
                             else "mavlink", figures=not args.no_figures, progress=progress,
                             **options)
    except FlightError as exc:
        progress.done()
        print(f"fosmc-link: {label + ': ' if label else ''}flight failed: {exc}",
              file=sys.stderr)
        return EXIT_FLIGHT
    except OutDirError as exc:
        progress.done()
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    except KeyboardInterrupt as exc:
        progress.done()
        return _interrupted(exc)
    progress.done()
    return result


def _print_log_policy(mission: Any) -> None:
    """One line, for a flight whose logs keep fewer ticks than it flies."""
    from fosmc_link.experiment.spec_log import describe

    every = mission.log.every_n(mission.duration_s, mission.control_hz)
    if every > 1:
        ticks = round(mission.duration_s * mission.control_hz)
        print(f"fosmc-link: {describe(every, ticks, mission.control_hz, mission.log)}",
              file=sys.stderr)


def _report(args: argparse.Namespace) -> int:
    from fosmc_link.experiment.flight import rebuild_report
    from fosmc_link.experiment.run_folder import RunFolderError

    try:
        result = rebuild_report(args.run_dir, figures=not args.no_figures)
    except RunFolderError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    _print_summary(result.summary, args.run_dir)
    return _print_outcome(result)


def _fly_compared(missions: list[tuple[str, Any]], out: Path,
                  args: argparse.Namespace) -> list[tuple[str, Any]] | int:
    """Each controller's flight into OUT/<controller>; an exit code if one fails."""
    results = []
    for name, m in missions:
        r = _fly(m, out / name.replace(":", "-"), args, label=name)
        if isinstance(r, int):
            return r
        results.append((name, r))
    return results


def _compare(args: argparse.Namespace) -> int:
    from fosmc_link.experiment.flight import default_out_dir
    from fosmc_link.experiment.out_dir import OutDirError, claimed
    from fosmc_link.experiment.plots import write_comparison
    from fosmc_link.experiment.spec import (
        DEFAULT_MISSION,
        MissionError,
        load_mission,
        mission_notes,
        parse_controller,
    )
    from fosmc_link.experiment.verdict import PASS, verdict, verdict_line

    try:
        base = _with_log_options(load_mission(args.mission or DEFAULT_MISSION), args)
        names = (args.controllers.split(",") if args.controllers
                 else list(base.compare) or ["fosmc:tuned", "fosmc:tuned-beta0", "smc", "pid"])
        missions = [(n, base.with_controller(parse_controller(n))) for n in names]
    except MissionError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    for note in mission_notes(base):
        print(f"fosmc-link: note: {note}", file=sys.stderr)
    _print_log_policy(base)
    out = args.out or default_out_dir(base).with_name(default_out_dir(base).name + "-compare")
    try:
        with claimed(out):  # a new or empty folder: one subfolder per controller
            results = _fly_compared(missions, out, args)
    except OutDirError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    if isinstance(results, int):
        return results
    rows = [{"controller": n, "verdict": verdict(r.summary)[0], "reasons": verdict(r.summary)[1],
             "not_applicable": r.summary["expect_not_applicable"],
             "rms_position_error_m": r.summary["rms_position_error_m"],
             "max_position_error_m": r.summary["max_position_error_m"],
             "rms_attitude_error_rad": r.summary["rms_attitude_error_rad"],
             "chattering_U1_n_s": r.summary["chattering_index"]["U1"],
             "chattering_U2_n_m_s": r.summary["chattering_index"]["U2"],
             "saturation_fraction": r.summary["saturation_fraction"],
             "flown_s": float(r.flight.t_s[-1]) if len(r.flight.t_s) else 0.0,
             "vehicle_lost": r.summary.get("vehicle_lost"),
             "passed": r.passed} for n, r in results]
    (out / "comparison.json").write_text(json.dumps(rows, indent=2))
    header = ("| controller | flown | RMS pos (m) | max pos (m) | RMS att (rad) "
              "| chatter U1 (N/s) | chatter U2 (N·m/s) | saturated |")
    lines = [header, "|" + "---|" * 8]
    for row in rows:
        # a lost vehicle's figures cover only the seconds it flew: say so in the row
        flown = f"{row['flown_s']:.3g} s" + (", vehicle lost" if row["vehicle_lost"] else "")
        lines.append(f"| {row['controller']} | {flown} | {row['rms_position_error_m']:.4g} | "
                     f"{row['max_position_error_m']:.4g} | {row['rms_attitude_error_rad']:.4g} | "
                     f"{row['chattering_U1_n_s']:.4g} | {row['chattering_U2_n_m_s']:.4g} | "
                     f"{row['saturation_fraction']:.1%} |")
    width = max(len(n) for n, _ in results)
    verdicts = [verdict_line(n, r.summary, width) for n, r in results]
    table = "\n".join(lines)
    (out / "comparison.md").write_text(f"# {base.name}: controller comparison\n\n{table}\n\n"
                                       "## Verdicts\n\n" + "".join(
                                           f"- {verdict_line(n, r.summary)}\n"
                                           for n, r in results))
    if not args.no_figures:
        write_comparison([r.flight for _, r in results], [n for n, _ in results], out)
    print(table)
    print("\n".join(["", *verdicts]))
    print(f"report: {out}")
    failed = [row["controller"] for row in rows if row["verdict"] != PASS]
    print(f"{len(failed)} of {len(rows)} controllers failed: {', '.join(failed)}" if failed
          else f"all {len(rows)} controllers passed")
    return EXIT_FAILED if failed else EXIT_OK


def _missions(args: argparse.Namespace) -> int:
    from fosmc_link.experiment.spec import MissionError, describe, shipped_missions

    shipped = shipped_missions()
    width = max((len(n) for n in shipped), default=0)
    for name, path in shipped.items():
        try:
            text = describe(path)
        except MissionError as exc:
            text = f"(unreadable: {exc})"
        print(f"{name:<{width}}  {text}".rstrip())
    return EXIT_OK


def package_version() -> str:
    """The installed distribution's version (importlib.metadata)."""
    from fosmc_link.experiment.provenance import package_version as version_of

    return version_of()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fosmc-link", description=__doc__, allow_abbrev=False,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", allow_abbrev=False,
                         help="fly a mission end to end (bridge + controller)")
    run.add_argument("mission", nargs="?", help="mission file or shipped name "
                     "(default: paper-example-2)")
    run.add_argument("--out", type=Path, help="report folder (default runs/<name>-<time>)")
    run.add_argument("--in-process", action="store_true", help="no MAVLink: one process")
    run.add_argument("--no-figures", action="store_true")
    run.add_argument("--gcs-port", type=int, help="also send telemetry to a ground station "
                     "listening on this UDP port of 127.0.0.1 (e.g. 14550)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_log_options(run)
    run.set_defaults(func=_run)
    cmp_ = sub.add_parser("compare", allow_abbrev=False,
                         help="fly one mission with several controllers")
    cmp_.add_argument("mission", nargs="?")
    cmp_.add_argument("--controllers", help="comma list, e.g. fosmc:tuned,fosmc:paper,smc,pid,pd")
    cmp_.add_argument("--out", type=Path)
    cmp_.add_argument("--in-process", action="store_true")
    cmp_.add_argument("--no-figures", action="store_true")
    cmp_.add_argument("--quiet", action="store_true")
    _add_log_options(cmp_)
    cmp_.set_defaults(func=_compare)
    from fosmc_link.cli_campaign import add_campaign_commands

    add_campaign_commands(sub)
    rep = sub.add_parser("report", allow_abbrev=False,
                         help="write a run folder's summary.json and figures again from its "
                         "files (mission.toml, the logs, flight.json)")
    rep.add_argument("run_dir", type=Path, help="a run folder written by run or compare")
    rep.add_argument("--no-figures", action="store_true")
    rep.set_defaults(func=_report)
    ms = sub.add_parser("missions", allow_abbrev=False,
                        help="list the shipped missions, one per line, with their description")
    ms.set_defaults(func=_missions)
    ctl = sub.add_parser("control", allow_abbrev=False,
                         help="the offboard controller process (flies a bridge)")
    from fosmc_link.offboard import add_arguments, control_main

    add_arguments(ctl)
    ctl.set_defaults(func=control_main)
    hc = sub.add_parser("hover-check", allow_abbrev=False,
                         help="open-loop hover of the JSBSim plant")
    hc.add_argument("--duration", default=10.0,
                    type=_seconds_within(0.0, UPPER_BOUNDS["duration_s"]),
                    help="seconds (default 10)")
    # the plant's step: at most 0.05 s (JsbsimQuad), at least the finest physics rate's
    hc.add_argument("--dt", default=0.001,
                    type=_seconds_within(1.0 / UPPER_BOUNDS["physics_hz"], 0.05, low_included=True),
                    help="physics step, s (default 0.001)")
    hc.set_defaults(func=_hover_check)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
