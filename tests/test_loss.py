"""Loss detection (fosmc_link.protocol.loss): each rule on synthetic series, the [loss]
table, and flights that lose their vehicle in each way, over MAVLink and in process."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from patience import patience_s

from fosmc_link.experiment.flight import fly_mission, merge_logs
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.spec import MissionError, load_mission, mission_from_dict
from fosmc_link.experiment.vehicle_loss import spin, vehicle_loss
from fosmc_link.protocol.loss import (
    LossMonitor,
    envelope_loss,
    loss_line,
    loss_record,
    monitor_from_config,
)

DT = 0.004
GROUND = {"ground_z_m": 0.0, "contact_below_cg_m": 0.05, "arm_m": 0.232}


def feed(monitor, rows):
    """Feed (t, position, velocity, euler, ref) rows; the first loss record, or None."""
    for row in rows:
        lost = monitor.update(*row)
        if lost is not None:
            return lost
    return None


def still(t, z=2.0, vz=0.0, roll=0.0, pitch=0.0, x=0.0, ref=(0.0, 0.0, 2.0)):
    return (t, (x, 0.0, z), (0.0, 0.0, vz), (roll, pitch, 0.0), ref)


def ticks(n, start_s=0.0):
    return [start_s + k * DT for k in range(n)]


# -- crash ---------------------------------------------------------------------------
def test_a_fast_touchdown_is_a_crash_and_a_landing_is_not():
    def fall(speed):  # from 1 m down to the resting height, at a constant speed
        rows, z, t = [], 1.0, 0.0
        while z > 0.0474:
            rows.append(still(t, z=z, vz=-speed, ref=(0.0, 0.0, z)))
            z -= speed * DT
            t += DT
        return rows + [still(t + k * DT, z=0.0474, ref=(0.0, 0.0, 0.0474)) for k in range(50)]

    lost = feed(LossMonitor(**GROUND), fall(3.0))
    assert lost["reason"] == "crash" and "descending at 3.00 m/s" in lost["detail"]
    # the first tick with the feet within the 5 cm margin: CG at or below 0.10 m
    first = next(r[0] for r in fall(3.0) if r[1][2] <= 0.1)
    assert lost["t_s"] == first
    assert feed(LossMonitor(**GROUND), fall(1.0)) is None  # a landing
    assert feed(LossMonitor(**GROUND, crash_descent_m_s=3.5), fall(3.0)) is None


def test_resting_on_the_ground_is_not_a_crash_and_no_ground_means_no_crash_rule():
    rest = [still(t, z=0.0474, ref=(0.0, 0.0, 0.0474)) for t in ticks(500)]
    assert feed(LossMonitor(**GROUND), rest) is None
    hard = [still(t, z=0.06, vz=-5.0, ref=(0.0, 0.0, 0.06)) for t in ticks(5)]
    assert feed(LossMonitor(**GROUND), hard)["reason"] == "crash"
    assert feed(LossMonitor(), hard) is None  # ground unknown


def test_tipped_over_or_upside_down_on_the_ground_is_a_crash_not_in_the_air():
    def lying(tilt_rad, z):
        return [still(t, z=z, roll=tilt_rad, ref=(0.0, 0.0, z)) for t in ticks(10)]

    # at 60 deg of roll the lowest foot is arm sin 60 + c cos 60 below the CG
    depth = 0.232 * math.sin(math.radians(60)) + 0.05 * math.cos(math.radians(60))
    lost = feed(LossMonitor(**GROUND), lying(math.radians(60), depth))
    assert lost["reason"] == "crash" and lost["t_s"] == 0.0
    assert lost["detail"] == "tipped over on the ground: tilt 60 deg, beyond 45 deg"
    assert feed(LossMonitor(**GROUND), lying(math.radians(60), depth + 0.06)) is None
    assert feed(LossMonitor(**GROUND), lying(math.radians(30), 0.232 * 0.5 + 0.05 * 0.87)) \
        is None  # 30 deg with a foot down: within the limit
    upside = feed(LossMonitor(**GROUND), lying(math.pi, -0.05))
    assert upside["reason"] == "crash" and upside["detail"].startswith("upside down")


# -- flip ----------------------------------------------------------------------------
def test_a_vehicle_that_stays_inverted_flips():
    rows = [still(t, roll=0.0 if t < 1.0 - 1e-9 else 2.0) for t in ticks(500)]
    lost = feed(LossMonitor(), rows)
    assert lost["reason"] == "flip"
    # the first inverted tick at 1.0 s counts the 4 ms since the last upright one
    assert lost["t_s"] == pytest.approx(1.196, abs=1e-9)
    assert lost["detail"] == "tilt 115 deg; beyond 90 deg for 0.2 s, limit 0.2 s"
    assert feed(LossMonitor(flip_s=0.5), rows)["t_s"] == pytest.approx(1.496, abs=1e-9)


def test_a_short_inversion_is_not_a_flip_but_a_tumble_through_upright_is():
    def pattern(inverted_s, upright_s, n):
        period = inverted_s + upright_s
        return [still(t, roll=2.0 if (t + 1e-9) % period < inverted_s else 0.0)
                for t in ticks(n)]

    once = [still(t, roll=2.0 if 1.0 <= t + 1e-9 < 1.15 else 0.0) for t in ticks(1000)]
    assert feed(LossMonitor(), once) is None  # a 0.15 s flip manoeuvre
    tumble = feed(LossMonitor(), pattern(0.1, 0.1, 1000))  # a half turn each 0.1 s
    # 0.096 s of the first half turn (the first tick has no time before it), 0.1 s of
    # the second: the third's first tick makes 0.2 s
    assert tumble["reason"] == "flip" and tumble["t_s"] == pytest.approx(0.4, abs=1e-9)
    # inverted 0.1 s every 0.5 s: upright long enough between to start again
    assert feed(LossMonitor(), pattern(0.1, 0.4, 2000)) is None


# -- flyaway -------------------------------------------------------------------------
def test_an_error_beyond_the_bound_for_the_time_is_a_flyaway():
    def away(error_m, from_s, for_s, n=1500):
        return [still(t, x=error_m if from_s <= t + 1e-9 < from_s + for_s else 0.0)
                for t in ticks(n)]

    lost = feed(LossMonitor(), away(2.5, 1.0, 10.0))
    assert lost["reason"] == "flyaway" and lost["t_s"] == pytest.approx(3.0, abs=1e-9)
    assert lost["detail"] == "position error 2.5 m, beyond 2 m for 2 s and not shrinking"
    assert feed(LossMonitor(), away(2.5, 1.0, 1.9)) is None  # back in time
    assert feed(LossMonitor(), away(1.9, 1.0, 10.0)) is None  # within the bound
    assert feed(LossMonitor(flyaway_error_m=3.0), away(2.5, 1.0, 10.0)) is None
    assert feed(LossMonitor(flyaway_s=1.0), away(2.5, 1.0, 10.0))["t_s"] == \
        pytest.approx(2.0, abs=1e-9)


def test_an_overshoot_on_its_way_back_is_not_a_flyaway():
    def error(x_of_t):
        return [still(t, x=x_of_t(t)) for t in ticks(2000)]

    def out_and_back(turn_s, hold_s=0.0):  # 3 m off at 1 s, away at 1 m/s, back at 1 m/s
        def x(t):
            if t < 1.0 - 1e-9:
                return 0.0
            peak = 3.0 + turn_s - 1.0
            return 3.0 + t - 1.0 if t < turn_s else peak if t < turn_s + hold_s else \
                peak - (t - turn_s - hold_s)
        return error(x)

    assert feed(LossMonitor(), out_and_back(2.5)) is None  # back before the 2 s are up
    held = feed(LossMonitor(), out_and_back(2.5, hold_s=1.0))  # it stops shrinking
    assert held["t_s"] == pytest.approx(3.0, abs=1e-9)
    late = feed(LossMonitor(), out_and_back(4.0))  # still going away when the 2 s are up
    assert late["t_s"] == pytest.approx(3.0, abs=1e-9)
    assert late["detail"] == "position error 5 m, beyond 2 m for 2 s and not shrinking"


def test_a_take_off_to_a_far_reference_is_not_a_flyaway_but_a_start_that_diverges_is():
    climb = [still(t, z=min(10.0, 0.05 + t)) for t in ticks(3000)]  # 1 m/s to 10 m
    climb = [(t, p, v, e, (0.0, 0.0, 10.0)) for t, p, v, e, _ in climb]
    assert feed(LossMonitor(), climb) is None
    diverge = [(t, (3.0 + t, 0.0, 2.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 2.0))
               for t in ticks(2000)]
    lost = feed(LossMonitor(), diverge)  # 3 m off at the start, then further: counts from 5 m
    assert lost["reason"] == "flyaway" and lost["t_s"] == pytest.approx(2.0 + 2.0, abs=0.01)
    assert lost["detail"].endswith("for 2 s and not shrinking")


def test_a_record_stays_and_reset_forgets_it():
    m = LossMonitor()
    inverted = [still(t, roll=3.0) for t in ticks(100)]
    first = feed(m, inverted)
    assert m.update(*still(1.0)) is first
    m.reset()
    assert m.update(*still(1.0)) is None


def test_bad_settings_name_their_key():
    with pytest.raises(ValueError, match="flyaway_s must be a finite number >= 0"):
        LossMonitor(flyaway_s=-1.0)
    with pytest.raises(ValueError, match="crash_tilt_deg must be in"):
        LossMonitor(crash_tilt_deg=120.0)
    with pytest.raises(ValueError, match="controller.json: loss key 'flyaway_m' is unknown"):
        monitor_from_config({"flyaway_m": 2.0}, "controller.json")
    assert monitor_from_config(None, "x") is None
    assert monitor_from_config(LossMonitor(**GROUND).settings(), "x").arm_m == 0.232


def test_the_record_and_its_line():
    rec = loss_record("flyaway", 13.404, "position error 7.01 m, beyond 2 m for 2 s")
    assert loss_line(rec) == ("vehicle lost: flyaway at t = 13.404 s (position error 7.01 m, "
                              "beyond 2 m for 2 s)")
    assert envelope_loss(8000, (0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 0)) is None
    env = envelope_loss(8000, (0, 0, 0), (0, 0, 0), (1, 0, 0, 0), (0, 150.0, 0))
    assert env == {"reason": "envelope", "t_s": 0.008,
                   "detail": "body rate q = 150 rad/s, beyond +-100 rad/s"}


# -- the controller process ----------------------------------------------------------
class ScriptedLink:
    """States that drift north at 1 m/s from a hover at 2 m; records what is sent."""

    def __init__(self, n):
        from fosmc_link.protocol.state import StateSample

        self.samples = [StateSample(k * 4000, (k * 0.004, 0.0, -2.0), (1.0, 0.0, 0.0),
                                    (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for k in range(n)]
        self.sent, self.terminated, self.finished = [], 0, False
        self.interrupted = False

    def wait_for_vehicle(self, timeout_s):
        pass

    def receive_state(self, timeout_s):
        return self.samples.pop(0) if self.samples else None

    def send_motors(self, time_usec, motor_cmd, armed):
        self.sent.append(time_usec)

    def terminate_flight(self):
        self.terminated += 1

    def close(self):
        pass


def test_the_controller_process_ends_the_flight_at_the_lost_tick(tmp_path):
    from fosmc_link.control.registry import build_controller, build_trajectory
    from fosmc_link.offboard import Offboard, load_config
    from fosmc_link.protocol.ids import EXIT_OK, EXIT_VEHICLE_LOST

    cfg = load_config(None, {})  # no "loss" key: flip and flyaway, no ground
    loss = monitor_from_config(cfg.get("loss", {}), "controller config")
    assert loss.ground_z_m is None

    def run(monitor, n=2000):
        link = ScriptedLink(n)
        with (tmp_path / "controller.csv").open("wb") as log:
            off = Offboard(build_controller(cfg["controller"], 250),
                           build_trajectory(cfg["trajectory"]), link, log, loss=monitor)
            return off.run(), off.stats, link

    code, stats, link = run(loss)
    # 2 m off at 2 s (the 500th state), 2 s later it is a flyaway: the tick of 4.0 s
    assert code == EXIT_VEHICLE_LOST and link.terminated == 1
    assert stats.vehicle_lost["reason"] == "flyaway"
    assert stats.vehicle_lost["t_s"] == pytest.approx(4.0, abs=0.005)
    assert stats.summary()["vehicle_lost"] == stats.vehicle_lost
    assert stats.exit_reason == loss_line(stats.vehicle_lost)
    rows = (tmp_path / "controller.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == stats.vehicle_lost["t_s"]  # that tick is logged
    assert len(rows) - 1 == len(link.sent) == stats.ticks
    code, stats, link = run(None)  # no monitor: flown to the end of the script
    assert code == EXIT_OK and stats.vehicle_lost is None and stats.ticks == 2000


# -- the report's side ---------------------------------------------------------------
def _series(t, yaw, position=None):
    n = len(t)
    zeros = np.zeros((n, 3))
    data = {"t_s": np.asarray(t), "euler_rad": np.column_stack([zeros[:, :2], yaw]),
            "position_m": zeros if position is None else position, "velocity_m_s": zeros,
            "ref_position_m": zeros}
    return FlightResult(data=data, meta={}, active_faults=[])


def test_a_spin_is_a_held_yaw_rate_from_the_unwrapped_yaw():
    t = np.arange(2000) * DT
    rate = np.where(t >= 2.0, 10.0, 0.0)  # 10 rad/s from 2 s on, wrapped into (-pi, pi]
    yaw = np.remainder(np.cumsum(rate) * DT + math.pi, 2 * math.pi) - math.pi
    s = spin(_series(t, yaw), 3.5, 1.0)
    assert s["from_s"] == pytest.approx(1.996, abs=1e-9)
    assert s["max_yaw_rate_rad_s"] == pytest.approx(10.0, rel=1e-6)
    assert spin(_series(t, yaw), 12.0, 1.0) is None  # never that fast
    brief = np.where((t >= 2.0) & (t < 2.5), 10.0, 0.0)
    assert spin(_series(t, np.cumsum(brief) * DT), 3.5, 1.0) is None  # a 0.5 s turn


def test_the_report_takes_the_earlier_of_the_logs_and_the_flights_record():
    m = mission_from_dict({"name": "m", "duration_s": 8.0, "trajectory": {"kind": "hover"},
                           "initial": {"position_ned_m": [0.0, 0.0, -2.0]}})
    t = np.arange(2000) * DT
    away = np.zeros((2000, 3))
    away[t >= 1.0, 0] = 3.0
    r = _series(t, np.zeros(2000), away)
    assert vehicle_loss(r, m)["reason"] == "flyaway" and vehicle_loss(r, m)["t_s"] == \
        pytest.approx(3.0, abs=1e-9)
    r.meta["vehicle_lost"] = loss_record("envelope", 2.5, "body rate")
    assert vehicle_loss(r, m)["reason"] == "envelope"
    off = m.with_changes({"loss.enabled": False})
    r.meta.clear()
    assert vehicle_loss(r, off) is None


# -- the [loss] table ----------------------------------------------------------------
BASE = {"name": "m", "duration_s": 5.0, "trajectory": {"kind": "hover"}}


@pytest.mark.parametrize("loss, message", [
    ({"flyaway_m": 2.0}, "key 'loss.flyaway_m' is unknown; \\[loss\\] takes"),
    ({"flyaway_error_m": -1.0}, "key 'loss.flyaway_error_m' must be >= 0"),
    ({"flip_s": 0.0}, "key 'loss.flip_s' must be > 0"),
    ({"crash_tilt_deg": 100.0}, "key 'loss.crash_tilt_deg' must be <= 90"),
    ({"enabled": "yes"}, "key 'loss.enabled' must be true or false"),
    ({"spin_s": "long"}, "key 'loss.spin_s' must be a finite number"),
])
def test_a_bad_loss_key_names_the_file_and_key(loss, message):
    with pytest.raises(MissionError, match=f"m.toml: {message}"):
        mission_from_dict({**BASE, "loss": loss}, "m.toml")


def test_the_loss_table_has_defaults_changes_by_path_and_reaches_the_controller():
    m = load_mission("paper-example-2")
    assert m.to_dict()["loss"] == {"enabled": True, "crash_descent_m_s": 1.5,
                                   "crash_tilt_deg": 45.0, "contact_margin_m": 0.05,
                                   "flip_s": 0.2, "flyaway_error_m": 2.0, "flyaway_s": 2.0,
                                   "spin_yaw_rate_rad_s": 3.5, "spin_s": 1.0}
    changed = m.with_changes({"loss.flyaway_error_m": 5.0})
    assert changed.loss.flyaway_error_m == 5.0 and m.loss.flyaway_error_m == 2.0
    cfg = changed.controller_config()["loss"]
    assert cfg["flyaway_error_m"] == 5.0 and cfg["ground_z_m"] == -100.0
    assert cfg["contact_below_cg_m"] == 0.05 and cfg["arm_m"] == 0.232
    assert "spin_s" not in cfg and "enabled" not in cfg
    assert m.with_changes({"loss.enabled": False}).controller_config()["loss"] is None


# -- flights -------------------------------------------------------------------------
HOVER = {"name": "hover", "duration_s": 6.0, "initial": {"position_ned_m": [0.0, 0.0, -2.0]},
         "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 2.0]}}
DEAD_MOTOR = {**HOVER, "faults": [{"target": "motor1", "kind": "loss_of_effectiveness",
                                   "start_s": 1.0, "rho": 0.0}]}
MOTORS_OFF = {**HOVER, "duration_s": 3.0, "faults": [
    {"target": f"motor{i}", "kind": "off", "start_s": 1.0} for i in range(1, 5)]}


def tumbling():
    """Example 2 on a vehicle with 1.5 times the inertia the controller believes."""
    return load_mission("paper-example-2").with_changes(
        {"vehicle.inertia_kg_m2": [0.00942, 0.00942, 0.00942], "duration_s": 5.0})


def _fly_both(mission, tmp_path):
    """The same flight over MAVLink and in process: the same rows, bit for bit, and the
    same record; the controller's summary holds it, and the logs give it again."""
    udp = fly_mission(mission, tmp_path / "udp", figures=False)
    local = fly_mission(mission, tmp_path / "local", transport="in-process", figures=False)
    for r in (udp, local):
        assert not r.passed and r.failures[0] == loss_line(r.summary["vehicle_lost"])
    assert (tmp_path / "udp" / "timeseries.csv").read_bytes() == \
        (tmp_path / "local" / "timeseries.csv").read_bytes()
    assert udp.summary["vehicle_lost"] == local.summary["vehicle_lost"]
    ctl = json.loads((tmp_path / "udp" / "controller_summary.json").read_text())
    assert ctl["vehicle_lost"] == udp.summary["vehicle_lost"]
    bridge = json.loads((tmp_path / "udp" / "bridge_summary.json").read_text())
    assert any("flight terminated by the controller" in e for e in bridge["events"])
    rebuilt = merge_logs(tmp_path / "udp" / "controller.csv", tmp_path / "udp" / "bridge.csv",
                         {})  # the logs alone, without the flight's own record
    assert vehicle_loss(rebuilt, mission) == udp.summary["vehicle_lost"]
    assert udp.flight.t_s[-1] == udp.summary["vehicle_lost"]["t_s"]  # ended on that tick
    return udp.summary["vehicle_lost"], udp.flight


