"""Actuator faults of Eq. 8 (sitl.faults, sitl.fault_injector): numbers, timing, clipping,
and the plant's response."""

import math
from typing import NamedTuple

import numpy as np
import pytest

from sitl.aircraft import load_params
from sitl.fault_injector import FaultInjector, applied_values
from sitl.faults import FAULT_FIELDS, FAULT_KIND_TABLE, FAULT_KINDS, Fault, FaultError
from sitl.plant import InitialState, JsbsimQuad

P = load_params()
UH = P.hover_command
HOVER = np.full(4, UH)
B, D, L = P.thrust_coeff_n_s2, P.yaw_coeff_n_m_s2, P.arm_m
OMAX = P.omega_max_rad_s
M = np.array([[B, B, B, B], [0, -B * L, 0, B * L], [-B * L, 0, B * L, 0], [-D, D, -D, D]])


def omega_sq(cmd):
    return (np.asarray(cmd) * OMAX) ** 2


class Applied(NamedTuple):
    motor_cmd: np.ndarray
    u_commanded: np.ndarray
    u_actual: np.ndarray
    fault_u: np.ndarray
    active: tuple[str, ...]
    clipped: bool


def apply(inj: FaultInjector, t_s: float, cmd) -> Applied:  # noqa: ANN001
    """The injector's one path (`checked`, then `apply`) and what the logs take of it
    (`applied_values`), as arrays for the assertions."""
    floats = inj.apply(t_s, inj.checked(cmd))
    motor, fault_u, clipped, labels = applied_values(floats)
    return Applied(np.array(motor), np.array(floats[1]), np.array(floats[2]),
                   np.array(fault_u), labels, clipped)


def test_no_fault_passes_the_command_and_reports_zero_fault():
    inj = FaultInjector(P)
    cmd = np.array([0.4, 0.5, 0.6, 0.7])
    r = apply(inj, 0.0, cmd)
    np.testing.assert_array_equal(r.motor_cmd, cmd)
    np.testing.assert_allclose(r.u_commanded, M @ omega_sq(cmd), rtol=1e-12)
    np.testing.assert_array_equal(r.u_actual, r.u_commanded)
    np.testing.assert_array_equal(r.fault_u, np.zeros(4))
    assert r.active == () and not r.clipped


def test_loss_of_effectiveness_on_motor2_halves_its_thrust_exactly():
    inj = FaultInjector(P, [Fault("motor2", "loss_of_effectiveness", 1.0, rho=0.5)])
    cmd = np.array([0.45, 0.5, 0.55, 0.6])
    r = apply(inj, 1.5, cmd)
    thrust_in, thrust_out = B * omega_sq(cmd), B * omega_sq(r.motor_cmd)
    assert thrust_out[1] == pytest.approx(0.5 * thrust_in[1], rel=1e-12)
    np.testing.assert_array_equal(r.motor_cmd[[0, 2, 3]], cmd[[0, 2, 3]])
    np.testing.assert_allclose(r.fault_u, M @ (omega_sq(r.motor_cmd) - omega_sq(cmd)),
                               rtol=1e-9, atol=1e-15)
    assert r.fault_u[0] == pytest.approx(-0.5 * thrust_in[1], rel=1e-9)
    assert r.active == ("motor2:loss_of_effectiveness(rho=0.5)",)


def test_bias_and_drift_add_fractions_of_max_thrust():
    inj = FaultInjector(P, [Fault("motor3", "bias", 0.0, bias=0.1),
                            Fault("motor1", "drift", 5.0, rate=0.02)])
    r = apply(inj, 7.0, HOVER)  # 2 s into the drift
    w = r.motor_cmd**2
    assert w[2] == pytest.approx(UH**2 + 0.1, rel=1e-12)
    assert w[0] == pytest.approx(UH**2 + 0.02 * 2.0, rel=1e-12)
    assert r.fault_u[0] == pytest.approx(B * OMAX**2 * (0.1 + 0.04), rel=1e-9)
    r0 = apply(inj, 5.0, HOVER)  # drift starts from zero
    assert r0.motor_cmd[0] == pytest.approx(UH, rel=1e-12)


def test_off_and_stuck_motor():
    inj = FaultInjector(P, [Fault("motor4", "off", 2.0), Fault("motor1", "stuck", 2.0)])
    r = apply(inj, 2.0, [0.62, 0.5, 0.5, 0.5])
    assert r.motor_cmd[3] == 0.0 and r.motor_cmd[0] == pytest.approx(0.62, rel=1e-12)
    assert r.fault_u[0] == pytest.approx(-B * OMAX**2 * 0.25, rel=1e-9)
    for later in (0.1, 0.9, 0.3):  # the stuck motor ignores new commands
        r = apply(inj, 3.0, [later, 0.5, 0.5, 0.5])
        assert r.motor_cmd[0] == pytest.approx(0.62, rel=1e-12)
        assert r.motor_cmd[3] == 0.0
    assert "motor1:stuck(at onset, u=0.62)" in r.active
    held = FaultInjector(P, [Fault("motor2", "stuck", 0.0, stuck_value=0.3)])
    assert apply(held, 0.0, HOVER).motor_cmd[1] == pytest.approx(0.3, rel=1e-12)


