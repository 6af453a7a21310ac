"""Fly a mission end to end and write its report (the Python API behind `fosmc-link run`).

    from fosmc_link.experiment.flight import fly_mission
    result = fly_mission("paper-example-2", out_dir="runs/ex2")
    assert result.passed, result.failures

Over MAVLink (the default) it starts the bridge (`fosmc-sitl`) and the offboard
controller (`fosmc-link control`) as two processes on free UDP ports of
127.0.0.1, waits for both, and stops them on any error or Ctrl-C, so no child
outlives it. `transport="in-process"` flies the same mission without sockets
(fast tests); in lockstep both give the same trajectory bit for bit.

The run folder holds: mission.toml, gains.json and run.json (the resolved mission, the
gains flown, the provenance: experiment/run_folder.py), flight.tlog (everything the
bridge sent and received), timeseries.csv (controller internals and bridge truth, one
row per tick) and flight.json (the flight's meta), bridge.csv and controller.csv (each
side's own log), sim.json and controller.json (what each process was given), the
processes' logs, summary.json and the figures. `rebuild_report` (`fosmc-link report`)
writes summary.json and the figures again from the folder's files alone.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fosmc_link.control.registry import (
    build_controller,
    build_trajectory,
    controller_settings,
    estimate_description,
)
from fosmc_link.experiment.children import (
    FlightError,
    check_exits,
    raise_if_failed,
    spawn,
    stop,
)
from fosmc_link.experiment.evaluate import evaluate, not_applicable
from fosmc_link.experiment.log_read import read_series
from fosmc_link.experiment.out_dir import claimed
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.run_folder import (
    jsonable,
    load_run,
    run_info,
    save_flight,
    write_start_files,
)
from fosmc_link.experiment.spec import Mission, load_mission
from fosmc_link.protocol.csvfloats import CsvError
from fosmc_link.protocol.ids import EXIT_VEHICLE_LOST
from fosmc_link.protocol.lifetime import ParentPipe
from fosmc_link.protocol.logs import BRIDGE_SERIES, BRIDGE_TEXT_COLUMNS, SERIES

#: how long a run waits for the bridge to end a flight its controller gave up, before it
#: stops the bridge itself (the controller's MAV_CMD_DO_FLIGHTTERMINATION may be lost)
BRIDGE_END_WAIT_S = 2.0

class ReportInterrupted(KeyboardInterrupt):
    """Ctrl-C while the report was written: the flight's logs are in `out_dir`, and
    `fosmc-link report out_dir` (`rebuild_report`) writes the report from them."""

    def __init__(self, out_dir: Path) -> None:
        super().__init__(f"interrupted while writing the report; the flight's logs are in "
                         f"{out_dir}; rebuild with `fosmc-link report {out_dir}`")
        self.out_dir = out_dir


@dataclass
class MissionResult:
    mission: Mission
    flight: FlightResult
    summary: dict[str, Any]
    out_dir: Path | None
    failures: list[str] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    def to_pandas(self) -> Any:
        """The flight's time series as a pandas DataFrame (FlightResult.to_pandas)."""
        return self.flight.to_pandas()


# -- merging the two sides' logs ---------------------------------------------------
def merge_logs(controller_csv: Path, bridge_csv: Path, meta: dict[str, Any]) -> FlightResult:
    """One FlightResult from the controller's internals and the bridge's truth, by tick.

    Both logs hold every number exact (fosmc_link.protocol.csvfloats), so the merged series are the
    doubles each process had; each series is read once, column-wise, straight into its array
    (experiment.log_read). A flight cut short leaves one log a row or two ahead of the
    other: the merge keeps the ticks both have."""
    try:
        bridge = read_series(bridge_csv, {k: SERIES[k] for k in BRIDGE_SERIES},
                             BRIDGE_TEXT_COLUMNS[:1])
        if tuple(bridge.header[-len(BRIDGE_TEXT_COLUMNS):]) != BRIDGE_TEXT_COLUMNS:
            raise FlightError(f"{bridge_csv} does not end with the columns "
                              f"{BRIDGE_TEXT_COLUMNS}")
        ctl = read_series(controller_csv, {k: w for k, w in SERIES.items()
                                           if k not in BRIDGE_SERIES})
    except CsvError as exc:
        raise FlightError(str(exc)) from None
    n = min(ctl.rows, bridge.rows)
    data = {k: (bridge if k in BRIDGE_SERIES else ctl).data[k][:n] for k in SERIES}
    return FlightResult(data=data, meta=dict(meta),
                        active_faults=bridge.texts[BRIDGE_TEXT_COLUMNS[0]][:n])