def _tilt_deg(flight):
    roll, pitch = flight.euler_rad[:, 0], flight.euler_rad[:, 1]
    return np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0)))


@pytest.mark.slow
def test_a_dead_motor_in_hover_spins_and_flies_away(tmp_path):
    lost, flight = _fly_both(mission_from_dict(DEAD_MOTOR, "dead-motor.toml"), tmp_path)
    # the motor dies at 1 s; the error passes 2 m, and 2 s later it is a flyaway
    assert lost["reason"] == "flyaway" and 3.0 < lost["t_s"] < 5.0
    t, err = flight.t_s, flight.position_error_m
    window = t >= lost["t_s"] - 2.0  # beyond 2 m for the 2 s that ended on the loss's tick
    assert np.all(err[window] > 2.0)
    assert np.max(err[t < 1.0]) < 0.01  # held before the motor died


@pytest.mark.slow
@pytest.mark.parametrize("controller", [{"kind": "smc"}, {"kind": "pid"}, {"kind": "pd"}])
def test_every_controller_loses_the_vehicle_to_a_dead_motor(controller, tmp_path):
    m = mission_from_dict({**DEAD_MOTOR, "controller": controller}, "dead-motor.toml")
    r = fly_mission(m, tmp_path, transport="in-process", figures=False)
    assert r.summary["vehicle_lost"]["reason"] == "flyaway"
    assert 3.0 < r.summary["vehicle_lost"]["t_s"] < 5.5
    assert r.summary["spin"]["from_s"] > 1.0  # it spun first