def test_start_and_end_times_are_honoured():
    f = Fault("motor1", "off", 1.0, end_s=2.0)
    assert [f.active(t) for t in (0.999, 1.0, 1.5, 1.999, 2.0, 5.0)] == [
        False, True, True, True, False, False]
    inj = FaultInjector(P, [f])
    assert apply(inj, 0.5, HOVER).motor_cmd[0] == pytest.approx(UH)
    assert apply(inj, 1.5, HOVER).motor_cmd[0] == 0.0
    assert apply(inj, 2.5, HOVER).motor_cmd[0] == pytest.approx(UH)
    assert apply(inj, 2.5, HOVER).active == ()


def test_runtime_add_and_clear():
    inj = FaultInjector(P)
    inj.add(Fault("motor2", "off", 1.0))
    inj.add(Fault("motor3", "off", 1.0))
    inj.add(Fault("motor2", "bias", 9.0, bias=0.1))  # not started at the clear below
    inj.clear("motor2", t_s=4.0)
    assert [f.end_s for f in inj.faults] == [4.0, None]
    assert apply(inj, 3.0, HOVER).motor_cmd[1] == 0.0
    r = apply(inj, 10.0, HOVER)
    assert r.motor_cmd[1] == pytest.approx(UH) and r.motor_cmd[2] == 0.0
    inj.clear()
    assert inj.faults == () and apply(inj, 10.0, HOVER).active == ()


def test_faults_on_one_target_compose_in_the_order_added():
    a = FaultInjector(P, [Fault("motor1", "loss_of_effectiveness", 0.0, rho=0.5),
                          Fault("motor1", "bias", 0.0, bias=0.1)])
    b = FaultInjector(P, [Fault("motor1", "bias", 0.0, bias=0.1),
                          Fault("motor1", "loss_of_effectiveness", 0.0, rho=0.5)])
    w = UH**2
    assert apply(a, 0.0, HOVER).motor_cmd[0] ** 2 == pytest.approx(0.5 * w + 0.1, rel=1e-12)
    assert apply(b, 0.0, HOVER).motor_cmd[0] ** 2 == pytest.approx(0.5 * (w + 0.1), rel=1e-12)


def test_u1_loss_of_effectiveness_is_paper_example_2():
    inj = FaultInjector(P, [Fault("U1", "loss_of_effectiveness", 10.0, rho=0.7)])
    assert apply(inj, 9.99, HOVER).active == ()
    r = apply(inj, 10.0, HOVER)
    u1 = P.hover_thrust_n
    assert r.u_commanded[0] == pytest.approx(u1, rel=1e-12)
    assert r.u_actual[0] == pytest.approx(0.7 * r.u_commanded[0], rel=1e-9)
    np.testing.assert_allclose(r.u_actual[1:], 0.0, atol=1e-12)
    assert r.fault_u[0] == pytest.approx(-0.3 * u1, rel=1e-9)
    np.testing.assert_allclose(r.motor_cmd, UH * math.sqrt(0.7), rtol=1e-12)
    assert r.active == ("U1:loss_of_effectiveness(rho=0.7)",) and not r.clipped


def test_u_channel_bias_drift_stuck_in_newton_metres():
    inj = FaultInjector(P, [Fault("U3", "bias", 0.0, bias=0.01),
                            Fault("U2", "drift", 1.0, rate=-0.002)])
    r = apply(inj, 3.0, HOVER)
    np.testing.assert_allclose(r.fault_u, [0.0, -0.004, 0.01, 0.0], atol=1e-12)
    stuck = FaultInjector(P, [Fault("U1", "stuck", 0.0)])
    first = apply(stuck, 0.0, HOVER)
    r = apply(stuck, 0.1, np.full(4, 0.8))
    assert r.u_actual[0] == pytest.approx(first.u_commanded[0], rel=1e-9)
    assert r.fault_u[0] == pytest.approx(first.u_commanded[0] - r.u_commanded[0], rel=1e-9)


