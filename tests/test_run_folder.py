"""A run folder a researcher can reproduce: the resolved mission, the gains flown, the
provenance, and a report that `fosmc-link report DIR` rebuilds from the folder alone."""

from __future__ import annotations

import importlib.machinery
import json
import re
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fosmc_link.cli import main
from fosmc_link.experiment import provenance
from fosmc_link.experiment.flight import fly_mission, rebuild_report
from fosmc_link.experiment.result import FlightResult
from fosmc_link.experiment.run_folder import RunFolderError, mission_toml
from fosmc_link.experiment.spec import (
    load_mission,
    mission_from_dict,
    prepare_mission,
    shipped_missions,
)
from fosmc_link.protocol.logs import SERIES

#: 2 s of hover; the thrust loses 30 % at 1 s, so the log has active faults
SHORT = dict(duration_s=2.0, faults=[{"target": "U1", "kind": "loss_of_effectiveness",
                                      "start_s": 1.0, "rho": 0.7}],
             expect={"metrics_from_s": 0.0, "max_position_error_m": 0.1})


def short_mission(**changes):
    return prepare_mission("hover-motor-loss", **{**SHORT, **changes})


@pytest.mark.parametrize("name", sorted(shipped_missions()))
def test_mission_toml_loads_back_to_an_equal_mission(name):
    m = load_mission(name)
    for variant in (m, m.with_controller({"kind": "pid"}),
                    m.with_changes({"controller": {"kind": "smc", "gains": {"phi.lam": 3.0}},
                                    "initial.on_ground": None})):
        text = mission_toml(variant)
        assert "null" not in text and "None" not in text  # TOML has no null
        assert mission_from_dict(tomllib.loads(text), "mission.toml") == variant


def test_a_run_folder_holds_the_resolved_mission_gains_and_provenance(tmp_path):
    m = short_mission(controller={"kind": "fosmc", "preset": "tuned",
                                  "gains": {"phi.lam": 3.0}, "position": {"kp": 1.5}})
    r = fly_mission(m, tmp_path / "run", transport="in-process", figures=False)
    assert load_mission(tmp_path / "run" / "mission.toml") == m
    gains = json.loads((tmp_path / "run" / "gains.json").read_text())
    assert (gains["controller"], gains["kind"], gains["preset"]) == ("fosmc:tuned", "fosmc",
                                                                     "tuned")
    # the override and the preset's own values, every gain spelled out
    assert gains["gains"]["phi"]["lam"] == 3.0 and gains["gains"]["theta"]["lam"] == 5.0
    assert gains["gains"]["z"]["l_fault"] == 40.0 and gains["position"]["kp"] == 1.5
    assert gains["model"]["mass_kg"] == m.believed().mass_kg
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    p = run["provenance"]
    assert r.summary["provenance"] == p
    assert p["version"] == provenance.package_version() and p["numpy"] == np.__version__
    assert p["python"] == ".".join(map(str, sys.version_info[:3]))
    assert p["jsbsim"][0].isdigit() and p["platform"]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", p["date_utc"])
    commit, dirty = provenance.git_state()
    assert (p["git_commit"], p["git_dirty"]) == (commit, dirty)
    assert p["compiled"] == list(provenance.compiled_modules())
    checkout = Path(provenance.__file__).resolve().parents[2]
    if (checkout / ".git").exists():  # run from a checkout (an editable install)
        assert re.fullmatch(r"[0-9a-f]{40}", p["git_commit"]) and isinstance(dirty, bool)


def test_a_flight_without_its_logs_has_the_same_summary_and_no_time_series(tmp_path):
    m = short_mission()
    with_logs = fly_mission(m, tmp_path / "logs", transport="in-process", figures=False)
    without = fly_mission(m, tmp_path / "none", transport="in-process", figures=False,
                          logs=False)
    assert (tmp_path / "logs" / "timeseries.csv").is_file()
    assert not (tmp_path / "none" / "timeseries.csv").exists()
    assert not (tmp_path / "none" / "flight.json").exists()
    assert (tmp_path / "none" / "summary.json").is_file()

    def steady(summary):  # what does not depend on when and how fast it flew
        return {k: v for k, v in summary.items() if k not in ("real_time_factor", "provenance")}
    assert steady(without.summary) == steady(with_logs.summary)
    assert without.summary["rms_position_error_m"] > 0
    with pytest.raises(RunFolderError, match="timeseries.csv"):
        rebuild_report(tmp_path / "none", figures=False)


def test_compiled_modules_names_the_extension_modules_of_both_packages(tmp_path):
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]  # e.g. .cpython-311-x86_64-linux-gnu.so
    for path in ("fosmc_link/experiment/runner.py", f"fosmc_link/experiment/runner{suffix}",
                 "fosmc_link/experiment/flight.py", "fosmc_link/__init__.py",
                 f"sitl/plant{suffix}", "sitl/plant.py", "sitl/bridge.py", f"other/x{suffix}"):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_bytes(b"")
    found = provenance.compiled_modules.__wrapped__(tmp_path / "fosmc_link")
    assert found == ("fosmc_link.experiment.runner", "sitl.plant")
    (tmp_path / "fosmc_link/experiment" / f"runner{suffix}").unlink()
    (tmp_path / "sitl" / f"plant{suffix}").unlink()
    assert provenance.compiled_modules.__wrapped__(tmp_path / "fosmc_link") == ()


