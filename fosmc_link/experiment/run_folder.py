"""The files of a run folder that make its report reproducible (`fosmc-link report DIR`).

Written at the flight's start:

- mission.toml: the resolved mission, every default filled (`Mission.to_dict`; TOML has
  no null, so keys whose value is None, the defaults, are left out); `load_mission` reads
  it back to an equal Mission;
- gains.json: the controller's settings as flown, after its preset and the overrides
  (gains, position loop, the controller's model of the vehicle);
- run.json: the provenance (experiment/provenance.py), the mission's source, and which
  ticks the logs keep (log_every_n_ticks, log_rate_hz: experiment/spec_log.py).

Written right after the flight, before the report: timeseries.csv (the time series) and
flight.json (the flight's meta: transport, wall time, real-time factor, the processes'
summaries, ...). The report (summary.json, the figures) is built from these files
alone, so a report that was interrupted is rebuilt from them to the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from fosmc_link.control.registry import controller_settings
from fosmc_link.experiment.provenance import provenance
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import Mission, MissionError, load_mission
from fosmc_link.protocol.csvfloats import CsvError

MISSION_FILE, GAINS_FILE, RUN_FILE = "mission.toml", "gains.json", "run.json"
TIMESERIES_FILE, FLIGHT_FILE = "timeseries.csv", "flight.json"


class RunFolderError(ValueError):
    """A folder whose report cannot be rebuilt: names the folder and the file."""


def jsonable(v: Any) -> Any:
    """json.dumps' default for the numpy values a flight's meta may hold."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)


def _without_none(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _without_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_without_none(x) for x in v]
    return v


def mission_toml(mission: Mission) -> str:
    """The resolved mission as TOML: `mission_from_dict(tomllib.loads(text))` == mission."""
    import tomli_w

    return ("# the resolved mission of this run, every default filled: "
            "`fosmc-link run mission.toml` flies it again\n"
            + tomli_w.dumps(_without_none(mission.to_dict())))


def resolved_gains(mission: Mission) -> dict[str, Any]:
    """The controller's settings as flown (gains.json)."""
    s = mission.settings or controller_settings(mission.controller.to_dict())
    return {"controller": s.name, "kind": s.kind, "preset": s.preset,
            "gains": dataclasses.asdict(s.gains),
            "position": None if s.position is None else dataclasses.asdict(s.position),
            "model": dataclasses.asdict(mission.believed())}


def write_start_files(mission: Mission, out_dir: Path) -> dict[str, Any]:
    """mission.toml, gains.json and run.json in `out_dir` (made if need be); returns
    run.json's content."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / MISSION_FILE).write_text(mission_toml(mission))
    (out_dir / GAINS_FILE).write_text(json.dumps(resolved_gains(mission), indent=2))
    every = mission.log.every_n(mission.duration_s, mission.control_hz)
    run = {"mission_source": mission.source, "provenance": provenance(),
           "log_every_n_ticks": every, "log_rate_hz": mission.control_hz / every}
    (out_dir / RUN_FILE).write_text(json.dumps(run, indent=2))
    return run


def save_flight(result: FlightResult, out_dir: Path) -> None:
    """timeseries.csv and flight.json: what the report needs of the flight."""
    result.write_csv(out_dir / TIMESERIES_FILE)
    (out_dir / FLIGHT_FILE).write_text(json.dumps(result.meta, indent=2, default=jsonable))


def _need(run_dir: Path, name: str) -> Path:
    path = run_dir / name
    if not path.is_file():
        raise RunFolderError(f"{run_dir}: no {name}; a run folder written by `fosmc-link "
                             "run` holds mission.toml, run.json, timeseries.csv and "
                             "flight.json")
    return path


def read_json(run_dir: Path, name: str) -> Any:
    path = _need(run_dir, name)
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise RunFolderError(f"{path}: not valid JSON: {exc}") from None


def run_info(run_dir: Path) -> dict[str, Any] | None:
    """run.json's content, or None for a folder without one."""
    return read_json(run_dir, RUN_FILE) if (run_dir / RUN_FILE).is_file() else None


def load_run(run_dir: Path) -> tuple[Mission, FlightResult]:
    """The mission (from mission.toml, under its original source) and the flight (from
    timeseries.csv and flight.json) of a run folder."""
    run = read_json(run_dir, RUN_FILE)
    try:
        mission = load_mission(_need(run_dir, MISSION_FILE))
        flight = FlightResult.read_csv(_need(run_dir, TIMESERIES_FILE),
                                       read_json(run_dir, FLIGHT_FILE))
    except (MissionError, CsvError) as exc:
        raise RunFolderError(str(exc)) from None
    return dataclasses.replace(mission, source=run.get("mission_source", mission.source)), \
        flight
