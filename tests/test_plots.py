"""fosmc_link.experiment.plots: every figure is written as a real PNG, and degenerate results
(no rows, one row, NaNs) do not raise."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fosmc_link.experiment.plots import write_comparison, write_figures
from fosmc_link.experiment.result import FlightRecorder, FlightResult
from fosmc_link.protocol.logs import SERIES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

SINGLE = ["position.png", "attitude.png", "trajectory_3d.png", "control_inputs.png",
          "tracking_error.png", "motor_commands.png", "estimates.png",
          "sliding_variables.png"]
COMPARISON = ["compare_position.png", "compare_attitude.png", "compare_trajectory_3d.png",
              "compare_position_error.png", "compare_control_inputs.png"]


def synthetic(n: int = 2000, dt: float = 0.004, phase: float = 0.0, fault_at: float = 4.0,
              meta: dict | None = None) -> FlightResult:
    rec = FlightRecorder()
    for k in range(n):
        t = k * dt
        w = 2 * math.pi * 0.2 * t + phase
        ref = np.array([math.cos(w), math.sin(w), 0.5 * t])
        err = math.exp(-t) * np.array([1.0, 0.2, -0.1]) + 0.002 * math.sin(40 * t)
        f1 = -2.0 if t >= fault_at else 0.0
        cmd = 0.5 + 0.05 * np.sin(w + np.arange(4))
        rec.append(
            t_s=t, position_m=ref + err, velocity_m_s=np.zeros(3),
            euler_rad=[0.05 * math.sin(w), -0.05 * math.cos(w), 0.01 * t],
            ref_position_m=ref, ref_yaw_rad=0.0,
            attitude_ref_rad=[0.05 * math.sin(w + 0.1), -0.05 * math.cos(w + 0.1), 0.01 * t],
            u_demand=[9.8 + math.sin(w), 0.01 * math.sin(w), 0.01 * math.cos(w), 0.001],
            u_achieved=[9.8 + 0.95 * math.sin(w), 0.01 * math.sin(w), 0.01 * math.cos(w), 0.0],
            motor_cmd=cmd, motor_cmd_applied=cmd * (0.7 if t >= fault_at else 1.0),
            saturated=0.0, tilt_limited=0.0,
            s=[math.exp(-3 * t) * 2.0 + 1e-4 * math.sin(50 * t), 0.01 * math.sin(w), 0.0, 1e-17],
            fault_hat=[f1 * (1 - math.exp(-(t - fault_at))) if t >= fault_at else 0.0, 0, 0, 0],
            dist_hat=[0.4 * math.sin(w - 0.2), 0.1, 0.0, math.nan],
            fault_true=[f1, 1e-16 * (k % 3), 0.0, 0.0],
            dist_true=[0.0, 0.0, 0.5 * math.sin(w), 0.1, 0.0, 0.0],
            fault_clipped=0.0,
        )
        rec.active_faults.append("U1" if t >= fault_at else "")
    base = {"fault_onsets_s": [fault_at], "mission": "synthetic", "controller": "fosmc",
            "preset": "tuned"}
    return rec.finish(base if meta is None else meta)


def assert_pngs(paths: list[Path], out_dir: Path, names: list[str]) -> None:
    assert sorted(p.name for p in paths) == sorted(names)
    for name in names:
        f = out_dir / name
        assert f.is_file(), name
        assert f.read_bytes()[:8] == PNG_MAGIC, name
        assert f.stat().st_size > 10_000, name


@pytest.fixture(scope="module")
def flight() -> FlightResult:
    return synthetic()


def test_write_figures(flight: FlightResult, tmp_path: Path, caplog) -> None:
    paths = write_figures(flight, tmp_path / "single")
    assert_pngs(paths, tmp_path / "single", SINGLE)
    assert not [r for r in caplog.records if r.levelname == "ERROR"]


def test_write_comparison(flight: FlightResult, tmp_path: Path) -> None:
    other = synthetic(n=1500, phase=0.3, meta={"mission": "synthetic"})
    paths = write_comparison([flight, other], ["FOSMC", "SMC"], tmp_path)
    assert_pngs(paths, tmp_path, COMPARISON)
    one = write_comparison([flight, other], ["FOSMC", "SMC"], tmp_path / "one", workers=1)
    assert [p.name for p in one] == [p.name for p in paths]  # the same, in one process
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(one, paths, strict=True))


def test_nan_and_no_meta(tmp_path: Path, caplog) -> None:
    r = synthetic(n=600, meta={})
    r.data["position_m"][100:200] = np.nan
    r.data["fault_hat"][:] = np.nan
    assert_pngs(write_figures(r, tmp_path), tmp_path, SINGLE)
    assert not [r for r in caplog.records if r.levelname == "ERROR"]


def test_long_flight_is_decimated(tmp_path: Path) -> None:
    r = synthetic(n=500)
    n = 60_000  # stretch every series: longer than the decimation threshold
    for k, v in r.data.items():
        r.data[k] = np.resize(v, (n, *v.shape[1:]))
    r.data["t_s"] = np.arange(n) * 0.004
    assert_pngs(write_figures(r, tmp_path), tmp_path, SINGLE)


@pytest.mark.parametrize("rows", [0, 1])
def test_degenerate_results_do_not_raise(rows: int, tmp_path: Path) -> None:
    r = synthetic(n=rows) if rows else FlightRecorder().finish({})
    assert all(len(r.data[k]) == rows for k in SERIES)
    assert write_figures(r, tmp_path) == []
    assert write_comparison([r], ["empty"], tmp_path) == []
    assert write_comparison([], [], tmp_path) == []
    assert not list(tmp_path.glob("*.png"))


def test_two_processes_draw_the_same_files(flight: FlightResult, tmp_path: Path) -> None:
    """workers=2 (the default here) forks a child for every other figure: the same PNGs,
    byte for byte, as one process drawing them all."""
    one = write_figures(flight, tmp_path / "one", workers=1)
    two = write_figures(flight, tmp_path / "two", workers=2)
    assert [p.name for p in one] == [p.name for p in two] == SINGLE
    for a, b in zip(one, two, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_figure_broken_in_the_child_is_reported_and_the_rest_written(
        flight: FlightResult, tmp_path: Path, monkeypatch, caplog) -> None:
    import os
    import time

    from fosmc_link.experiment import plots, plots_common

    parent = os.getpid()

    def broken(*args):
        raise RuntimeError(f"broken in {'the parent' if os.getpid() == parent else 'a child'}")

    def dies(*args):
        if os.getpid() != parent:
            os._exit(3)  # a crash: no answer from the child at all
        return plots._fig_sliding(*args)

    figures = list(plots._SINGLE_FIGURES)
    figures[1] = broken  # odd places are the child's
    monkeypatch.setattr(plots, "_SINGLE_FIGURES", tuple(figures))
    paths = write_figures(flight, tmp_path / "a", workers=2)
    assert [p.name for p in paths] == [n for i, n in enumerate(SINGLE) if i != 1]
    assert "broken in a child" in caplog.text
    figures[1] = plots._fig_attitude
    figures[7] = dies
    dies.__name__ = "_fig_sliding"
    monkeypatch.setattr(plots, "_SINGLE_FIGURES", tuple(figures))
    paths = write_figures(flight, tmp_path / "b", workers=2)
    assert [p.name for p in paths] == SINGLE  # the child's figures drawn here instead
    assert "gave no answer (exit code 3)" in caplog.text

    def hangs(*args):
        if os.getpid() != parent:
            time.sleep(60)  # a child that never answers is stopped after CHILD_TIMEOUT_S
        return plots._fig_sliding(*args)

    figures[7] = hangs
    hangs.__name__ = "_fig_sliding"
    monkeypatch.setattr(plots, "_SINGLE_FIGURES", tuple(figures))
    monkeypatch.setattr(plots_common, "CHILD_TIMEOUT_S", 0.5)
    start = time.monotonic()
    paths = write_figures(flight, tmp_path / "c", workers=2)
    assert [p.name for p in paths] == SINGLE
    assert "gave no answer (exit code -15)" in caplog.text  # SIGTERM
    assert time.monotonic() - start < 30


def test_a_process_with_threads_draws_alone(monkeypatch) -> None:
    """Forking a process with other threads can copy a lock held: then no child."""
    import threading

    from fosmc_link.experiment import plots_common

    monkeypatch.setattr(plots_common.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert plots_common._default_workers() == 2
    monkeypatch.setattr(threading, "active_count", lambda: 3)
    assert plots_common._default_workers() == 1