@pytest.mark.slow
def test_a_tumble_is_a_flip(tmp_path):
    lost, flight = _fly_both(tumbling(), tmp_path)
    assert lost["reason"] == "flip"
    tilt = _tilt_deg(flight)
    over = flight.t_s[tilt > 90.0]
    assert tilt[-1] > 90.0 and len(over) > 0  # upside down on the loss's tick
    # 0.2 s upside down, counted in ticks of 4 ms, within the last half second
    recent = np.sum(tilt[flight.t_s > lost["t_s"] - 0.5] > 90.0) * 0.004
    assert 0.2 - 1e-9 <= recent + 0.004 and lost["t_s"] - over[0] >= 0.2 - 0.004


@pytest.mark.slow
def test_a_fall_is_a_crash(tmp_path):
    lost, flight = _fly_both(mission_from_dict(MOTORS_OFF, "motors-off.toml"), tmp_path)
    # the feet (5 cm below the CG at 2 m) come within the 5 cm contact margin after 1.9 m
    # of free fall from 1 s: sqrt(2 h / g) later
    fall_s = math.sqrt(2 * 1.9 / 9.81)
    assert lost["reason"] == "crash"
    assert lost["t_s"] == pytest.approx(1.0 + fall_s, abs=0.005)  # a tick's rounding
    assert lost["detail"].startswith(f"hit the ground descending at {9.81 * fall_s:.1f}")
    assert flight.position_m[-1, 2] < 0.1 and -flight.velocity_m_s[-1, 2] > 1.5


