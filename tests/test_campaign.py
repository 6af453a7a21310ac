"""Campaign files: axes, the product, and every bad file refused before any flight."""

import dataclasses
import math
import os
from pathlib import Path

import pytest

from fosmc_link.experiment.campaign import run_campaign
from fosmc_link.experiment.campaign_flight import fly_plan, same_metrics
from fosmc_link.experiment.campaign_spec import CampaignError, load_campaign
from fosmc_link.experiment.campaign_table import read_rows

HEAD = """name = "t"
mission = "hover-motor-loss"
[set]
duration_s = 2.0
"faults[0].start_s" = 1.0
"expect.metrics_from_s" = 0.5
"""


def write(tmp_path: Path, axes: str, head: str = HEAD) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(head + "[axes]\n" + axes)
    return path


def test_a_grid_a_list_and_a_product_in_file_order(tmp_path):
    c = load_campaign(write(tmp_path, '"faults[0].rho" = { start = 1.0, stop = 0.0, num = 3 }\n'
                                      'controller = ["fosmc:tuned", "pid", { kind = "smc" }]\n'))
    assert len(c) == 9
    assert [p.values["faults[0].rho"] for p in c.plans] == [1.0] * 3 + [0.5] * 3 + [0.0] * 3
    assert [p.values["controller"] for p in c.plans[:3]] == ["fosmc:tuned", "pid",
                                                              '{"kind":"smc"}']
    assert [p.mission["faults"][0]["rho"] for p in c.plans[::3]] == [1.0, 0.5, 0.0]
    assert [p.mission["controller"]["kind"] for p in c.plans[:3]] == ["fosmc", "pid", "smc"]
    assert all(p.mission["duration_s"] == 2.0 for p in c.plans)
    assert len({p.flight_id for p in c.plans}) == 9
    assert [p.index for p in c.plans] == list(range(9))


def test_a_step_grid_reaches_its_stop(tmp_path):
    c = load_campaign(write(tmp_path, '"faults[0].rho" = { start = 1.0, stop = 0.0, '
                                      'step = -0.25 }\n'))
    assert [p.values["faults[0].rho"] for p in c.plans] == [1.0, 0.75, 0.5, 0.25, 0.0]


def test_seeded_samples_repeat_and_stay_in_their_bounds(tmp_path):
    axes = ('"vehicle.mass_kg" = { uniform = [0.5, 0.7], n = 4, seed = 3 }\n'
            '"faults[0].start_s" = { log_uniform = [0.5, 1.5], n = 2, seed = 1 }\n')
    head = HEAD.replace('"faults[0].start_s" = 1.0\n', "")
    a, b = load_campaign(write(tmp_path, axes, head)), load_campaign(write(tmp_path, axes, head))
    masses = [p.values["vehicle.mass_kg"] for p in a.plans[::2]]
    assert masses == [p.values["vehicle.mass_kg"] for p in b.plans[::2]]
    assert len(set(masses)) == 4 and all(0.5 <= m < 0.7 for m in masses)
    onsets = {p.values["faults[0].start_s"] for p in a.plans}
    assert len(onsets) == 2 and all(0.5 <= t < 1.5 for t in onsets)
    assert a.plans[0].mission["vehicle"]["mass_kg"] == masses[0]


def test_zipped_axes_advance_together(tmp_path):
    head = HEAD.replace("[set]", 'zip = [["faults[0].rho", "faults[0].target"]]\n[set]')
    c = load_campaign(write(tmp_path, '"faults[0].rho" = [0.9, 0.8]\n'
                                      'seed = [1, 2, 3]\n'
                                      '"faults[0].target" = ["motor2", "motor3"]\n', head))
    assert len(c) == 6
    pairs = [(p.values["faults[0].rho"], p.values["faults[0].target"]) for p in c.plans]
    assert pairs == [(0.9, "motor2")] * 3 + [(0.8, "motor3")] * 3
    assert [p.mission["seed"] for p in c.plans[:3]] == [1, 2, 3]


