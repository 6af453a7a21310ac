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
    paths = write_figures(flight, tmp_path / "c", workers=2)
    assert [p.name for p in paths] == SINGLE
    assert "gave no answer (exit code -15)" in caplog.text  # stopped by SIGTERM, not waited for


def test_a_process_with_threads_draws_alone(monkeypatch) -> None:
    """Forking a process with other threads can copy a lock held: then no child."""
    import threading

    from fosmc_link.experiment import plots_common

    monkeypatch.setattr(plots_common.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert plots_common._default_workers() == 2
    monkeypatch.setattr(threading, "active_count", lambda: 3)
    assert plots_common._default_workers() == 1


# -- figures that show the fault ------------------------------------------------------
def _tuned_estimates() -> dict:
    from fosmc_link.control.fosmc.estimates import describe_estimates
    from fosmc_link.control.fosmc.law import TUNED
    from fosmc_link.control.model import QuadModel

    return describe_estimates(TUNED, QuadModel.default())


def with_start_transient(r: FlightResult, meta: dict) -> FlightResult:
    """`r` with a large start transient on U_2 and theta (gone by t = 1 s), d_hat_theta at
    TUNED's bound of 20 over [0, 0.3) s and `meta`."""
    t = r.data["t_s"]
    burst = np.exp(-10.0 * t)
    r.data["u_demand"][:, 1] += 0.5 * burst
    r.data["u_achieved"][:, 1] += 0.5 * burst
    r.data["euler_rad"][:, 1] += 0.6 * burst
    r.data["dist_hat"][:, 2] = np.where(t < 0.3, -20.0, 0.1 * np.sin(t))
    r.meta = meta
    return r


@pytest.fixture
def drawn(monkeypatch) -> dict:
    """The figures write_figures draws, by file name, kept (not cleared, not written: the
    files are the other tests') for inspection; draw with workers=1."""
    from fosmc_link.experiment import plots, plots_estimates

    figures: dict = {}

    def keep(fig, path):
        figures[Path(path).name] = fig
        return path

    monkeypatch.setattr(plots, "_save", keep)
    monkeypatch.setattr(plots_estimates, "_save", keep)
    return figures


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_the_estimates_each_preset_adapts() -> None:
    from fosmc_link.control.fosmc.estimates import describe_estimates
    from fosmc_link.control.fosmc.law import PRESETS
    from fosmc_link.control.model import QuadModel

    model = QuadModel.default()
    tuned = describe_estimates(PRESETS["tuned"], model)
    assert tuned["believed_mass_kg"] == model.mass_kg
    f, d = tuned["fault_hat"], tuned["dist_hat"]
    assert [e["name"] for e in f] == ["f_hat_1", "f_hat_2", "f_hat_3", "f_hat_4"]
    assert [e["enabled"] for e in f] == [True, False, False, False]
    assert [e["gain_name"] for e in f[1:]] == ["l_21", "l_31", "l_41"]
    assert {e["off_because"] for e in f[1:]} == {"gain 0"}
    assert [e["bound"] for e in f] == [5.0, 0.05, 0.05, 0.01]
    assert all(e["enabled"] for e in d)
    assert [e["bound"] for e in d] == [10.0, 20.0, 20.0, 10.0]
    assert [e["gain"] for e in d] == [1.0, 20.0, 20.0, 5.0]
    paper = describe_estimates(PRESETS["paper"], model)
    for e in paper["fault_hat"] + paper["dist_hat"]:
        assert (e["enabled"], e["off_because"], e["bound"]) == (False, "gain 0", None)
    bounded = describe_estimates(PRESETS["tuned"].with_overrides(
        {"psi.estimate_limit": [0.0, 10.0], "psi.l_fault": 1.0}), model)
    assert bounded["fault_hat"][3]["off_because"] == "bound 0"


def test_both_transports_describe_the_estimates_alike() -> None:
    """The MAVLink path builds the description from the mission's settings; the in-process
    runner asks the controller it flies. The same answer, and none for the PID and PD."""
    from fosmc_link.control.registry import build_controller
    from fosmc_link.experiment.flight import estimates_of
    from fosmc_link.experiment.spec import load_mission

    base = load_mission("paper-example-2")
    for controller in ({"kind": "fosmc", "preset": "tuned"}, {"kind": "fosmc", "preset": "paper"},
                       {"kind": "fosmc", "gains": {"phi.l_fault": 2.0}}, {"kind": "smc"},
                       {"kind": "fosmc", "model": {"mass_kg": 0.6}}):
        m = base.with_changes({"controller": controller})
        built = build_controller(m.settings, m.control_hz, model=m.believed())
        assert estimates_of(m) == built.estimate_description(), controller
    assert estimates_of(base.with_changes(
        {"controller": {"kind": "fosmc", "model": {"mass_kg": 0.6}}}))["believed_mass_kg"] == 0.6
    for kind in ("pid", "pd"):
        m = base.with_changes({"controller": {"kind": kind}})
        assert estimates_of(m) is None
        assert not hasattr(build_controller(m.settings, m.control_hz), "estimate_description")


def test_a_fault_scales_the_axes_from_its_onset(drawn: dict, tmp_path: Path) -> None:
    meta = {"fault_onsets_s": [4.0], "estimates": _tuned_estimates(), "true_mass_kg": 0.55}
    r = with_start_transient(synthetic(), meta)
    write_figures(r, tmp_path, workers=1)
    u2 = drawn["control_inputs.png"].axes[1]
    lo, hi = u2.get_ylim()
    assert hi < 0.1  # the transient's 0.5 N*m peak is off scale ...
    window = r.data["u_demand"][r.data["t_s"] >= 2.0, 1]  # ... from 2 s before the onset
    assert lo <= window.min() and hi >= window.max()
    assert any("start off scale" in s for s in _texts(u2))
    # the note and its box sit inside the frame, 2 pt clear of its edges at least
    fig = drawn["control_inputs.png"]
    fig.canvas.draw()  # places the note's box
    renderer = fig.canvas.get_renderer()
    frame = u2.get_window_extent(renderer)
    note = next(t for t in u2.texts if "start off scale" in t.get_text())
    box = note.get_bbox_patch().get_window_extent(renderer)
    clear_px = 2 * fig.dpi / 72  # 2 pt
    assert box.x0 - frame.x0 > clear_px and frame.x1 - box.x1 > clear_px
    assert box.y0 - frame.y0 > clear_px and frame.y1 - box.y1 > clear_px
    assert not _points_in(u2, box)  # and over none of the curves
    assert any(ln.get_xdata()[0] == 4.0 for ln in u2.get_lines())  # the onset, marked
    theta = drawn["attitude.png"].axes[1]
    assert theta.get_ylim()[1] < np.degrees(0.3)
    # without faults the same data keeps its whole range
    drawn.clear()
    r.meta = {**meta, "fault_onsets_s": []}
    write_figures(r, tmp_path / "none", workers=1)
    u2 = drawn["control_inputs.png"].axes[1]
    assert u2.get_ylim()[1] >= 0.5
    assert not any("off scale" in s for s in _texts(u2))


def test_estimates_that_are_off_or_at_their_bound_are_marked(drawn: dict,
                                                              tmp_path: Path) -> None:
    meta = {"fault_onsets_s": [4.0], "estimates": _tuned_estimates(), "true_mass_kg": 0.55}
    write_figures(with_start_transient(synthetic(), meta), tmp_path, workers=1)
    fig = drawn["estimates.png"]
    axes = np.array(fig.axes).reshape(4, 2)
    for i in (1, 2, 3):
        assert any(f"f_{i + 1}$: off (gain $l_{{{i + 1}1}}$ = 0)" in s
                   for s in _texts(axes[i, 0])), i
    assert not any(": off (" in s for s in _texts(axes[0, 0]))
    d_theta = axes[2, 1]
    assert len(d_theta.collections) == 1  # the shaded ticks at the bound
    marks = [ln for ln in d_theta.get_lines() if ln.get_marker() == "v"]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == 0.0
    assert [c for ax in axes.ravel() if ax is not d_theta for c in ax.collections] == []
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("projection bound" in s for s in legend)
    # no description: drawn as before, unmarked, and no thrust-channel figure
    drawn.clear()
    paths = write_figures(with_start_transient(synthetic(), {"fault_onsets_s": [4.0]}),
                          tmp_path / "plain", workers=1)
    assert "thrust_channel_estimate.png" not in {p.name for p in paths}
    axes = np.array(drawn["estimates.png"].axes)
    assert not any(": off (" in s for ax in axes for s in _texts(ax))
    assert not any(ax.collections for ax in axes)


def test_the_thrust_channel_figure_draws_the_observable_sum(drawn: dict,
                                                            tmp_path: Path) -> None:
    from fosmc_link.experiment.evaluate import fault_estimate_figures

    est = _tuned_estimates()
    meta = {"fault_onsets_s": [4.0], "estimates": est, "true_mass_kg": 0.6}
    r = synthetic(meta=meta)
    paths = write_figures(r, tmp_path, workers=1)
    assert [p.name for p in paths] == [*SINGLE, "thrust_channel_estimate.png"]
    ax0, ax1 = drawn["thrust_channel_estimate.png"].axes
    true_line, hat_line = ax0.get_lines()[:2]
    m_hat = est["believed_mass_kg"]
    np.testing.assert_array_equal(true_line.get_ydata(),
                                  r.fault_true[:, 0] / 0.6 + r.dist_true[:, 2])
    np.testing.assert_array_equal(hat_line.get_ydata(),
                                  r.fault_hat[:, 0] / m_hat + r.dist_hat[:, 0])
    # its error after the onset is the figure summary.json reports
    t, err = ax1.get_lines()[0].get_xdata(), ax1.get_lines()[0].get_ydata()
    rms = math.sqrt(np.mean(err[t >= 4.0] ** 2))
    want = fault_estimate_figures(r, 4.0, true_mass_kg=0.6, believed_mass_kg=m_hat)
    assert rms == pytest.approx(want["lumped_z_estimate_rms_error_m_s2"], rel=1e-12)
    assert rms > 0.1  # the synthetic d_hat_z is not d_z: an error the figure must show


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["fosmc", "pid"])
def test_a_flight_with_a_fault_draws_the_marks(kind: str, drawn: dict, tmp_path: Path) -> None:
    """paper-example-2 to 12 s in process: the tuned FOSMC's figures are scaled from the
    onset and mark f_hat_2..4 off and d_hat_theta at its bound at the start; the PID, which
    has no estimates, draws its figures unmarked."""
    from fosmc_link.experiment.flight import fly_mission
    from fosmc_link.experiment.spec import load_mission

    m = load_mission("paper-example-2").with_changes({"duration_s": 12.0,
                                                      "controller": {"kind": kind}})
    r = fly_mission(m, tmp_path, transport="in-process", figures=False)
    names = {p.name for p in write_figures(r.flight, tmp_path, workers=1)}
    est_axes = np.array(drawn["estimates.png"].axes).reshape(4, 2)
    u2 = drawn["control_inputs.png"].axes[1]
    if kind == "pid":
        assert "estimates" not in r.flight.meta and "thrust_channel_estimate.png" not in names
        assert not any(": off (" in s for ax in est_axes.ravel() for s in _texts(ax))
        return
    assert "thrust_channel_estimate.png" in names
    assert any("off (gain" in s for s in _texts(est_axes[1, 0]))
    assert est_axes[2, 1].collections  # d_hat_theta at -20 in the first second
    peak = np.abs(r.flight.u_demand[:, 1]).max()
    assert u2.get_ylim()[1] < 0.1 * peak
    assert any("start off scale" in s for s in _texts(u2))