@pytest.mark.slow
def test_a_reference_the_vehicle_cannot_follow_is_a_flyaway(tmp_path):
    m = mission_from_dict({**HOVER, "initial": {"position_ned_m": [5.0, 0.0, -2.0]},
                           "trajectory": {"kind": "circle", "radius_m": 5.0, "period_s": 2.0,
                                          "center_m": [0.0, 0.0, 2.0]}}, "circle.toml")
    r = fly_mission(m, tmp_path, transport="in-process", figures=False)
    lost = r.summary["vehicle_lost"]
    assert lost["reason"] == "flyaway" and r.flight.t_s[-1] == lost["t_s"]
    err = r.flight.position_error_m
    beyond = r.flight.t_s[np.argmax(err > 2.0)]  # it never came back within 2 m since
    assert np.all(err[r.flight.t_s >= beyond] > 2.0)
    assert beyond + 2.0 - 1e-9 <= lost["t_s"] < beyond + 3.0


@pytest.mark.slow
def test_a_take_off_from_the_ground_that_overshoots_is_not_lost(tmp_path):
    """From rest on the ground to a hover 20 m up: FOSMC overshoots to 37.6 m and comes
    back. Neither the start on the ground nor the overshoot is a loss."""
    m = mission_from_dict({"name": "take-off", "duration_s": 8.0,
                           "trajectory": {"kind": "hover", "position_m": [0.0, 0.0, 20.0]}},
                          "take-off.toml")
    r = fly_mission(m, tmp_path, transport="in-process", figures=False)
    assert r.summary["vehicle_lost"] is None and len(r.flight.t_s) == 2000
    z = r.flight.position_m[:, 2]
    assert z[0] < 0.05 and z.max() > 30.0 and abs(z[-1] - 20.0) < 0.01