def test_vector_axes_and_a_base_mission_beside_the_campaign(tmp_path):
    (tmp_path / "base.toml").write_text(
        Path("missions/hover-motor-loss.toml").read_text().replace(
            'name = "hover-motor-loss"', 'name = "base"'))
    head = HEAD.replace('mission = "hover-motor-loss"', 'mission = "base.toml"') + \
        'disturbance = { kind = "wind", wind_ned_m_s = [0.0, 0.0, 0.0] }\n'
    c = load_campaign(write(tmp_path, '"disturbance.wind_ned_m_s" = [[1.0, 0.0, 0.0], '
                                      '[0.0, 2.0, 0.0]]\n', head))
    assert c.base.name == "base"
    assert [p.mission["disturbance"]["wind_ned_m_s"] for p in c.plans] == [[1.0, 0.0, 0.0],
                                                                             [0.0, 2.0, 0.0]]


@pytest.mark.parametrize("axes, head, words", [
    ('"vehicle.mass_kgg" = [0.5]\n', HEAD, ["vehicle.mass_kgg", "mass_kgg"]),
    ('"faults[1].rho" = [0.5]\n', HEAD, ["faults[1].rho", "no [1]"]),
    ('"faults[0].rho" = []\n', HEAD, ["axis 'faults[0].rho' is empty"]),
    ('"faults[0].rho" = 0.5\n', HEAD, ["axis 'faults[0].rho' must be a list"]),
    ('"faults[0].rho" = [0.5, "half"]\n', HEAD, ["faults[0].rho", "finite number"]),
    ('"faults[0].rho" = [0.5, 2.0]\n', HEAD, ["faults[0].rho", "[0, 1]"]),
    ('"faults[0].rho" = { start = 1.0, stop = 0.0, num = 0 }\n', HEAD, ["'num'"]),
    ('"faults[0].rho" = { start = 1.0, stop = 0.0, step = 0.5 }\n', HEAD, ["never goes"]),
    ('"faults[0].rho" = { start = 1.0, stop = 0.0 }\n', HEAD, ["one of num or step"]),
    ('"vehicle.mass_kg" = { uniform = [0.7, 0.5], n = 2, seed = 1 }\n', HEAD, ["low < high"]),
    ('"vehicle.mass_kg" = { log_uniform = [0.0, 0.5], n = 2, seed = 1 }\n', HEAD, ["low > 0"]),
    ('"vehicle.mass_kg" = { uniform = [0.5, 0.7], n = 2 }\n', HEAD, ["seed"]),
    ('controller = ["fosmc:nonesuch"]\n', HEAD, ["controller", "nonesuch"]),
    ('seed = [1, 2]\n"faults[0].rho" = [0.5]\n', HEAD.replace("[set]", 'zip = [["seed", '
     '"faults[0].rho"]]\n[set]'), ["equal lengths"]),
    ('seed = [1]\n', HEAD.replace("[set]", 'zip = [["sed"]]\n[set]'), ["'sed'"]),
    ('seed = [1]\n', HEAD.replace("[set]", 'seeds = 3\n[set]'), ["key 'seeds' is unknown"]),
    ('seed = [1]\n', HEAD.replace('"hover-motor-loss"', '"nonesuch"'), ["'mission'",
                                                                         "nonesuch"]),
    ('seed = [1]\n', HEAD.replace("[set]", 'transport = "carrier-pigeon"\n[set]'),
     ["'transport'"]),
    ('duration_s = [1.0]\n', HEAD, ["'duration_s' is both in [set] and in [axes]"]),
    ('', HEAD, ["'axes' is missing or empty"]),
])
def test_a_bad_campaign_names_the_file_and_the_key(tmp_path, axes, head, words):
    path = write(tmp_path, axes, head)
    with pytest.raises(CampaignError) as err:
        load_campaign(path)
    text = str(err.value)
    assert str(path) in text
    for word in words:
        assert word in text