def test_git_state_is_none_outside_a_checkout_or_without_git(tmp_path, monkeypatch):
    (tmp_path / "pkg").mkdir()
    assert provenance.git_state(tmp_path / "pkg") == (None, None)

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(provenance.subprocess, "run", no_git)
    assert provenance.git_state() == (None, None)
    provenance._this_process.cache_clear()  # read again, without git
    try:
        assert provenance.provenance()["git_commit"] is None  # and nothing fails
    finally:
        provenance._this_process.cache_clear()


def test_git_is_asked_once_per_process_not_once_per_flight(monkeypatch):
    calls = []
    real_run = provenance.subprocess.run

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real_run(*args, **kwargs)

    provenance._this_process.cache_clear()
    monkeypatch.setattr(provenance.subprocess, "run", counting)
    try:
        first = provenance.provenance()
        for _ in range(5):
            again = provenance.provenance()
            assert {k: v for k, v in again.items() if k != "date_utc"} == \
                {k: v for k, v in first.items() if k != "date_utc"}
        assert 1 <= len(calls) <= 3  # rev-parse twice and status, for the first flight only
    finally:
        provenance._this_process.cache_clear()


def _rebuilds_identically(run_dir: Path, capsys) -> dict:
    original = (run_dir / "summary.json").read_bytes()
    (run_dir / "summary.json").unlink()
    assert main(["report", str(run_dir), "--no-figures"]) == 0
    assert (run_dir / "summary.json").read_bytes() == original
    assert capsys.readouterr().out.splitlines()[-1] == "PASSED"
    return json.loads(original)


def test_report_rebuilds_an_in_process_summary_byte_for_byte(tmp_path, capsys):
    fly_mission(short_mission(), tmp_path / "run", transport="in-process", figures=False)
    summary = _rebuilds_identically(tmp_path / "run", capsys)
    assert summary["transport"] == "in-process" and summary["passed"]


@pytest.mark.slow
def test_report_rebuilds_a_mavlink_summary_byte_for_byte(tmp_path, capsys):
    fly_mission(short_mission(), tmp_path / "run", figures=False)
    summary = _rebuilds_identically(tmp_path / "run", capsys)
    assert summary["transport"] == "mavlink-udp" and "bridge" in summary


def test_report_of_a_folder_that_is_not_a_run_names_the_file(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert f"{tmp_path}: no run.json" in capsys.readouterr().err
    with pytest.raises(RunFolderError, match="no run.json"):
        rebuild_report(tmp_path)


def test_ctrl_c_while_writing_the_report_keeps_the_logs(tmp_path, monkeypatch, capsys):
    from fosmc_link.experiment import plots

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    path = tmp_path / "short.toml"
    path.write_text(mission_toml(short_mission()))
    out = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(plots, "write_figures", interrupted)
        code = main(["run", str(path), "--in-process", "--out", str(out), "--quiet"])
    assert code == 130
    err = capsys.readouterr().err
    assert (f"interrupted while writing the report; the flight's logs are in {out}; "
            f"rebuild with `fosmc-link report {out}`") in err
    for name in ("mission.toml", "gains.json", "run.json", "timeseries.csv", "flight.json"):
        assert (out / name).is_file(), name
    assert not list(out.glob("*.png"))
    (out / "summary.json").unlink(missing_ok=True)
    assert main(["report", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["passed"] is True
    assert (out / "position.png").is_file()


def test_timeseries_csv_reads_back_bit_for_bit(tmp_path):
    n = 5
    rng = np.random.default_rng(3)
    data = {k: rng.normal(size=(n, w)) if w > 1 else rng.normal(size=n)
            for k, w in SERIES.items()}
    data["t_s"][2] = np.nan
    faults = ["", "motor1:loss", 'U1,"odd"', "", "a;b"]
    FlightResult(data=data, meta={}, active_faults=faults).write_csv(tmp_path / "t.csv")
    back = FlightResult.read_csv(tmp_path / "t.csv", {"x": 1})
    assert back.active_faults == faults and back.meta == {"x": 1}
    for k in SERIES:
        np.testing.assert_array_equal(back.data[k], data[k])
        assert back.data[k].shape == data[k].shape


def test_to_pandas_has_the_columns_of_timeseries_csv(tmp_path):
    import pandas as pd

    r = fly_mission(short_mission(), tmp_path / "run", transport="in-process", figures=False)
    frame = r.to_pandas()
    assert list(frame.columns) == r.flight.csv_header()
    assert len(frame) == len(r.flight.t_s) == 500
    csv = pd.read_csv(tmp_path / "run" / "timeseries.csv", keep_default_na=False)
    assert list(csv.columns) == list(frame.columns)
    np.testing.assert_array_equal(frame["position_m[2]"].to_numpy(), r.flight.position_m[:, 2])
    np.testing.assert_array_equal(csv["u_demand[0]"].to_numpy(), frame["u_demand[0]"].to_numpy())
    assert frame["active_faults"].iloc[0] == "" and frame["active_faults"].iloc[-1] != ""
    assert list(csv["active_faults"]) == list(frame["active_faults"])


def test_to_pandas_without_pandas_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    flight = FlightResult(data={k: np.zeros((0, w)) if w > 1 else np.zeros(0)
                                for k, w in SERIES.items()}, meta={}, active_faults=[])
    with pytest.raises(ImportError, match=r"pip install 'fosmc-link\[pandas\]'"):
        flight.to_pandas()