@pytest.mark.slow
def test_a_spin_with_the_position_held_is_not_a_loss(tmp_path):
    m = mission_from_dict({**HOVER, "controller": {"kind": "pid"},
                           "disturbance": {"kind": "constant",
                                           "moment_frd_n_m": [0.0, 0.0, 0.2],
                                           "start_s": 1.0}}, "spin.toml")
    r = fly_mission(m, tmp_path, transport="in-process", figures=False)
    assert r.passed and r.summary["vehicle_lost"] is None
    assert r.summary["max_position_error_m"] < 0.01
    assert r.summary["spin"]["max_yaw_rate_rad_s"] > 5.0 and r.summary["spin"]["from_s"] > 1.0
    assert len(r.flight.t_s) == 1500  # flown to the end


@pytest.mark.slow
def test_a_mission_without_expectations_that_loses_its_vehicle_exits_1(tmp_path):
    path = tmp_path / "fall.toml"
    path.write_text('name = "fall"\nduration_s = 3.0\n[initial]\n'
                    'position_ned_m = [0.0, 0.0, -2.0]\n[trajectory]\nkind = "hover"\n'
                    'position_m = [0.0, 0.0, 2.0]\n' + "".join(
                        f'[[faults]]\ntarget = "motor{i}"\nkind = "off"\nstart_s = 1.0\n'
                        for i in range(1, 5)))
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "run", str(path), "--out",
                           str(tmp_path / "run"), "--no-figures", "--quiet", "--in-process"],
                          capture_output=True, text=True, timeout=patience_s(120))
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout.strip().splitlines()[-1].startswith(
        "FAILED: vehicle lost: crash at t = 1.624 s (hit the ground descending at")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["vehicle_lost"]["reason"] == "crash" and summary["passed"] is False