def test_a_flight_that_raises_is_a_row_with_its_error(tmp_path):
    c = load_campaign(write(tmp_path, 'seed = [1]\n'))
    broken = dataclasses.replace(c.plans[0], mission={**c.plans[0].mission, "duration_s": -1})
    row = fly_plan(broken)
    assert row["index"] == 0 and row["seed"] == 1 and row["passed"] is False
    assert "MissionError" in row["error"] and "duration_s" in row["error"]
    assert row["worker"] == "local" and row["wall_time_s"] >= 0


def test_rows_compare_their_figures_not_their_timing():
    a = {"index": 0, "x": 1.0, "y": math.nan, "wall_time_s": 1.0, "worker": "a"}
    assert same_metrics(a, {**a, "wall_time_s": 2.0, "worker": "b"})
    assert not same_metrics(a, {**a, "x": 1.0 + 1e-15})
    assert not same_metrics(a, {**a, "z": 0.0})


@pytest.mark.slow
def test_a_serial_campaign_keeps_going_past_a_failing_flight_and_resumes(tmp_path):
    c = load_campaign(write(tmp_path, '"faults[0].rho" = [1.0, 0.5, 0.0]\n'))
    plans = list(c.plans)
    plans[1] = dataclasses.replace(plans[1], transport="carrier-pigeon")
    broken = dataclasses.replace(c, plans=tuple(plans))
    r = run_campaign(broken, tmp_path / "out", workers=0)
    assert (r.flights, r.flown, r.errors) == (3, 3, 1)
    rows = read_rows(r.table)
    assert [row["index"] for row in rows] == [0, 1, 2]
    assert [row["faults[0].rho"] for row in rows] == [1.0, 0.5, 0.0]
    assert "carrier-pigeon" in rows[1]["error"] and rows[1]["max_position_error_m"] is None
    assert rows[0]["error"] is None and rows[2]["error"] is None
    # the fault acts: no loss holds the hover, a dead motor does not
    assert rows[0]["max_position_error_m"] < 0.01 < rows[2]["max_position_error_m"]
    again = run_campaign(broken, tmp_path / "out", workers=0)
    assert (again.flights, again.flown) == (3, 0)


@pytest.mark.slow
def test_a_rerun_flies_an_error_row_again_only_when_asked(tmp_path, monkeypatch):
    from fosmc_link.experiment import flight

    c = load_campaign(write(tmp_path, '"faults[0].rho" = [1.0, 0.5]\n'))
    fly_mission, calls = flight.fly_mission, []

    def lost_once(mission, *args, **kwargs):  # the second flight's worker is lost, once
        calls.append(mission)
        if len(calls) == 2:
            raise OSError("worker lost")
        return fly_mission(mission, *args, **kwargs)

    monkeypatch.setattr(flight, "fly_mission", lost_once)
    first = run_campaign(c, tmp_path / "out", workers=0)
    assert (first.flown, first.errors) == (2, 1)
    assert "worker lost" in read_rows(first.table)[1]["error"]
    again = run_campaign(c, tmp_path / "out", workers=0)
    assert (again.flown, again.errors) == (0, 1)
    retried = run_campaign(c, tmp_path / "out", workers=0, retry_errors=True)
    assert (retried.flights, retried.flown, retried.errors) == (2, 1, 0)
    rows = read_rows(retried.table)
    clean = read_rows(run_campaign(c, tmp_path / "clean", workers=0).table)
    assert len(calls) == 5 and all(same_metrics(a, b) for a, b in zip(rows, clean, strict=True))