def test_clipping_is_flagged_and_outputs_stay_in_range():
    inj = FaultInjector(P, [Fault("motor1", "bias", 0.0, bias=0.5)])
    r = apply(inj, 0.0, [0.9, 0.5, 0.5, 0.5])
    assert r.clipped and r.motor_cmd[0] == 1.0
    r = apply(inj, 0.0, [0.5, 0.5, 0.5, 0.5])  # 0.25 + 0.5 fits
    assert not r.clipped and r.motor_cmd[0] ** 2 == pytest.approx(0.75)
    neg = FaultInjector(P, [Fault("motor2", "bias", 0.0, bias=-0.5)])
    r = apply(neg, 0.0, HOVER)
    assert r.clipped and r.motor_cmd[1] == 0.0
    big = FaultInjector(P, [Fault("U2", "bias", 0.0, bias=5.0)])  # far beyond b*l*Omega_max^2
    r = apply(big, 0.0, HOVER)
    assert r.clipped
    rng = np.random.default_rng(1)
    for cmd in rng.uniform(-0.2, 1.2, size=(50, 4)):
        for res in (apply(big, 0.0, cmd), apply(inj, 0.0, cmd)):
            assert np.all(res.motor_cmd >= 0.0) and np.all(res.motor_cmd <= 1.0)
    # out-of-range input is command saturation, clipped as the plant would, not a fault
    r = apply(FaultInjector(P), 0.0, [1.3, -0.1, 0.5, 0.5])
    np.testing.assert_array_equal(r.motor_cmd, [1.0, 0.0, 0.5, 0.5])
    assert not r.clipped


@pytest.mark.parametrize("kwargs, message", [
    (dict(target="motor5", kind="off", start_s=0.0), "target"),
    (dict(target="motor1", kind="explode", start_s=0.0), "kind"),
    (dict(target="motor1", kind="off", start_s=float("nan")), "start_s must be a finite"),
    (dict(target="motor1", kind="off", start_s=-1.0), "start_s must be >= 0"),
    (dict(target="motor1", kind="off", start_s=2.0, end_s=2.0), "end_s must be later"),
    (dict(target="motor1", kind="off", start_s=0.0, end_s=math.inf), "end_s must be a finite"),
    (dict(target="U1", kind="loss_of_effectiveness", start_s=0.0, rho=1.2),
     r"rho must be in \[0, 1\]"),
    (dict(target="U1", kind="loss_of_effectiveness", start_s=0.0, rho=-0.1), "rho must be in"),
    (dict(target="motor1", kind="bias", start_s=0.0, rho=0.5), "rho does not apply to a bias"),
    (dict(target="motor1", kind="off", start_s=0.0, stuck_value=0.2), "stuck_value does not apply"),
    (dict(target="motor1", kind="drift", start_s=0.0, rate=math.inf), "rate must be a finite"),
    (dict(target="motor1", kind="stuck", start_s=0.0, stuck_value=1.5), "stuck_value for a motor"),
    (dict(target="motor1", kind="bias", start_s=0.0, bias="0.1"), "bias must be a finite"),
])
def test_invalid_faults_are_refused(kwargs, message):
    with pytest.raises(FaultError, match=message):
        Fault(**kwargs)


@pytest.mark.parametrize("cmd, message", [
    ([0.5, float("nan"), 0.5, 0.5], "finite"),
    (np.array([0.5, 0.5, math.inf, 0.5]), "finite"),
    ([0.5, 0.5, 0.5], "4 numbers"),
    (np.full((2, 2), 0.5), "shape"),
    (None, "4 numbers"),
])
def test_bad_motor_commands_raise(cmd, message):
    inj = FaultInjector(P, [Fault("motor1", "off", 0.0)])
    with pytest.raises(FaultError, match=message):
        inj.checked(cmd)
    with pytest.raises(FaultError, match="clear"):
        inj.clear("motor9")


def test_each_fault_kind_is_one_table_entry():
    """Fault's checks, the MAVLink parameters and the failure types all read
    FAULT_KIND_TABLE: what each gives is what the ground station documents (docs/mavlink.md)."""
    from sitl.config import FAULT_KEYS
    from sitl.gcs import FAILURE_TYPES, FaultParameters

    assert FAULT_KINDS == ("bias", "drift", "loss_of_effectiveness", "off", "stuck")
    assert set(FAULT_FIELDS) == FAULT_KEYS  # what a mission's fault table may hold
    for name, kind in FAULT_KIND_TABLE.items():
        assert set(kind.params) <= set(FAULT_FIELDS), name
        assert Fault("U1", name, 0.0).label().startswith(f"U1:{name}")  # defaults are valid
    assert FaultParameters.KINDS == {"RHO": ("loss_of_effectiveness", "rho", 1.0),
                                     "BIAS": ("bias", "bias", 0.0),
                                     "DRIFT": ("drift", "rate", 0.0)}
    assert FAILURE_TYPES == {0: "ok", 1: "off", 2: "stuck", 4: "wrong", 5: "slow"}
    values = FaultParameters(None, False).values  # type: ignore[arg-type]
    assert list(values)[:6] == ["SYS_FAILURE_EN", "FLT_INJ_RHO", "FLT_INJ_BIAS", "FLT_M1_RHO",
                                "FLT_M1_BIAS", "FLT_M1_DRIFT"]
    assert (values["FLT_INJ_RHO"], values["FLT_INJ_BIAS"], len(values)) == (0.5, 0.2, 27)