def partial_flight(out_dir: Path, error: FlightError) -> FlightResult:
    """The flight a child's death cut short (`error.reason` says how), from whatever logs
    and summaries its processes left in `out_dir`, its meta marked partial; `error` again
    when they left no rows to report."""
    meta: dict[str, Any] = {"transport": "mavlink-udp", "partial": True,
                            "partial_reason": error.reason}
    for key, name in (("bridge", "bridge_summary.json"),
                      ("controller_process", "controller_summary.json")):
        try:
            meta[key] = json.loads((out_dir / name).read_text())
        except (OSError, ValueError):
            pass  # the process died before it wrote it
    try:
        result = merge_logs(out_dir / "controller.csv", out_dir / "bridge.csv", meta)
    except (FlightError, OSError):
        raise error from None
    if not len(result.t_s):
        raise error
    return result


def write_report(result: FlightResult, mission: Mission, out_dir: Path, *,
                 figures: bool = True) -> MissionResult:
    metrics, failures = evaluate(result, mission)
    partial = result.meta.get("partial", False)
    if partial:  # a child died: what the logs hold up to then
        failures = [f"partial flight: {result.meta['partial_reason']}", *failures]
    kind, preset = mission.label()
    summary = {
        "mission": mission.name, "source": mission.source, "controller": kind,
        "preset": preset, "transport": result.meta.get("transport"),
        "duration_s": mission.duration_s, "seed": mission.seed,
        "real_time_factor": result.meta.get("real_time_factor"),
        **log_rate(result.meta, mission.control_hz),  # the rate of the rows behind the metrics
        **metrics,  # "vehicle_lost" and "spin" among them
        "expect": mission.expect.to_dict(), "expect_not_applicable": not_applicable(mission),
        "passed": not failures, "failures": failures, "partial": partial,
        **({"partial_reason": result.meta["partial_reason"]} if partial else {}),
        "faults": [dataclasses.asdict(f) for f in mission.faults],
        "disturbance": mission.disturbance.to_dict(),
    }
    for k in ("bridge", "controller_process"):
        if k in result.meta:
            summary[k] = result.meta[k]
    run = run_info(out_dir)
    summary["provenance"] = run["provenance"] if run else None
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=jsonable))
    paths: list[Path] = []
    if figures:  # matplotlib is imported only by a run that draws: 1 s of every start-up
        from fosmc_link.experiment.plots import write_figures

        paths = write_figures(result, out_dir)
    return MissionResult(mission, result, summary, out_dir, failures, paths)


def log_rate(meta: dict[str, Any], control_hz: int) -> dict[str, Any]:
    """log_every_n_ticks and log_rate_hz (Hz) of a flight's meta or run.json (1 and the
    control rate for a folder written before the logs could be thinned)."""
    every = meta.get("log_every_n_ticks", 1)
    return {"log_every_n_ticks": every, "log_rate_hz": control_hz / every}


def rebuild_report(run_dir: Path | str, *, figures: bool = True) -> MissionResult:
    """summary.json and the figures of a run folder, again, from its files alone
    (mission.toml, run.json, timeseries.csv, flight.json); RunFolderError for a folder
    that lacks one. The same files give the same summary.json, byte for byte."""
    run_dir = Path(run_dir)
    mission, flight = load_run(run_dir)
    return write_report(flight, mission, run_dir, figures=figures)


# -- processes -----------------------------------------------------------------------
def controller_command(mission: Mission, out_dir: Path, ports_file: Path) -> list[str]:
    """The offboard controller's command line for a flight of `mission` in `out_dir`."""
    cmd = [sys.executable, "-m", "fosmc_link.cli", "control", "--config",
           str(out_dir / "controller.json"), "--bridge-ports-file", str(ports_file),
           "--log", str(out_dir / "controller.csv"),
           "--summary", str(out_dir / "controller_summary.json"),
           "--peer-timeout", str(mission.sim.peer_timeout_s)]
    if mission.sim.mode == "realtime":
        # a state per tick of the wall clock: polling for 2 ms of each 4 ms tick would cost
        # half a core (the bridge does not poll in real time either), and the wake-up from
        # select, about 50 us, is nothing against the tick
        cmd += ["--spin-wait", "0"]
    return cmd