def test_the_journal_gives_back_each_row_exactly_and_names_a_bad_line(tmp_path):
    from fosmc_link.experiment.campaign_table import JOURNAL, Journal, finished_rows

    c = load_campaign(write(tmp_path, 'seed = [1, 2, 3]\n'))
    rows = [{"index": p.index, "flight_id": p.flight_id, "seed": p.values["seed"],
             "x": 0.1 + 0.2 * p.index, "tiny": 5e-324, "nan": math.nan, "inf": -math.inf,
             "lost": None, "passed": True, "failures": "a; b"} for p in c.plans]
    out = tmp_path / "out"
    out.mkdir()
    journal = Journal(out)
    for row in rows[:2]:
        journal.append(row)
    journal.close()
    back = finished_rows(out, c)
    assert sorted(back) == [0, 1]
    for row in rows[:2]:
        got = back[row["index"]]
        assert same_metrics(got, {k: v for k, v in row.items() if v is not None})
        assert got["x"] == row["x"] and math.isinf(got["inf"]) and got["inf"] < 0
    with (out / JOURNAL).open("a") as f:  # a kill in the middle of the third row's line
        f.write('{"index": 2, "fli')
    assert sorted(finished_rows(out, c)) == [0, 1]
    journal = Journal(out)  # a rerun: its lines start after the last whole one
    journal.append(rows[2])
    journal.close()
    assert sorted(finished_rows(out, c)) == [0, 1, 2]
    text = (out / JOURNAL).read_text()
    (out / JOURNAL).write_text(text.replace("\n", "\n{oops\n", 1))
    with pytest.raises(CampaignError, match=r"flown\.jsonl:2: not a journal line"):
        finished_rows(out, c)


def _fault_row(i: int, ctl: str, target: str, rho: float, error_m: float,
               lost: str | None = None) -> dict:
    return {"index": i, "flight_id": f"id{i}", "controller": ctl, "faults[0].target": target,
            "faults[0].rho": rho, "controller_kind": ctl, "controller_preset": "default",
            "passed": lost is None, "failures": "", "vehicle_lost_reason": lost, "error": None,
            "max_position_error_after_fault_m": error_m, "wall_time_s": 0.1, "worker": "w"}


def test_the_envelope_finds_the_smallest_rho_each_controller_survived(tmp_path):
    from fosmc_link.experiment.campaign_table import to_table, write_atomic
    from fosmc_link.experiment.plots_envelope import (
        EnvelopeError,
        envelope,
        smallest_rho_survived,
        write_envelope,
    )

    # a table as a campaign writes it; the figures are made up, the envelope's rule is not
    rows, i = [], 0
    for ctl, limit in (("pid", 0.5), ("pd", 0.8)):
        for target in ("motor1", "motor2"):
            for rho in (1.0, 0.8, 0.5, 0.2):
                lost = None if rho >= limit else "flyaway"
                rows.append(_fault_row(i, ctl, target, rho, 0.01 / max(rho, 0.1), lost))
                i += 1
    rows[3]["vehicle_lost_reason"], rows[3]["error"] = None, "RuntimeError: boom"
    table = tmp_path / "results.parquet"
    write_atomic(to_table(rows, ["controller", "faults[0].target", "faults[0].rho"]), table)
    cells = envelope(rows, "faults[0].rho", "faults[0].target", [])[()]
    assert smallest_rho_survived(cells["pid"], "motor1") == 0.5  # 0.2 raised: not survived
    assert smallest_rho_survived(cells["pd"], "motor2") == 0.8
    paths = write_envelope(table, tmp_path / "fig")
    assert [p.name for p in paths] == ["envelope-0.png", "survival-0.png", "envelope.md"]
    assert all(p.stat().st_size > 1000 for p in paths[:2])
    assert "| pid | 0.5 | 0.5 |" in paths[-1].read_text()
    assert "| pd | 0.8 | 0.8 |" in paths[-1].read_text()
    plain = tmp_path / "plain.parquet"
    write_atomic(to_table([{k: v for k, v in r.items() if k != "faults[0].rho"} for r in rows],
                          ["controller"]), plain)
    with pytest.raises(EnvelopeError, match="faults"):
        write_envelope(plain)


