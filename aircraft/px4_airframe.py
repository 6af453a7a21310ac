"""This vehicle as a PX4 SITL airframe: the control allocation geometry, the thrust model
and starting rate gains, derived from params.toml (`python -m fosmc_aircraft.px4_airframe
--write` renders aircraft/px4/24100_fosmc_quad_plus; a test keeps the committed file the
rendering). docs/mavlink.md, "Flying PX4 against the bridge", says how to fly it.

Geometry (PX4's body frame is FRD; `ROTORS` are in the paper's x forward, y left):
CA_ROTORi_PX = x_arm * l, CA_ROTORi_PY = -y_arm * l, so PX4's rotor i is our rotor i + 1
(1 front, 2 right, 3 rear, 4 left), and PWM_MAIN_FUNC1..4 = 101..104 (Motor 1..4) put
them on HIL_ACTUATOR_CONTROLS.controls[0..3], where the bridge reads them.
CA_ROTORi_KM = -yaw_sign * d / b: PX4 takes KM > 0 for a rotor turning counter-clockwise
seen from above, whose reaction torque yaws the body nose right (+z of FRD); Eq. 1's yaw
row gives rotor i a reaction torque of yaw_sign * d * Omega^2 about the paper's z up.
CA_ROTORi_CT = b * omega_max^2, a rotor's full thrust (N).

Thrust model: thrust = b (u omega_max)^2 is quadratic in the command u, which is
THR_MDL_FAC = 1; then PX4's thrust setpoints are fractions f of full thrust (u = sqrt(f)),
and MPC_THR_HOVER = m g / (4 CT).

Rate gains: PX4's allocator normalises its matrix (ControlAllocationPseudoInverse: roll
and pitch by sqrt(max column norm^2 / (n / 2)), yaw by the column's largest entry), so a
unit roll or pitch torque setpoint moves two opposite rotors' f by -+1 (this plus layout;
a quad-X spreads it over four), torque 2 l CT, and a unit yaw setpoint moves all four by
-+1, torque 4 KM CT. With no motor lag (time_constant_s = 0) an axis is I w' = T u, so a
rate P gain of I w_c / T closes the rate loop at w_c: `RATE_BANDWIDTH_RAD_S` below, with
the integral corner `RATE_I_CORNER_RAD_S` (I = P w_i) and no D term (there is no lag for
it to cancel). These are starting values, not a tuning: PX4 has not flown this file.

The field the bridge simulates has no declination (sitl/sensors.py), so the airframe sets
PX4's declination to 0 rather than its world model's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fosmc_aircraft import ROOT, ROTORS, Vehicle, load_vehicle

AIRFRAME_ID = 24100  # SYS_AUTOSTART; any number unused in the PX4 tree will do
AIRFRAME_NAME = "fosmc_quad_plus"
#: rate-loop crossover (rad/s): roll and pitch, yaw
RATE_BANDWIDTH_RAD_S = {"roll": 40.0, "pitch": 40.0, "yaw": 15.0}
RATE_I_CORNER_RAD_S = 2.0


def airframe_path() -> Path:
    return ROOT / "px4" / f"{AIRFRAME_ID}_{AIRFRAME_NAME}"


def geometry(v: Vehicle) -> list[dict[str, float]]:
    """PX4's CA_ROTORi_{PX, PY, KM, CT} for each rotor, PX4's rotor 0 first."""
    ct = v.thrust_coeff_n_s2 * v.omega_max_rad_s ** 2
    km = v.yaw_coeff_n_m_s2 / v.thrust_coeff_n_s2
    return [{"PX": r.x_arm * v.arm_m + 0.0, "PY": -r.y_arm * v.arm_m + 0.0,
             "KM": -r.yaw_sign * km, "CT": ct} for r in ROTORS]


def rate_gains(v: Vehicle) -> dict[str, float]:
    """MC_{ROLL,PITCH,YAW}RATE_{P,I,D,K} from the inertia and the normalised torques."""
    rotors = geometry(v)
    ct, km = rotors[0]["CT"], abs(rotors[0]["KM"])
    torque = {"roll": 2 * v.arm_m * ct, "pitch": 2 * v.arm_m * ct, "yaw": 4 * km * ct}
    gains: dict[str, float] = {}
    for axis, inertia in zip(("roll", "pitch", "yaw"), v.inertia_kg_m2, strict=True):
        p = inertia * RATE_BANDWIDTH_RAD_S[axis] / torque[axis]
        name = f"MC_{axis.upper()}RATE"
        gains |= {f"{name}_P": p, f"{name}_I": p * RATE_I_CORNER_RAD_S, f"{name}_D": 0.0,
                  f"{name}_K": 1.0}
    return gains


def hover_thrust(v: Vehicle) -> float:
    """MPC_THR_HOVER: the fraction of full thrust that holds the weight."""
    return v.mass_kg * v.gravity_m_s2 / (4 * geometry(v)[0]["CT"])


def _num(x: float) -> str:
    return f"{x:.6g}"


def airframe_text(v: Vehicle) -> str:
    lines = [
        "#!/bin/sh",
        "#",
        "# @name fosmc-link plus quadrotor (JSBSim bridge, fosmc-sitl --px4)",
        "#",
        "# @type Quadrotor +",
        "#",
        "# Rendered from fosmc-link's aircraft/fosmc_quad/params.toml by",
        "# `python -m fosmc_aircraft.px4_airframe --write`; do not edit by hand.",
        "# Rotors: 0 front, 1 right, 2 rear, 3 left (the bridge's motors 1..4).",
        "#",
        "",
        ". ${R}etc/init.d/rc.mc_defaults",
        "",
        "param set-default CA_AIRFRAME 0",
        f"param set-default CA_ROTOR_COUNT {len(ROTORS)}",
    ]
    for i, rotor in enumerate(geometry(v)):
        lines += [f"param set-default CA_ROTOR{i}_{k} {_num(x)}" for k, x in rotor.items()]
    lines += [f"param set-default PWM_MAIN_FUNC{i + 1} {101 + i}" for i in range(len(ROTORS))]
    lines += ["", "# thrust = b (u omega_max)^2: quadratic in the command",
              "param set-default THR_MDL_FAC 1",
              f"param set-default MPC_THR_HOVER {_num(hover_thrust(v))}",
              "", "# starting rate gains (I w_c / T, no D: the motors have no lag)"]
    lines += [f"param set-default {k} {_num(x)}" for k, x in rate_gains(v).items()]
    lines += ["", "# the bridge's field has no declination",
              "param set-default EKF2_DECL_TYPE 0", "param set-default EKF2_MAG_DECL 0", ""]
    return "\n".join(lines)


def _main() -> None:
    parser = argparse.ArgumentParser(description="Render the PX4 airframe from params.toml")
    parser.add_argument("--write", action="store_true", help=f"write {airframe_path()}")
    args = parser.parse_args()
    text = airframe_text(load_vehicle())
    if args.write:
        airframe_path().parent.mkdir(exist_ok=True)
        airframe_path().write_text(text)
    else:
        print(text, end="")


if __name__ == "__main__":
    _main()