def write_inputs(mission: Mission, out_dir: Path, gcs_target: int | None) -> Path:
    """sim.json and controller.json, the checked spec each process is given; returns the
    path of the ports file the bridge will write."""
    out_dir.mkdir(parents=True, exist_ok=True)
    # port 0: the bridge lets the OS choose and reports what it got (no race for a port)
    (out_dir / "sim.json").write_text(json.dumps(
        mission.sim_config(sim_port=0, gcs_port=0, gcs_target=gcs_target), indent=2))
    (out_dir / "controller.json").write_text(json.dumps(mission.controller_config(), indent=2))
    ports_file = out_dir / "ports.json"
    ports_file.unlink(missing_ok=True)
    return ports_file


def bridge_command(out_dir: Path, ports_file: Path) -> list[str]:
    """The bridge's command line for a flight in `out_dir` (its sim.json written)."""
    return [sys.executable, "-m", "sitl.bridge", "--config", str(out_dir / "sim.json"),
            "--tlog", str(out_dir / "flight.tlog"), "--csv", str(out_dir / "bridge.csv"),
            "--summary", str(out_dir / "bridge_summary.json"), "--ports-file", str(ports_file)]


def _watch(procs: list[subprocess.Popen], out_dir: Path, limit_s: float, duration_s: float,
           progress: Callable[[float], None] | None) -> None:
    """Wait for both processes to end (or the controller to lose the vehicle), within
    `limit_s` of wall time; FlightError for a process that fails."""
    bridge, ctl = procs
    wall0 = time.perf_counter()
    while True:
        codes = [p.poll() for p in procs]
        if all(c is not None for c in codes):
            return
        if codes[1] == EXIT_VEHICLE_LOST:  # the flight is over: the controller told
            try:                            # the bridge, which ends it too
                bridge.wait(BRIDGE_END_WAIT_S)
            except subprocess.TimeoutExpired:  # the telling was lost: stop it
                stop([bridge])
            return
        raise_if_failed(bridge, ctl, out_dir)
        if time.perf_counter() - wall0 > limit_s:
            raise FlightError(f"flight did not finish within {limit_s:g} s of wall time")
        if progress is not None:
            progress(_progress_of(out_dir / "controller.csv", duration_s))
        running = [p for p in procs if p.poll() is None]
        if running:  # returns as soon as it exits: the wall time is not rounded up
            try:
                running[-1].wait(timeout=0.1)
            except subprocess.TimeoutExpired:
                pass


def fly_over_mavlink(mission: Mission, out_dir: Path, *, gcs_target: int | None = None,
                     progress: Callable[[float], None] | None = None,
                     timeout_s: float | None = None,
                     signing_key: bytes | None = None) -> FlightResult:
    """Fly `mission` as two processes over UDP; the merged logs of both."""
    ports_file = write_inputs(mission, out_dir, gcs_target)
    limit = timeout_s if timeout_s is not None else 120.0 + 5.0 * mission.duration_s
    wall0 = time.perf_counter()
    procs: list[subprocess.Popen] = []
    parent = ParentPipe()  # a kill -9 of this process still ends both children
    try:
        procs.append(spawn(bridge_command(out_dir, ports_file), out_dir / "bridge.log",
                            parent, signing_key))
        # at once, not after the bridge has bound: the controller reads the port from the
        # bridge's ports file once its own start-up is done, so the two start-ups overlap
        procs.append(spawn(controller_command(mission, out_dir, ports_file),
                            out_dir / "controller.log", parent, signing_key))
        parent.children_started()
        _watch(procs, out_dir, limit, mission.duration_s, progress)
    except BaseException:  # Ctrl-C included: no child outlives the run
        stop(procs)
        raise
    finally:
        parent.close()
    wall = time.perf_counter() - wall0
    lost = check_exits(procs, out_dir)
    controller_summary = json.loads((out_dir / "controller_summary.json").read_text())
    meta = {"transport": "mavlink-udp", "wall_time_s": wall,
            "real_time_factor": (controller_summary["t_end_s"] if lost
                                 else mission.duration_s) / wall,
            "bridge": json.loads((out_dir / "bridge_summary.json").read_text()),
            "controller_process": controller_summary}
    if lost:  # the controller's loss record: its monitor's, or the link's envelope
        meta["vehicle_lost"] = controller_summary["vehicle_lost"]
    estimates = estimates_of(mission)
    if estimates is not None:
        meta["estimates"] = estimates
    return merge_logs(out_dir / "controller.csv", out_dir / "bridge.csv", meta)


