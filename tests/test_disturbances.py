"""External disturbances (sitl.disturbances): values, frame signs, and the plant's response."""

import math

import numpy as np
import pytest

from sitl.aircraft import load_params
from sitl.disturbances import (
    ConstantDisturbance,
    Disturbance,
    Gust,
    NoDisturbance,
    PaperSinusoid,
    make_disturbance,
)
from sitl.plant import InitialState, JsbsimQuad

P = load_params()
MASS = P.mass_kg
#: Table 1 alone: no rotor drag to damp the motion a disturbance starts
PAPER = P.with_overrides({"variant": "paper"})
IX, IY, IZ = P.inertia_kg_m2


def test_no_disturbance_is_zero():
    s = NoDisturbance().evaluate(12.3)
    assert isinstance(NoDisturbance(), Disturbance)
    for a in (s.force_ned_n, s.moment_frd_n_m, s.paper_accel):
        assert not np.any(a)


@pytest.mark.parametrize("t", [0.0, 5.0, 10.0, 17.3, 40.0])
def test_paper_sinusoid_values_and_frames(t):
    dist = PaperSinusoid(P)  # Example 2: 0.5 sin(0.05 pi t) on all six channels
    d = 0.5 * math.sin(0.05 * math.pi * t)
    s = dist.evaluate(t)
    np.testing.assert_allclose(s.paper_accel, np.full(6, d), atol=1e-15)
    np.testing.assert_allclose(s.force_ned_n, MASS * np.array([d, -d, -d]), atol=1e-15)
    np.testing.assert_allclose(s.moment_frd_n_m, np.array([IX * d, -IY * d, -IZ * d]),
                               atol=1e-15)


def test_paper_sinusoid_peak_and_sign_mapping():
    dist = PaperSinusoid(P, channels=("y", "theta"))
    s = dist.evaluate(10.0)  # quarter period of 0.05 pi rad/s: the +0.5 peak
    np.testing.assert_allclose(s.paper_accel, [0, 0.5, 0, 0, 0.5, 0], atol=1e-12)
    # d_y > 0 pushes west, i.e. a negative east force; d_theta > 0 is nose down: FRD M < 0
    assert s.force_ned_n[1] == pytest.approx(-0.5 * MASS, rel=1e-12)
    assert s.force_ned_n[0] == 0.0 and s.force_ned_n[2] == 0.0
    assert s.moment_frd_n_m[1] == pytest.approx(-0.5 * IY, rel=1e-12)
    late = PaperSinusoid(P, amplitude=2.0, omega_rad_s=1.0, channels="z", start_s=3.0,
                         phase_rad=math.pi / 2)
    assert not np.any(late.evaluate(2.99).paper_accel)
    assert late.evaluate(3.0).paper_accel[2] == pytest.approx(2.0)
    assert late.evaluate(3.0).force_ned_n[2] == pytest.approx(-2.0 * MASS)


def test_constant_disturbance_window_and_paper_accel():
    dist = ConstantDisturbance(P, force_ned_n=(1.0, 2.0, -3.0), moment_frd_n_m=(0.01, 0.02, 0.03),
                               start_s=1.0, end_s=2.0)
    assert not np.any(dist.evaluate(0.5).force_ned_n)
    assert not np.any(dist.evaluate(2.0).force_ned_n)
    s = dist.evaluate(1.5)
    np.testing.assert_array_equal(s.force_ned_n, [1.0, 2.0, -3.0])
    np.testing.assert_allclose(
        s.paper_accel, [1 / MASS, -2 / MASS, 3 / MASS, 0.01 / IX, -0.02 / IY, -0.03 / IZ],
        rtol=1e-12)


def test_gust_is_one_minus_cosine():
    g = Gust(P, direction_ned=(0.0, 3.0, 4.0), peak_force_n=2.0, start_s=1.0, duration_s=0.5)
    assert g.force_n(0.99) == 0.0 and g.force_n(1.5) == 0.0
    assert g.force_n(1.25) == pytest.approx(2.0)  # peak at mid-duration
    assert g.force_n(1.125) == pytest.approx(1.0)  # half the peak a quarter in
    s = g.evaluate(1.25)
    np.testing.assert_allclose(s.force_ned_n, [0.0, 1.2, 1.6], rtol=1e-12)
    np.testing.assert_allclose(s.paper_accel[:3], [0.0, -1.2 / MASS, -1.6 / MASS], rtol=1e-12)
    assert not np.any(s.moment_frd_n_m)


def test_make_disturbance_builds_each_kind():
    assert isinstance(make_disturbance("none", P), NoDisturbance)
    s = make_disturbance("sinusoid", P, amplitude=1.0, channels=["x"]).evaluate(10.0)
    assert s.paper_accel[0] == pytest.approx(1.0)
    assert make_disturbance("constant", P, force_ned_n=(0, 0, 1)).evaluate(0).force_ned_n[2] == 1
    assert make_disturbance("gust", P, duration_s=2.0).evaluate(1.0).force_ned_n[0] == 1.0


