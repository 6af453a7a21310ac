"""Which ticks the logs keep (the mission's [log], experiment/spec_log.py): the policy, its
checks, the same ticks in every log of both transports, and a thinned folder's report."""

import json
import math

import numpy as np
import pytest

from fosmc_link.control.registry import SpecError
from fosmc_link.experiment.flight import fly_mission, rebuild_report
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import (
    MissionError,
    load_mission,
    mission_from_dict,
    shipped_missions,
)
from fosmc_link.experiment.spec_log import ROW_BUDGET, LogSpec
from fosmc_link.experiment.vehicle_loss import loss_figures, vehicle_loss
from fosmc_link.offboard import load_config
from fosmc_link.protocol.loss import loss_record
from sitl.config import ConfigError, SimConfig

BASE = {"name": "m", "duration_s": 5.0, "trajectory": {"kind": "hover"}}


def test_every_tick_within_the_budget_one_in_k_past_it():
    spec = LogSpec()
    assert spec.every_n(40.0, 250) == 1  # 10,000 ticks
    assert spec.every_n(ROW_BUDGET / 250, 250) == 1  # exactly the budget
    assert spec.every_n(ROW_BUDGET / 250 + 0.004, 250) == 2  # one tick more
    assert spec.every_n(1800.0, 250) == math.ceil(450_000 / ROW_BUDGET) == 18
    assert math.ceil(450_000 / 18) <= ROW_BUDGET
    assert LogSpec(row_budget=1000).every_n(40.0, 250) == 10
    assert LogSpec(every_n_ticks=1).every_n(1800.0, 250) == 1  # full rate on request
    assert LogSpec(every_n_ticks=7).every_n(2.0, 250) == 7


def test_shipped_missions_log_every_tick():
    for name in shipped_missions():
        m = load_mission(name)
        assert m.log.every_n(m.duration_s, m.control_hz) == 1, name


def test_the_choice_reaches_both_processes_and_the_mission_file_round_trips():
    long = mission_from_dict({**BASE, "duration_s": 1800.0})
    assert long.sim_config(sim_port=0, gcs_port=0, gcs_target=None)["log_every_n_ticks"] == 18
    assert long.controller_config()["log_every_n_ticks"] == 18
    assert "every_n_ticks" not in long.to_dict()["log"]  # TOML has no null
    full = long.with_changes({"log.every_n_ticks": 1})
    assert full.controller_config()["log_every_n_ticks"] == 1
    assert mission_from_dict(full.to_dict()) == full
    sim = SimConfig.from_dict(long.sim_config(sim_port=0, gcs_port=0, gcs_target=None))
    assert sim.log_every_n_ticks == 18
    assert load_config(None, {})["log_every_n_ticks"] == 1


@pytest.mark.parametrize("log, message", [
    ({"every_n_ticks": 0}, "m.toml: key 'log.every_n_ticks' must be >= 1, got 0"),
    ({"every_n_ticks": 2.5}, "m.toml: key 'log.every_n_ticks' must be an integer"),
    ({"every_n_ticks": "5"}, "m.toml: key 'log.every_n_ticks' must be a finite number"),
    ({"row_budget": -3}, "m.toml: key 'log.row_budget' must be >= 1"),
    ({"every_n": 5}, r"m.toml: key 'log.every_n' is unknown; \[log\] takes"),
])
def test_a_bad_log_key_names_the_file_and_key(log, message):
    with pytest.raises(MissionError, match=message):
        mission_from_dict({**BASE, "log": log}, "m.toml")


def test_the_processes_refuse_a_bad_log_every_n_ticks(tmp_path):
    with pytest.raises(ConfigError, match="sim.json: key 'log_every_n_ticks' must be >= 1"):
        SimConfig.from_dict({"log_every_n_ticks": 0}, "sim.json")
    cfg = tmp_path / "controller.json"
    cfg.write_text(json.dumps({"log_every_n_ticks": True}))
    with pytest.raises(SpecError, match="key 'log_every_n_ticks' must be an integer >= 1"):
        load_config(cfg, {})