def test_the_command_with_plot_draws_the_envelope_beside_the_table(tmp_path, capsys):
    from fosmc_link.cli import main

    path = write(tmp_path, '"faults[0].rho" = [1.0, 0.0]\n"faults[0].target" = ["motor1"]\n')
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--workers", "0", "--out", str(out), "--quiet",
                 "--plot"]) == 0
    assert (out / "envelope-0.png").stat().st_size > 1000
    table = (out / "envelope.md").read_text()
    assert "motor1" in table and table in capsys.readouterr().out
    seeds = write(tmp_path, 'seed = [1]\n')  # no rho axis: no envelope to draw, said so
    assert main(["campaign", str(seeds), "--workers", "0", "--out", str(tmp_path / "s"),
                 "--quiet", "--plot"]) == 2
    assert "faults" in capsys.readouterr().err
    assert (tmp_path / "s" / "results.parquet").is_file()  # the flights are kept


def test_the_command_refuses_a_bad_campaign_with_its_file_and_key(tmp_path, capsys):
    from fosmc_link.cli import main

    path = write(tmp_path, '"vehicle.mass_kgg" = [0.5]\n')
    assert main(["campaign", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "mass_kgg" in err
    assert not (tmp_path / "out").exists()  # refused before any flight or folder


def test_a_local_cluster_flies_at_most_one_mavlink_flight_per_two_cores(tmp_path, monkeypatch):
    from fosmc_link.experiment import campaign as engine

    monkeypatch.setattr(engine.os, "cpu_count", lambda: 4)
    path = write(tmp_path, 'seed = [1, 2]\n')
    assert engine.local_workers(load_campaign(path), None) == 4
    assert engine.local_workers(load_campaign(path), 3) == 3
    mavlink = load_campaign(path, transport="mavlink")
    assert engine.local_workers(mavlink, None) == 2 and engine.local_workers(mavlink, 4) == 2
    assert {p.transport for p in mavlink.plans} == {"mavlink"}


def _affinities(client) -> tuple[list, list]:
    """Each worker's cores, as its event loop and as a task (a thread started later) see them."""

    def cores(_: int = 0) -> list[int]:
        return sorted(os.sched_getaffinity(0))

    loops = sorted(client.run(cores).values())
    tasks = sorted({tuple(client.submit(cores, i, pure=False).result()) for i in range(8)})
    return loops, [list(t) for t in tasks]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity here")
def test_a_local_cluster_of_in_process_flights_pins_each_worker_to_a_core_of_its_own(monkeypatch):
    from distributed import Client

    from fosmc_link.experiment.campaign import local_cluster, pin_workers

    cores = sorted(os.sched_getaffinity(0))
    n = min(2, len(cores))
    with local_cluster(n, pin_cores=True) as cluster, Client(cluster) as client:
        loops, tasks = _affinities(client)
        assert loops == [[c] for c in cores[:n]]  # one core each, none shared
        assert all(t in loops for t in tasks)  # the flights' thread, started later, too
    with local_cluster(1) as cluster, Client(cluster) as client:
        assert _affinities(client) == ([cores], [cores])  # not asked: every core
        # more workers than cores (as this process sees them): nothing is pinned
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set())
        assert pin_workers(client) == {}
        monkeypatch.undo()
        assert _affinities(client) == ([cores], [cores])


def test_only_a_campaign_of_in_process_flights_pins_its_workers(tmp_path, monkeypatch):
    from fosmc_link.experiment import campaign as engine

    asked = []
    monkeypatch.setattr(engine, "local_cluster", lambda n, pin_cores: asked.append(pin_cores))
    monkeypatch.setattr("distributed.Client", lambda cluster: None)
    path = write(tmp_path, 'seed = [1, 2]\n')
    engine._client(load_campaign(path), None, 1)
    engine._client(load_campaign(path, transport="mavlink"), None, 1)
    mixed = write(tmp_path, 'transport = ["in-process", "mavlink"]\n')
    engine._client(load_campaign(mixed), None, 1)
    assert asked == [True, False, False]


@pytest.mark.slow
def test_mavlink_flights_give_the_rows_in_process_flights_give(tmp_path):
    path = write(tmp_path, '"faults[0].rho" = [1.0, 0.3]\ntransport = ["in-process", '
                           '"mavlink"]\n')
    c = load_campaign(path)
    rows = read_rows(run_campaign(c, tmp_path / "out", workers=0).table)
    assert [r["transport"] for r in rows] == ["in-process", "mavlink"] * 2
    for a, b in zip(rows[::2], rows[1::2], strict=True):
        assert a["error"] is None and b["error"] is None
        assert a["flight_id"] != b["flight_id"]  # the transport is part of the flight
        blank = {"index": 0, "flight_id": "", "transport": ""}
        assert same_metrics({**a, **blank}, {**b, **blank})


def test_a_dask_task_flies_a_few_short_flights_and_every_worker_gets_several_tasks(tmp_path):
    from fosmc_link.experiment.campaign import batches

    short = load_campaign(write(tmp_path, '"faults[0].rho" = { start = 1.0, stop = 0.25, '
                                          'num = 16 }\n'))  # 2-s flights: 0.05 s each
    for workers, size in ((1, 4), (2, 2), (8, 1)):
        got = batches(list(short.plans), workers)
        assert [p.index for b in got for p in b] == list(range(16))  # each once, in order
        assert {len(b) for b in got} == {size}
    long = load_campaign(write(tmp_path, '"faults[0].rho" = [1.0, 0.5]\n',
                               HEAD.replace("duration_s = 2.0", "duration_s = 40.0")))
    assert [len(b) for b in batches(list(long.plans), 1)] == [1, 1]  # 1 s each: alone
    mixed = load_campaign(write(tmp_path, '"faults[0].rho" = [1.0, 0.5, 0.2]\ntransport = '
                                          '["in-process", "mavlink"]\n'))
    got = batches(list(mixed.plans), 1)
    assert [p.index for b in got for p in b] == list(range(6))
    assert all(len(b) == 1 for b in got if b[0].transport == "mavlink")


def test_a_transport_axis_flies_each_flight_over_its_own_link(tmp_path, monkeypatch):
    from fosmc_link.experiment import campaign as engine

    monkeypatch.setattr(engine.os, "cpu_count", lambda: 4)
    c = load_campaign(write(tmp_path, 'transport = ["in-process", "mavlink"]\n'))
    assert [p.transport for p in c.plans] == ["in-process", "mavlink"]
    assert [p.values for p in c.plans] == [{"transport": "in-process"},
                                           {"transport": "mavlink"}]
    assert c.plans[0].mission == c.plans[1].mission  # not a key of the mission
    assert engine.local_workers(c, None) == 2  # one MAVLink flight in it: two cores each
    with pytest.raises(CampaignError, match="axis 'transport' takes .*'udp'"):
        load_campaign(write(tmp_path, 'transport = ["udp"]\n'))
    with pytest.raises(CampaignError, match="'transport' is an axis"):
        load_campaign(write(tmp_path, 'transport = ["mavlink"]\n'), transport="in-process")


def test_a_shipped_campaign_loads_by_name_and_an_unknown_name_lists_them():
    from fosmc_link.experiment.campaign_spec import CampaignError, load_campaign

    envelope = load_campaign("fault-envelope")
    assert len(envelope) == 4 * 11 * 5 * 2  # motors x rho x controllers x references
    assert len(load_campaign("ft-envelope")) == 6 * 4 * 8  # controllers x motors x rho
    assert len(load_campaign("ft-wind")) == 6 * 3  # controllers x winds
    with pytest.raises(CampaignError, match=r"shipped campaigns: \['fault-envelope', "
                                            r"'ft-envelope', 'ft-helix-dead-motor', "
                                            r"'ft-mismatch', 'ft-wind'\]"):
        load_campaign("no-such-campaign")