def estimates_of(mission: Mission) -> dict[str, Any] | None:
    """The controller's estimates (which adapt, their bounds) from the mission's settings,
    without building it: what the in-process runner asks the controller it flies."""
    settings = mission.settings or controller_settings(mission.controller.to_dict())
    return estimate_description(settings, mission.believed())


def _progress_of(csv_path: Path, duration_s: float) -> float:
    try:
        with csv_path.open("rb") as fh:
            fh.seek(max(0, csv_path.stat().st_size - 2048))
            tail = fh.read().splitlines()
        return float(tail[-2].split(b",")[0]) / duration_s if len(tail) > 2 else 0.0
    except (OSError, ValueError, IndexError):
        return 0.0


def fly_in_process(mission: Mission,
                   progress: Callable[[float], None] | None = None) -> FlightResult:
    from fosmc_link.experiment.runner import fly
    from fosmc_link.protocol.loss import monitor_from_config
    from sitl.config import SimConfig

    sim = SimConfig.from_dict(mission.sim_config(sim_port=0, gcs_port=0, gcs_target=None),
                              mission.source)
    controller = build_controller(mission.settings or mission.controller.to_dict(),
                                  mission.control_hz, model=mission.belief)
    loss = monitor_from_config(mission.loss.monitor_settings(
        mission.world.terrain_below_home_m, mission.truth()), mission.source)
    return fly(sim, controller, build_trajectory(mission.trajectory.to_dict()), progress,
               loss=loss)


def default_out_dir(mission: Mission, root: Path = Path("runs")) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return root / f"{mission.name}-{stamp}"


def fly_mission(mission: Mission | str | Path, out_dir: Path | str | None = None, *,
                transport: str = "mavlink", figures: bool = True,
                progress: Callable[[float], None] | None = None,
                gcs_target: int | None = None,
                signing_key: bytes | None = None, logs: bool = True) -> MissionResult:
    """Fly a mission (object, file or shipped name) and write its report to `out_dir`. When
    a child dies mid-flight, the report is written from the logs up to then, marked
    partial (`partial_flight`), and FlightError says where it is. `logs=False` leaves the
    flight's time series out of the folder (timeseries.csv and flight.json, about a tenth
    of a 10-s in-process flight's time), for a caller that keeps only the summary, as a
    campaign does: the summary is the same, and `rebuild_report` cannot rebuild the
    folder."""
    if not isinstance(mission, Mission):
        mission = load_mission(mission)
    out = Path(out_dir) if out_dir is not None else default_out_dir(mission)
    if transport not in ("mavlink", "in-process"):
        raise ValueError(f"transport must be 'mavlink' or 'in-process', got {transport!r}")
    with claimed(out):  # new or empty, and this flight's alone while it flies
        run = write_start_files(mission, out)
        died = None  # the FlightError of a child that died: the report is then partial
        if transport == "mavlink":
            try:
                result = fly_over_mavlink(mission, out, gcs_target=gcs_target,
                                          progress=progress, signing_key=signing_key)
            except FlightError as exc:
                if exc.reason is None:
                    raise
                died, result = exc, partial_flight(out, exc)
        else:
            result = fly_in_process(mission, progress)
        kind, preset = mission.label()
        result.meta.update(log_rate(run, mission.control_hz))
        result.meta.update(mission=mission.name, controller=kind, preset=preset,
                           fault_onsets_s=mission.fault_onsets_s,
                           true_mass_kg=mission.truth().mass_kg)  # f_1/m + d_z's truth
        if logs:
            save_flight(result, out)  # what the report needs, before the report
        try:
            report = write_report(result, mission, out, figures=figures)
        except KeyboardInterrupt:
            raise ReportInterrupted(out) from None
        if died is not None:
            raise FlightError(f"{died}; a partial report of its logs is in "
                              f"{out / 'summary.json'}", died.reason)
        return report