@pytest.mark.parametrize("build, message", [
    (lambda: make_disturbance("tornado", P), r"unknown disturbance kind 'tornado'.*sinusoid"),
    (lambda: make_disturbance("sinusoid", P, amp=1.0),
     r"unknown parameter\(s\) \['amp'\].*amplitude"),
    (lambda: make_disturbance("none", P, start_s=1.0), "unknown parameter"),
    (lambda: PaperSinusoid(P, channels=("x", "w")), "unknown disturbance channel 'w'"),
    (lambda: PaperSinusoid(P, channels=()), "at least one"),
    (lambda: PaperSinusoid(P, channels=("x", "x")), "must not repeat"),
    (lambda: PaperSinusoid(P, amplitude=math.nan), "amplitude must be a finite"),
    (lambda: PaperSinusoid(P, omega_rad_s=-1.0), "omega_rad_s must be >= 0"),
    (lambda: PaperSinusoid(P, start_s=-1.0), "start_s must be >= 0"),
    (lambda: ConstantDisturbance(P, force_ned_n=(1.0, 2.0)), "force_ned_n must be 3 finite"),
    (lambda: ConstantDisturbance(P, moment_frd_n_m=(0, math.inf, 0)), "moment_frd_n_m must be"),
    (lambda: ConstantDisturbance(P, start_s=2.0, end_s=1.0), "end_s must be later"),
    (lambda: Gust(P, duration_s=0.0), "duration_s must be > 0"),
    (lambda: Gust(P, direction_ned=(0, 0, 0)), "non-zero"),
    (lambda: Gust(P, peak_force_n=-1.0), "peak_force_n must be >= 0"),
    (lambda: PaperSinusoid(None), "params must be AircraftParams"),
])
def test_invalid_disturbances_are_refused(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_constant_disturbance_on_the_plant_gives_d_z():
    """Held at hover thrust, a vertical force makes the plant accelerate by d_z (z up)."""
    dist = ConstantDisturbance(P, force_ned_n=(0.0, 0.0, -0.4), moment_frd_n_m=(0, 0, 0))
    d_z = dist.evaluate(0.0).paper_accel[2]
    assert d_z == pytest.approx(0.4 / MASS, rel=1e-12)
    # and the sinusoid's force is m*d in the same mapping
    s = PaperSinusoid(P, channels=("z",)).evaluate(10.0)
    assert s.force_ned_n[2] == pytest.approx(-MASS * s.paper_accel[2], rel=1e-12)
    with JsbsimQuad(PAPER, initial=InitialState(position_ned_m=(0, 0, -10))) as plant:
        t, vz = [], []
        for _ in range(200):
            sample = dist.evaluate(plant.t_s)
            plant.set_disturbance(sample.force_ned_n, sample.moment_frd_n_m)
            plant.step()
            st = plant.state()
            t.append(st.t_s)
            vz.append(-st.velocity_ned_m_s[2])  # up
    slope = np.polyfit(t[5:], vz[5:], 1)[0]
    assert slope == pytest.approx(d_z, rel=0.01)


def test_roll_moment_on_the_plant_matches_d_phi():
    dist = ConstantDisturbance(P, moment_frd_n_m=(2e-3, 0.0, 0.0))
    d_phi = dist.evaluate(0.0).paper_accel[3]
    with JsbsimQuad(PAPER, initial=InitialState(position_ned_m=(0, 0, -10))) as plant:
        sample = dist.evaluate(0.0)
        plant.set_disturbance(sample.force_ned_n, sample.moment_frd_n_m)
        rates = []
        for _ in range(100):
            plant.step()
            rates.append(plant.state().body_rate_frd_rad_s[0])  # paper roll = FRD roll
    slope = (rates[-1] - rates[5]) / (94 * 0.001)
    assert slope == pytest.approx(d_phi, rel=0.01)



def _fly_ticks(prepare, disturbance=True, params=P, faults=()) -> np.ndarray:  # noqa: ANN001
    """60 ticks of 4 physics steps on a fixed command; the final state as one vector."""
    from sitl.vehicle import SimulatedVehicle

    v = SimulatedVehicle(params, faults=faults,
                         disturbance=PaperSinusoid(params, amplitude=2.0, omega_rad_s=3.0)
                         if disturbance else None,
                         initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)),
                         terrain_below_home_m=100.0)
    try:
        for k in range(60):
            prepare(v, k)
            v.run_tick([0.5, 0.52, 0.5, 0.48], 4)
        s = v.state()
        return np.concatenate([s.position_ned_m, s.velocity_ned_m_s, s.quaternion_wxyz,
                               s.body_rate_frd_rad_s])
    finally:
        v.close()


