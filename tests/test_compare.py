"""`fosmc-link compare` is a verdict: PASS, FAIL or LOST per controller, exit 1 unless all
pass; an expectation a controller cannot meet by construction is n/a, never a FAIL."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fosmc_link.cli import main
from fosmc_link.experiment.verdict import FAIL, LOST, PASS, verdict, verdict_line

#: a 4 s hover whose thrust loses 30 % at t = 1 s
HOVER_U1_LOSS = '''name = "u1-loss"
duration_s = 4.0
[initial]
position_ned_m = [0.0, 0.0, -2.0]
[trajectory]
kind = "hover"
position_m = [0.0, 0.0, 2.0]
[[faults]]
target = "U1"
kind = "loss_of_effectiveness"
start_s = 1.0
rho = 0.7
[expect]
metrics_from_s = 0.0
'''


def _compare(tmp_path: Path, expect: str, controllers: str, capsys,
             folder: str = "cmp") -> tuple[int, list, str]:
    path = tmp_path / "u1-loss.toml"
    path.write_text(HOVER_U1_LOSS + expect)
    out = tmp_path / folder  # a new folder each time: no run writes over another
    code = main(["compare", str(path), "--controllers", controllers, "--in-process",
                 "--no-figures", "--quiet", "--out", str(out)])
    rows = json.loads((out / "comparison.json").read_text())
    return code, rows, capsys.readouterr().out


def test_compare_exits_1_when_one_controller_fails_and_says_why(tmp_path, capsys):
    # eta*sign(s) chatters by construction (about 100 N/s on U1 here); FOSMC's boundary
    # layer does not (about 1 N/s)
    code, rows, out = _compare(tmp_path, "max_chattering_u1_n_s = 10.0\n", "fosmc:tuned,smc",
                               capsys)
    assert code == 1
    assert [(r["controller"], r["verdict"]) for r in rows] == [("fosmc:tuned", PASS),
                                                               ("smc", FAIL)]
    assert rows[1]["reasons"][0].startswith("chattering of U1 ")
    assert "> expected 10 N/s" in rows[1]["reasons"][0]
    lines = out.splitlines()
    assert any(line.startswith("fosmc:tuned  PASS") for line in lines)
    assert any(line.startswith("smc          FAIL: chattering of U1") for line in lines)
    assert "1 of 2 controllers failed: smc" in out
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "## Verdicts" in md and "- smc  FAIL: chattering of U1" in md


def test_compare_exits_0_only_when_every_controller_passes(tmp_path, capsys):
    code, rows, out = _compare(tmp_path, "max_position_error_m = 0.1\n", "fosmc:tuned,pid",
                               capsys)
    assert code == 0, out
    assert [r["verdict"] for r in rows] == [PASS, PASS] and all(not r["reasons"] for r in rows)
    assert "all 2 controllers passed" in out


def test_a_fault_estimate_expectation_is_na_for_a_controller_without_estimates(tmp_path,
                                                                               capsys):
    """The same expectation fails the FOSMC, whose f_hat_1 takes about 0.6 s to come within
    10 % of f_1 here, and is n/a for the PID and classic SMC, which have no f_hat_1 at
    all; a FOSMC whose gains switch f_hat_1 off (l_11 = 0) gets n/a as well: the
    controller's capability decides, not its name."""
    code, rows, out = _compare(
        tmp_path, "fault_estimate_rel_error = 0.1\nfault_estimate_within_s = 0.1\n",
        "fosmc:tuned,pid,smc,fosmc:paper", capsys)
    assert code == 1
    by_name = {r["controller"]: r for r in rows}
    assert by_name["fosmc:tuned"]["verdict"] == FAIL
    assert by_name["fosmc:tuned"]["reasons"][0].startswith("f_hat_1 not within 10%")
    assert by_name["fosmc:tuned"]["not_applicable"] == []
    for name in ("pid", "smc", "fosmc:paper"):
        summary = json.loads((tmp_path / "cmp" / name.replace(":", "-") /
                              "summary.json").read_text())
        assert summary["expect_not_applicable"] == ["fault_estimate_rel_error",
                                                    "fault_estimate_within_s"]
        assert not any("f_hat_1" in f for f in summary["failures"]), name
        assert by_name[name]["not_applicable"] == summary["expect_not_applicable"]
    assert "pid          PASS (n/a: fault_estimate_rel_error, fault_estimate_within_s)" in out
    # and a looser limit the FOSMC meets: all pass
    code, rows, _ = _compare(
        tmp_path, "fault_estimate_rel_error = 0.1\nfault_estimate_within_s = 2.0\n",
        "fosmc:tuned,pid", capsys, folder="cmp-looser")
    assert code == 0 and [r["verdict"] for r in rows] == [PASS, PASS]


@pytest.mark.parametrize("summary, word", [
    ({"failures": [], "vehicle_lost": None}, PASS),
    ({"failures": ["RMS position error 1 m > expected 0.1 m"], "vehicle_lost": None}, FAIL),
    ({"failures": ["vehicle lost: body rate"], "vehicle_lost": "body rate"}, LOST),
    ({"failures": ["vehicle lost: x"], "vehicle_lost": {"reason": "x", "t_s": 1.0}}, LOST),
])
def test_verdict_words(summary, word):
    got, reasons = verdict(summary)
    assert got == word and reasons == summary["failures"]
    assert verdict_line("c", summary).startswith(f"c  {word}")


@pytest.mark.slow
def test_the_fault_estimate_band_is_the_missions_own():
    """fault_estimate_rel_error is the band f_hat_1 must reach, not a fixed 10 %."""
    from fosmc_link.experiment.evaluate import evaluate
    from fosmc_link.experiment.flight import fly_in_process
    from fosmc_link.experiment.spec import prepare_mission

    base = prepare_mission("paper-example-2", duration_s=13.0)
    flight = fly_in_process(base)
    firsts = {}
    for band in (0.1, 0.5, 1e-6):
        m = base.with_changes({"expect.fault_estimate_rel_error": band,
                               "expect.fault_estimate_within_s": 2.5})
        metrics, failures = evaluate(flight, m)
        assert metrics["fault_estimate_band"] == band
        firsts[band] = metrics["fault_estimate_first_within_s"]
        broken = [f for f in failures if f.startswith("f_hat_1")]
        assert bool(broken) == (firsts[band] is None or firsts[band] > 2.5), (band, failures)
    assert firsts[0.5] is not None and firsts[0.1] is not None
    assert firsts[0.5] < firsts[0.1]  # a wider band is reached sooner
    assert firsts[1e-6] is None or firsts[1e-6] > firsts[0.1]


@pytest.mark.parametrize(("option", "rows"), [(["--log-every-n-ticks", "4"], 250),
                                              (["--full-rate-logs"], 1000)])
def test_compare_thins_its_logs_as_run_does(tmp_path, capsys, option, rows):
    path = tmp_path / "u1-loss.toml"
    path.write_text(HOVER_U1_LOSS + "[log]\nevery_n_ticks = 2\n")  # 4 s at 250 Hz: 1,000 ticks
    out = tmp_path / "cmp"
    main(["compare", str(path), "--controllers", "fosmc:tuned,pid", "--in-process",
          "--no-figures", "--quiet", "--out", str(out), *option])
    for name in ("fosmc-tuned", "pid"):
        lines = (out / name / "timeseries.csv").read_text().splitlines()
        assert len(lines) - 1 == rows, name
        run = json.loads((out / name / "run.json").read_text())
        assert run["log_every_n_ticks"] == 1000 // rows
