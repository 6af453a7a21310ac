"""Bad input on the command line and in missions: a one-line error and exit 2, never a
traceback, a hang, a flight that never ends, or a run written over another."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
from patience import patience_s

from fosmc_link.cli import main
from fosmc_link.experiment.out_dir import LOCK_FILE, OutDirError, claimed

HOVER = 'name = "hover"\nduration_s = 0.2\n[trajectory]\nkind = "hover"\n'


def _run(args: list[str], capsys) -> tuple[int, str]:
    code = main(args)
    return code, capsys.readouterr().err


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("content", [b"\x00\xff\xfe binary", 'name = "h\xe9"\n'.encode("latin-1")],
                         ids=["binary", "latin-1"])
def test_a_mission_that_is_not_utf8_text_is_one_line_naming_the_file(tmp_path, capsys, content):
    path = tmp_path / "m.toml"
    path.write_bytes(content)
    code, err = _run(["run", str(path), "--in-process", "--no-figures", "--quiet", "--out",
                      str(tmp_path / "out")], capsys)
    line = _one_line(err)
    assert code == 2 and str(path) in line and "not UTF-8" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_an_out_that_cannot_be_a_folder_is_one_line(tmp_path, capsys, where):
    mission = tmp_path / "m.toml"
    mission.write_text(HOVER)
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    out = blocker if where == "a file" else blocker / "run"
    code, err = _run(["run", str(mission), "--in-process", "--no-figures", "--quiet", "--out",
                      str(out)], capsys)
    line = _one_line(err)
    assert code == 2 and str(out) in line
    assert blocker.read_text() == "not a folder"


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0", "1e300", "soon"])
def test_a_peer_timeout_that_is_not_a_bounded_time_is_refused(value):
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "control", "--peer-timeout",
                           value, "--bridge", "127.0.0.1:9"], capture_output=True, text=True,
                          timeout=patience_s(60))
    assert proc.returncode == 2, proc.stderr
    assert "--peer-timeout" in proc.stderr and "Traceback" not in proc.stderr


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir()) if p.is_file()}


def test_a_run_never_writes_over_another_run(tmp_path, capsys):
    mission = tmp_path / "m.toml"
    mission.write_text(HOVER)
    out = tmp_path / "run"
    args = ["run", str(mission), "--in-process", "--no-figures", "--quiet", "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    before = _hashes(out)
    assert {"summary.json", "timeseries.csv", "mission.toml"} <= set(before)
    code, err = _run(args, capsys)
    line = _one_line(err)
    assert code == 2 and str(out) in line and "holds files already" in line
    assert _hashes(out) == before  # not a byte changed
    assert not (out / LOCK_FILE).exists()
    # the same for compare, whose folder holds one run per controller
    cmp_args = ["compare", str(mission), "--controllers", "pid", "--in-process",
                "--no-figures", "--quiet", "--out", str(tmp_path / "cmp")]
    assert main(cmp_args) == 0
    capsys.readouterr()
    code, err = _run(cmp_args, capsys)
    assert code == 2 and "holds files already" in _one_line(err)


def test_an_empty_out_is_the_current_folder_and_is_refused_when_it_holds_files(
        tmp_path, capsys, monkeypatch):
    mission = tmp_path / "m.toml"
    mission.write_text(HOVER)
    monkeypatch.chdir(tmp_path)
    code, err = _run(["run", str(mission), "--in-process", "--no-figures", "--quiet",
                      "--out", ""], capsys)
    assert code == 2 and "holds files already" in _one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


def test_a_folder_another_flight_is_writing_is_refused_and_a_dead_ones_lock_is_named(
        tmp_path):
    out = tmp_path / "run"
    with claimed(out):  # this process is the flight writing it
        with pytest.raises(OutDirError, match=rf"pid {os.getpid()}\) is writing it now"):
            with claimed(out):
                pass
        assert (out / LOCK_FILE).read_text().strip() == str(os.getpid())
    assert not (out / LOCK_FILE).exists()  # released when the flight ends
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    (out / LOCK_FILE).write_text(dead.stdout)  # what a kill -9 leaves
    with pytest.raises(OutDirError, match="was killed while writing it"):
        with claimed(out):
            pass


def test_two_runs_on_one_out_at_once_one_flies_and_one_is_refused(tmp_path):
    mission = tmp_path / "m.toml"
    mission.write_text(HOVER.replace("0.2", "2.0"))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "fosmc_link.cli", "run", str(mission), "--no-figures",
           "--quiet", "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [(p.wait(timeout=patience_s(300)), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    assert str(out) in refused and "Traceback" not in refused


@pytest.mark.parametrize("text, key", [
    ("duration_s = 1e300", "duration_s"),
    ("duration_s = 1.0\n[sim]\nphysics_hz = 1000000000\ncontrol_hz = 1000000000",
     "sim.physics_hz"),
    ("duration_s = 1.0\n[sim]\ncontrol_hz = 1000000000", "sim.control_hz"),
    ("duration_s = 1.0\n[sim]\npeer_timeout_s = 1e12", "sim.peer_timeout_s")])
def test_a_duration_or_rate_past_its_bound_is_refused_with_the_bound(tmp_path, capsys, text,
                                                                     key):
    path = tmp_path / "m.toml"
    path.write_text(f'name = "x"\n{text}\n[trajectory]\nkind = "hover"\n')
    code, err = _run(["run", str(path), "--in-process", "--no-figures", "--quiet", "--out",
                      str(tmp_path / "out")], capsys)
    line = _one_line(err)
    assert code == 2 and key in line and "must be <=" in line


def test_the_bridge_refuses_a_duration_past_its_bound():
    proc = subprocess.run([sys.executable, "-m", "sitl.bridge", "--duration", "1e300",
                           "--sim-port", "0", "--gcs-port", "0"], capture_output=True,
                          text=True, timeout=patience_s(60))
    assert proc.returncode == 2 and "duration_s" in proc.stderr and "<= 86400" in proc.stderr


@pytest.mark.parametrize(("args", "option"), [
    (["--duration", "nan"], "--duration"), (["--duration", "-1"], "--duration"),
    (["--duration", "1e300"], "--duration"), (["--duration", "soon"], "--duration"),
    (["--dt", "0.1"], "--dt"), (["--dt", "0"], "--dt"), (["--dt", "1e-5"], "--dt")])
def test_hover_check_refuses_a_time_it_cannot_fly(args, option):
    proc = subprocess.run([sys.executable, "-m", "fosmc_link.cli", "hover-check", *args],
                          capture_output=True, text=True, timeout=patience_s(60))
    assert proc.returncode == 2, proc.stderr
    assert option in proc.stderr and "Traceback" not in proc.stderr
    assert "hover check:" not in proc.stdout  # refused before any step