def test_prepared_tick_flies_the_same_numbers():
    """The bridge evaluates the next tick's disturbance ahead (SimulatedVehicle.prepare_tick):
    the flight is bit-identical to evaluating it inside run_tick, and values prepared for
    another tick are not used."""
    inline = _fly_ticks(lambda v, k: None)
    np.testing.assert_array_equal(_fly_ticks(lambda v, k: v.prepare_tick(4)), inline)
    # prepared for three steps, run for four: ignored, so still the same flight
    np.testing.assert_array_equal(_fly_ticks(lambda v, k: v.prepare_tick(3)), inline)

    def stale(v, k):  # noqa: ANN001, ANN202 -- prepared one tick behind, with wrong values
        v.prepare_tick(4)
        v._prepared = (v._prepared[0] - 4, [(9.0,) * 6] * 4)

    np.testing.assert_array_equal(_fly_ticks(stale), inline)
    # the disturbance does act, so the comparisons above can fail
    assert not np.array_equal(inline, _fly_ticks(lambda v, k: None, disturbance=False))


@pytest.mark.parametrize("case", ["motor lag", "static fault", "fault starting mid-tick",
                                  "drifting fault"])
def test_prepared_tick_with_lag_and_faults(case: str) -> None:
    """The prepared tick runs the plant in one call (JsbsimQuad.run_disturbed) when the
    faults cannot change within it, and step by step otherwise: both give the numbers of
    the unprepared tick, with a motor lag and with faults that start inside a tick or
    drift."""
    from sitl.faults import Fault

    params, faults = P, ()
    if case == "motor lag":
        params = P.with_overrides({"motor_time_constant_s": 0.02})
    elif case == "static fault":
        faults = (Fault("motor2", "loss_of_effectiveness", 0.0, rho=0.6),)
    elif case == "fault starting mid-tick":
        faults = (Fault("U1", "loss_of_effectiveness", 0.1014, rho=0.7),)
    else:
        faults = (Fault("motor3", "drift", 0.05, rate=0.5),)
    inline = _fly_ticks(lambda v, k: None, params=params, faults=faults)
    ahead = _fly_ticks(lambda v, k: v.prepare_tick(4), params=params, faults=faults)
    np.testing.assert_array_equal(ahead, inline)
    assert not np.array_equal(inline, _fly_ticks(lambda v, k: None))  # the case matters


@pytest.mark.parametrize("case", ["no fault", "loss of U1", "clipping bias", "gust"])
def test_a_ticks_record_holds_its_values(case: str) -> None:
    """The bridge logs SimulatedVehicle.tick_values (floats); the in-process runner gets
    the same numbers as a record from `advance` (read-only arrays). Both name the active
    faults, flag clipping, and carry the disturbance's paper_accel at the tick's start."""
    from sitl.disturbances import Gust
    from sitl.faults import Fault
    from sitl.vehicle import SimulatedVehicle

    faults = {"loss of U1": (Fault("U1", "loss_of_effectiveness", 0.02, rho=0.7),),
              "clipping bias": (Fault("motor1", "bias", 0.0, bias=0.8),)}.get(case, ())
    dist = Gust(P, peak_force_n=2.0, start_s=0.01, duration_s=0.05) if case == "gust" \
        else PaperSinusoid(P, amplitude=2.0, omega_rad_s=3.0)
    v = SimulatedVehicle(P, faults=faults, disturbance=dist,
                         initial=InitialState(position_ned_m=(0.0, 0.0, -2.0)),
                         terrain_below_home_m=100.0)
    seen_active = seen_clipped = False
    try:
        for _ in range(25):
            t0 = v.t_s
            rec = v.advance(np.array([0.5, 0.52, 0.5, 0.48]), 4)
            cmd, fault_u, paper, clipped, labels = v.tick_values()
            assert rec.t_s == t0 and rec.motor_cmd_in.tolist() == [0.5, 0.52, 0.5, 0.48]
            assert rec.fault.motor_cmd.tolist() == list(cmd)
            assert rec.fault.fault_u.tolist() == list(fault_u)
            assert rec.disturbance_paper_accel.tolist() == list(paper) \
                == dist.evaluate(t0).paper_accel.tolist()
            assert (clipped, labels) == (rec.fault.clipped, rec.fault.active)
            assert not rec.fault.motor_cmd.flags.writeable  # records are safe to keep
            assert (any(fault_u) or clipped) == bool(labels)
            seen_active |= bool(labels)
            seen_clipped |= clipped
    finally:
        v.close()
    assert seen_active == (case in ("loss of U1", "clipping bias"))
    assert seen_clipped == (case == "clipping bias")