def test_fault_parameters_and_failure_types_start_and_end_faults():
    """PARAM_SET FLT_<T>_<P> and MAV_CMD_INJECT_FAILURE as the bridge realises them."""
    from types import SimpleNamespace

    from sitl.gcs import FaultParameters

    vehicle = SimpleNamespace(faults=FaultInjector(P))
    params = FaultParameters(vehicle, True)  # type: ignore[arg-type]
    assert params.set("FLT_M3_RHO", 0.6, 1.0) is None
    assert params.set("FLT_U2_DRIFT", 2.0, 1.0) is None
    assert "rho must be in [0, 1]" in params.set("FLT_M1_RHO", 1.5, 1.0)
    assert vehicle.faults.faults == (Fault("motor3", "loss_of_effectiveness", 1.0, rho=0.6),
                                     Fault("U2", "drift", 1.0, rate=2.0))
    assert params.set("FLT_M3_RHO", 1.0, 2.0) is None  # the neutral value ends it: forgotten
    assert vehicle.faults.faults == (Fault("U2", "drift", 1.0, rate=2.0),)
    params.inject(5, [1], 3.0)  # SLOW: loss of effectiveness of FLT_INJ_RHO
    params.inject(4, [2, 4], 3.0)  # WRONG: bias of FLT_INJ_BIAS
    params.inject(2, [3], 3.0)  # STUCK at its onset
    r = apply(vehicle.faults, 3.5, HOVER)
    assert r.active == ("U2:drift(rate=2/s)", "motor1:loss_of_effectiveness(rho=0.5)",
                        "motor2:bias(bias=0.2)", "motor4:bias(bias=0.2)",
                        f"motor3:stuck(at onset, u={UH:.4g})")
    params.inject(0, [1, 2, 3, 4], 4.0)  # OK: every motor fault ends
    assert apply(vehicle.faults, 4.5, HOVER).active == ("U2:drift(rate=2/s)",)


# -- on the JSBSim plant -------------------------------------------------------------

def fly(params, fault, n_steps):
    inj = FaultInjector(params, [fault])
    with JsbsimQuad(params, initial=InitialState(position_ned_m=(0, 0, -10))) as plant:
        out = []
        for _ in range(n_steps):
            plant.step(apply(inj, plant.t_s, HOVER).motor_cmd)
            out.append(plant.state())
    return out


def test_u1_loss_sinks_the_vehicle_at_0_3_g():
    # Table 1 alone: the [aero] rotor drag would damp the sink (k_z)
    states = fly(P.with_overrides({"variant": "paper"}),
                 Fault("U1", "loss_of_effectiveness", 0.0, rho=0.7), 200)
    t = np.array([s.t_s for s in states])
    vd = np.array([s.velocity_ned_m_s[2] for s in states])
    slope = np.polyfit(t[5:], vd[5:], 1)[0]  # skip JSBSim's first-step delay
    assert slope == pytest.approx(0.3 * P.gravity_m_s2, rel=0.01)
    assert np.max(np.abs([s.euler_frd_rad for s in states])) < 1e-9  # thrust only


@pytest.mark.parametrize("rotor_inertia", [None, 0.0])
def test_front_motor_off_pitches_the_nose_down(rotor_inertia):
    """b Omega_h^2 l / I_y of FRD pitch acceleration, nose down (q < 0).

    With the paper's I_r = 0.002 kg m^2 the gyroscopic term of Eq. 7 (Omega_r jumps to
    Omega_h when rotor 1 stops) turns pitch rate into roll within milliseconds, so the
    default vehicle is checked over the first 3 ms and one with I_r = 0 over 20 ms.
    """
    params = P if rotor_inertia is None else P.with_overrides(
        {"rotor_inertia_kg_m2": rotor_inertia})
    n = 3 if rotor_inertia is None else 20
    states = fly(params, Fault("motor1", "off", 0.0), n + 1)
    expected = B * (UH * OMAX) ** 2 * L / P.inertia_kg_m2[1]
    q = np.array([s.body_rate_frd_rad_s[1] for s in states])
    assert np.all(q[1:] < 0)  # nose down
    # JSBSim's forces act from the second step on: rate over steps 1..n
    accel = (q[n] - q[1]) / (states[n].t_s - states[1].t_s)
    assert abs(accel) == pytest.approx(expected, rel=0.02)