def _points_in(ax, box) -> int:  # noqa: ANN001 - an Axes, a Bbox in display coordinates
    """How many of the axes' data points fall inside `box` once drawn."""
    inside = 0
    for ln in ax.get_lines():
        if ln.get_transform() is not ax.transData:
            continue
        xy = ax.transData.transform(np.column_stack([ln.get_xdata(), ln.get_ydata()]))
        inside += int(np.sum((xy[:, 0] >= box.x0) & (xy[:, 0] <= box.x1)
                             & (xy[:, 1] >= box.y0) & (xy[:, 1] <= box.y1)))
    return inside


@pytest.mark.parametrize("shape", ["rises at the end", "falls at the end", "fills the end"])
def test_the_off_scale_note_takes_a_corner_the_curves_leave_free(shape: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from fosmc_link.experiment.plots_common import _scale_from

    t = np.linspace(0.0, 40.0, 4001)
    y = {"rises at the end": t / 40.0, "falls at the end": 1.0 - t / 40.0,
         "fills the end": 0.5 + 0.5 * np.sin(2.0 * t)}[shape]
    y = np.where(t < 1.0, 50.0, y)  # a start transient that the window leaves off scale
    fig = Figure(figsize=(7.0, 2.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(t, y)
    ax.set_xlim(0.0, 40.0)
    assert _scale_from([ax], 8.0) == 1
    fig.canvas.draw()
    note = next(n for n in ax.texts if "start off scale" in n.get_text())
    box = note.get_bbox_patch().get_window_extent(fig.canvas.get_renderer())
    assert not _points_in(ax, box), shape
    frame = ax.get_window_extent(fig.canvas.get_renderer())
    at_top = frame.y1 - box.y1 < box.y0 - frame.y0
    assert at_top == (shape != "rises at the end"), shape