def _flip_rows(n=1000, dt=0.004):
    """A vehicle upside down from 1 s on: the monitor finds a flip in these rows."""
    t = np.arange(n) * dt
    zeros = np.zeros((n, 3))
    euler = zeros.copy()
    euler[t >= 1.0, 0] = math.pi
    data = {"t_s": t, "euler_rad": euler, "position_m": zeros + [0, 0, 2.0],
            "velocity_m_s": zeros, "ref_position_m": zeros + [0, 0, 2.0]}
    return FlightResult(data=data, meta={}, active_faults=[])


def test_thinned_rows_take_the_loss_record_from_the_online_monitor():
    m = mission_from_dict({**BASE, "initial": {"position_ned_m": [0.0, 0.0, -2.0]}})
    r = _flip_rows()
    assert vehicle_loss(r, m)["reason"] == "flip"  # full rate: the rows are checked
    assert loss_figures(r, m)["vehicle_lost_from"] == "logs and online"
    r.meta["log_every_n_ticks"] = 5  # thinned: the online record alone, here none
    assert vehicle_loss(r, m) is None
    online = loss_record("flyaway", 3.0, "2.1 m from the reference")
    r.meta["vehicle_lost"] = online
    figures = loss_figures(r, m)
    assert figures["vehicle_lost"] == online and figures["vehicle_lost_from"] == "online"


def test_a_thinned_in_process_folder_rebuilds_its_summary_byte_for_byte(tmp_path):
    m = load_mission("hover-motor-loss").with_changes(
        {"duration_s": 2.0, "log.every_n_ticks": 5})
    r = fly_mission(m, tmp_path / "run", transport="in-process", figures=False)
    t = r.flight.t_s
    assert len(t) == 100 and np.allclose(np.diff(t), 0.02)  # ticks 0, 5, 10, ...
    s = r.summary
    assert (s["log_every_n_ticks"], s["log_rate_hz"], s["vehicle_lost_from"]) == \
        (5, 50.0, "online")
    for name in ("run.json", "flight.json"):
        meta = json.loads((tmp_path / "run" / name).read_text())
        assert (meta["log_every_n_ticks"], meta["log_rate_hz"]) == (5, 50.0), name
    before = (tmp_path / "run" / "summary.json").read_bytes()
    rebuild_report(tmp_path / "run", figures=False)
    assert (tmp_path / "run" / "summary.json").read_bytes() == before


def _tlog_times(path):
    """The time_usec of each HIL_ACTUATOR_CONTROLS and ODOMETRY frame of a tlog."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), dialect="common")
    times = {"HIL_ACTUATOR_CONTROLS": [], "ODOMETRY": []}
    while (msg := log.recv_match(type=list(times))) is not None:
        times[msg.get_type()].append(msg.time_usec)
    return times


@pytest.mark.slow
def test_both_transports_keep_the_same_ticks_in_every_log(tmp_path):
    m = load_mission("hover-motor-loss").with_changes(
        {"duration_s": 2.0, "log.every_n_ticks": 5})
    fly_mission(m, tmp_path / "udp", figures=False)
    fly_mission(m, tmp_path / "local", transport="in-process", figures=False)
    udp, local = tmp_path / "udp", tmp_path / "local"
    assert (udp / "timeseries.csv").read_bytes() == (local / "timeseries.csv").read_bytes()
    for name in ("bridge.csv", "controller.csv", "timeseries.csv"):
        rows = (udp / name).read_bytes().splitlines()[1:]
        assert [round(float(r.split(b",")[0]) * 1e6) for r in rows] == \
            [k * 4000 for k in range(0, 500, 5)], name  # t_s of ticks 0, 5, 10, ... in us
    times = _tlog_times(udp / "flight.tlog")
    kept = [k * 4000 for k in range(0, 500, 5)]
    assert times["HIL_ACTUATOR_CONTROLS"] == kept
    assert times["ODOMETRY"] == kept
