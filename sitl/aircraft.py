"""The simulated vehicle: its parameters and the JSBSim files made from them.

`aircraft/fosmc_quad/params.toml` states Table 1 of Shi et al. (2020) once. This
module flies it as `AircraftParams` (`fosmc_aircraft.Vehicle`, the one parse of the
file, with mission overrides for model-mismatch tests) and renders the JSBSim aircraft
and planet XML. The committed
`aircraft/fosmc_quad/fosmc_quad.xml` is the rendering of the default parameters;
`python -m sitl.aircraft --write` regenerates it and a test keeps the two in sync.

Unit conversions use exact definitions (1 ft = 0.3048 m, 1 lbm = 0.45359237 kg,
1 lbf = 4.4482216152605 N) rather than JSBSim's rounded `unit=` factors.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import fosmc_aircraft

AIRCRAFT_NAME = fosmc_aircraft.AIRCRAFT_NAME

FT_M = 0.3048
LBM_KG = 0.45359237
LBF_N = 4.4482216152605
FTLBF_NM = FT_M * LBF_N
# JSBSim turns the empty weight in lbs into slugs with its own g0 (FGJSBBase::slugtolb).
JSBSIM_SLUGTOLB = 32.174049
SLUG_KG = LBM_KG * JSBSIM_SLUGTOLB  # the slug as JSBSim's mass readback implies it
SLUG_FT2_KG_M2 = SLUG_KG * FT_M**2

#: Radius of the non-rotating spherical planet (m). Its GM is chosen so that gravity at
#: the home altitude equals Table 1's g (see `planet_xml`).
PLANET_RADIUS_M = 6_371_000.0


#: The simulated vehicle is the one record of params.toml (`fosmc_aircraft.Vehicle`).
AircraftParams = fosmc_aircraft.Vehicle
AircraftError = fosmc_aircraft.AircraftError


def aircraft_root() -> Path:
    """The folder holding `<name>/<name>.xml` (the installed `fosmc_aircraft` package)."""
    return fosmc_aircraft.ROOT


def default_params_path() -> Path:
    return fosmc_aircraft.params_path(AIRCRAFT_NAME)


def load_params(path: Path | None = None) -> AircraftParams:
    """Read a params.toml (default: the shipped Table 1 vehicle, parsed once per process)."""
    return fosmc_aircraft.load_vehicle(path)


def _g(x: float) -> str:
    return repr(float(x))


_N_TO_LBF = 1.0 / LBF_N
_NM_TO_FTLBF = 1.0 / FTLBF_NM
_OMEGA_TOTAL = "propulsion/rotor-omega-total-rad_s"
_AXES_XYZ = ("<x>1</x> <y>0</y> <z>0</z>", "<x>0</x> <y>1</y> <z>0</z>",
             "<x>0</x> <y>0</y> <z>1</z>")


class _StructuralRotor(NamedTuple):
    """A rotor in JSBSim's structural frame (x aft, y right, z up), metres."""

    number: int
    x_m: float
    y_m: float
    yaw_sign: float  # its sign in Eq. 1's yaw row


def _structural_rotors(p: AircraftParams) -> list[_StructuralRotor]:
    # the paper's body frame (x forward, y left) is the structural frame turned half a turn
    return [_StructuralRotor(r.number, -r.x_arm * p.arm_m, -r.y_arm * p.arm_m,
                             float(r.yaw_sign)) for r in fosmc_aircraft.ROTORS]


def _omega2(w: Callable[[str], None], i: int, coeff: float, indent: str) -> None:
    """A term coeff * Omega_i^2 of rotor i (1-based)."""
    w(f"{indent}<product> <value>{_g(coeff)}</value>")
    w(f"{indent}  <property>propulsion/rotor[{i - 1}]/omega-rad_s</property>")
    w(f"{indent}  <property>propulsion/rotor[{i - 1}]/omega-rad_s</property> </product>")


def _header(w: Callable[[str], None], p: AircraftParams) -> None:
    """File header, metrics and mass balance."""
    ix, iy, iz = (v / SLUG_FT2_KG_M2 for v in p.inertia_kg_m2)
    weight_lbs = p.mass_kg / LBM_KG
    w('<?xml version="1.0"?>')
    w("<!-- Generated from params.toml by sitl/aircraft.py (its write option). Do not edit. -->")
    w(f'<fdm_config name="{AIRCRAFT_NAME}" version="2.0" release="BETA">')
    w("  <fileheader>")
    w("    <author>fosmc-link</author>")
    w("    <description>Plus-configuration quadrotor of Shi et al., IEEE Access 8 (2020), "
      "Table 1 and Eq. 1-7</description>")
    w("  </fileheader>")
    w("  <metrics>")
    w(f'    <wingarea unit="M2">{_g((2 * p.arm_m) ** 2)}</wingarea>')
    w(f'    <wingspan unit="M">{_g(2 * p.arm_m)}</wingspan>')
    w(f'    <chord unit="M">{_g(2 * p.arm_m)}</chord>')
    w("    <htailarea>0</htailarea> <htailarm>0</htailarm>")
    w("    <vtailarea>0</vtailarea> <vtailarm>0</vtailarm>")
    for name in ("AERORP", "EYEPOINT", "VRP"):
        w(f'    <location name="{name}" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>')
    w("  </metrics>")
    w("  <mass_balance>")
    w(f'    <ixx unit="SLUG*FT2">{_g(ix)}</ixx>')
    w(f'    <iyy unit="SLUG*FT2">{_g(iy)}</iyy>')
    w(f'    <izz unit="SLUG*FT2">{_g(iz)}</izz>')
    w('    <ixy unit="SLUG*FT2">0</ixy> <ixz unit="SLUG*FT2">0</ixz> <iyz unit="SLUG*FT2">0</iyz>')
    w(f'    <emptywt unit="LBS">{_g(weight_lbs)}</emptywt>')
    w('    <location name="CG" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>')
    w("  </mass_balance>")


def _ground(w: Callable[[str], None], p: AircraftParams, rotors: list[_StructuralRotor]) -> None:
    """One contact point under each rotor arm."""
    spring = p.contact_spring_n_m * _N_TO_LBF * FT_M  # lbs/ft
    damping = p.contact_damping_n_s_m * _N_TO_LBF * FT_M  # lbs/ft/sec
    w("  <ground_reactions>")
    for i, x, y, _ in rotors:
        w(f'    <contact type="STRUCTURE" name="foot{i}">')
        w(f'      <location unit="M"> <x>{_g(x)}</x> <y>{_g(y)}</y> '
          f'<z>{_g(-p.contact_below_cg_m)}</z> </location>')
        w(f"      <static_friction>{_g(p.static_friction)}</static_friction>")
        w(f"      <dynamic_friction>{_g(p.dynamic_friction)}</dynamic_friction>")
        w(f'      <spring_coeff unit="LBS/FT">{_g(spring)}</spring_coeff>')
        w(f'      <damping_coeff unit="LBS/FT/SEC">{_g(damping)}</damping_coeff>')
        w("    </contact>")
    w("  </ground_reactions>")


def _motors(w: Callable[[str], None], p: AircraftParams, rotors: list[_StructuralRotor]) -> None:
    """Commands to rotor speeds, and the signed speed sum of Eq. 7's gyroscopic term."""
    w("  <propulsion/>")
    w('  <system name="motors">')
    w("    <!-- Inputs: normalised commands u in [0, 1]; Omega = u * omega_max. The optional")
    w("         motor lag is applied to u by sitl.plant, which can start it in equilibrium. -->")
    for i in range(4):
        w(f'    <property value="0">fcs/motor-cmd-norm[{i}]</property>')
    w('    <channel name="rotor speeds">')
    for i in range(4):
        w(f'      <pure_gain name="rotor{i + 1}-omega-cmd">')
        w(f"        <input>fcs/motor-cmd-norm[{i}]</input>")
        w(f"        <gain>{_g(p.omega_max_rad_s)}</gain>")
        w(f"        <clipto> <min>0</min> <max>{_g(p.omega_max_rad_s)}</max> </clipto>")
        w(f"        <output>propulsion/rotor[{i}]/omega-rad_s</output>")
        w("      </pure_gain>")
    w('      <fcs_function name="rotor-omega-sum">')
    w("        <description>Omega_r = sum (-1)^i Omega_i (Eq. 7)</description>")
    w("        <function> <sum>")
    for i, *_, sign in rotors:
        w(f"          <product> <value>{_g(sign)}</value> "
          f"<property>propulsion/rotor[{i - 1}]/omega-rad_s</property> </product>")
    w("        </sum> </function>")
    w("        <output>propulsion/rotor-omega-sum-rad_s</output>")
    w("      </fcs_function>")
    if p.rotor_drag_xy_n_s2_m or p.rotor_drag_z_n_s2_m:
        w('      <fcs_function name="rotor-omega-total">')
        w("        <description>sum Omega_i, the rotor drag's factor ([aero])</description>")
        w("        <function> <sum>")
        for i in range(4):
            w(f"          <property>propulsion/rotor[{i}]/omega-rad_s</property>")
        w("        </sum> </function>")
        w(f"        <output>{_OMEGA_TOTAL}</output>")
        w("      </fcs_function>")
    w("    </channel>")
    w("  </system>")


def _aero_terms(w: Callable[[str], None], p: AircraftParams, rate: str, k_rotor: float,
                sign: float) -> None:
    """[aero] on one body axis (lbf, times `sign`), from the air-relative body velocity
    `rate` ("u", "v", "w"): rotor drag -k sum(Omega) v_air and parasitic drag
    -1/2 rho C_d A |v_air| v_air. Nothing for a zero coefficient: the "paper" variant's
    XML is Table 1's alone."""
    v_air = f"<property>velocities/{rate}-aero-fps</property>"
    if k_rotor:
        w(f"        <product> <value>{_g(-sign * k_rotor * FT_M * _N_TO_LBF)}</value>")
        w(f"          <property>{_OMEGA_TOTAL}</property> {v_air} </product>")
    if p.parasitic_drag_area_m2:
        # slug/ft^3 * ft^2 * (ft/s)^2 = lbf
        w(f"        <product> <value>{_g(-sign * 0.5 * p.parasitic_drag_area_m2 / FT_M**2)}"
          "</value>")
        w("          <property>atmosphere/rho-slugs_ft3</property>")
        w(f"          <property>velocities/vt-fps</property> {v_air} </product>")


def _forces(w: Callable[[str], None], p: AircraftParams, rotors: list[_StructuralRotor]) -> None:
    """Rotor thrust and the [aero] drag along body z, the [aero] drag along body x and y
    (none in the "paper" variant), then Table 1's drag and the disturbance force (local)."""
    thrust = p.thrust_coeff_n_s2 * _N_TO_LBF  # lbf per (rad/s)^2
    w('    <force name="rotor-thrust" frame="BODY">')
    w("      <!-- Eq. 1 U_1: the four rotors' thrust, along body -z, at the CG; the moments of")
    w("           their arms are the roll and pitch terms below -->")
    w("      <function> <sum>")
    for i, *_ in rotors:
        _omega2(w, i, thrust, "        ")
    # [aero] along body z, in this force's direction -z: the negative of F_z
    _aero_terms(w, p, "w", p.rotor_drag_z_n_s2_m, -1.0)
    w("      </sum> </function>")
    w('      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>')
    w("      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>")
    w("    </force>")
    if p.rotor_drag_xy_n_s2_m or p.parasitic_drag_area_m2:
        for rate, direction in (("u", _AXES_XYZ[0]), ("v", _AXES_XYZ[1])):
            w(f'    <force name="aero-drag-{"xy"["uv".index(rate)]}" frame="BODY">')
            terms: list[str] = []
            _aero_terms(terms.append, p, rate, p.rotor_drag_xy_n_s2_m, 1.0)
            one = p.rotor_drag_xy_n_s2_m == 0.0 or p.parasitic_drag_area_m2 == 0.0
            w("      <function>" if one else "      <function> <sum>")  # JSBSim: a sum of 2+
            for line in terms:
                w(line)
            w("      </function>" if one else "      </sum> </function>")
            w('      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>')
            w(f"      <direction> {direction} </direction>")
            w("    </force>")
    # Translational drag, Eq. 3, on the air-relative velocity in the local (NED) frame, and
    # the disturbance force d(t) (newtons, NED).
    for axis, coeff, direction in zip(("north", "east", "down"), p.drag_coeff_n_s_m,
                                      _AXES_XYZ, strict=True):
        w(f'    <force name="drag-and-disturbance-{axis}" frame="LOCAL">')
        w("      <function> <sum>")
        w(f"        <product> <value>{_g(-coeff * FT_M * _N_TO_LBF)}</value>")
        w(f"          <difference> <property>velocities/v-{axis}-fps</property>")
        w(f"            <property>atmosphere/total-wind-{axis}-fps</property> </difference>")
        w("        </product>")
        w(f"        <product> <value>{_g(_N_TO_LBF)}</value>")
        w(f"          <property>disturbance/force-{axis}-n</property> </product>")
        w("      </sum> </function>")
        w('      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>')
        w(f"      <direction> {direction} </direction>")
        w("    </force>")


def _rotor_moment_terms(w: Callable[[str], None], p: AircraftParams, axis: str,
                        rotors: list[_StructuralRotor]) -> None:
    """The rotors' part of one body moment: arm moments of thrust, or reaction torques."""
    thrust = p.thrust_coeff_n_s2 * _N_TO_LBF  # lbf per (rad/s)^2
    for i, sx, sy, sign in rotors:
        if axis == "roll" and sy != 0.0:
            _omega2(w, i, -(sy / FT_M) * thrust, "        ")
        elif axis == "pitch" and sx != 0.0:
            _omega2(w, i, -(sx / FT_M) * thrust, "        ")
        elif axis == "yaw":
            # Eq. 1 U_psi is about the paper's z-up axis: FRD yaw is its negative
            _omega2(w, i, -sign * p.yaw_coeff_n_m_s2 * _NM_TO_FTLBF, "        ")


def _moments(w: Callable[[str], None], p: AircraftParams, rotors: list[_StructuralRotor]) -> None:
    """Body moments (FRD), ft*lbf: rotor arms and reaction torques, gyroscopic, rotational
    drag and the disturbance moment."""
    # Rotor arms: rotor i at body (x, y) = (-sx, sy) of its structural location (sx, sy),
    # thrust (0, 0, -T): moment (-y T, x T, 0) = (-sy T, -sx T, 0). So roll = l (T4 - T2) =
    # U_2 of Eq. 1 and pitch = l (T1 - T3) = -U_3 (FRD pitch is minus the paper's,
    # docs/frames.md).
    # Gyroscopic, Eq. 7 in the paper's body frame: (-Ir q Om, +Ir p Om, 0); FRD: L = +Ir q Om,
    # M = -Ir p Om. Rotational drag, Eq. 7 with its sign corrected: -K p|p| (the paper
    # prints -K p^2). Then the disturbance moment d(t) (N*m, FRD).
    gyro = p.gyroscopic_sign * p.rotor_inertia_kg_m2 * _NM_TO_FTLBF
    for axis, rate, coeff, direction in zip(("roll", "pitch", "yaw"), ("p", "q", "r"),
                                            p.rot_drag_coeff_n_m_s2, _AXES_XYZ, strict=True):
        w(f'    <moment name="{axis}" frame="BODY">')
        w("      <function> <sum>")
        _rotor_moment_terms(w, p, axis, rotors)
        if axis != "yaw":
            other, gyro_coeff = ("q", gyro) if axis == "roll" else ("p", -gyro)
            w(f"        <product> <value>{_g(gyro_coeff)}</value>")
            w(f"          <property>velocities/{other}-rad_sec</property>")
            w("          <property>propulsion/rotor-omega-sum-rad_s</property> </product>")
        w(f"        <product> <value>{_g(-coeff * _NM_TO_FTLBF)}</value>")
        w(f"          <property>velocities/{rate}-rad_sec</property>")
        w(f"          <abs><property>velocities/{rate}-rad_sec</property></abs> </product>")
        w(f"        <product> <value>{_g(_NM_TO_FTLBF)}</value>")
        w(f"          <property>disturbance/moment-{axis}-n_m</property> </product>")
        w("      </sum> </function>")
        w(f"      <direction> {direction} </direction>")
        w("    </moment>")


def aircraft_xml(p: AircraftParams) -> str:
    """JSBSim aircraft definition for `p` (the rotor and drag physics of Eq. 1-7).

    Frames: JSBSim's structural frame (x aft, y right, z up) places the rotors; forces
    and moments use BODY (FRD) or LOCAL (NED). Paper-frame signs are converted here,
    as docs/frames.md derives: roll keeps its sign, pitch and yaw flip.
    """
    rotors = _structural_rotors(p)
    out: list[str] = []
    w = out.append
    _header(w, p)
    _ground(w, p, rotors)
    _motors(w, p, rotors)
    w("  <external_reactions>")
    for axis in ("north", "east", "down"):
        w(f'    <property value="0">disturbance/force-{axis}-n</property>')
    for axis in ("roll", "pitch", "yaw"):
        w(f'    <property value="0">disturbance/moment-{axis}-n_m</property>')
    # Seven reactions, one per axis, each the sum of its terms: every reaction costs JSBSim
    # a frame transform and a moment per step, and nineteen separate ones (one per rotor
    # and per effect) made a step 15 % slower.
    _forces(w, p, rotors)
    _moments(w, p, rotors)
    w("  </external_reactions>")
    w("  <aerodynamics>")
    w("    <!-- Every aerodynamic effect is an external reaction; JSBSim needs this element. -->")
    for axis in ("DRAG", "SIDE", "LIFT", "ROLL", "PITCH", "YAW"):
        w(f'    <axis name="{axis}"/>')
    w("  </aerodynamics>")
    w("</fdm_config>")
    return "\n".join(out) + "\n"


def planet_xml(gravity_m_s2: float, altitude_m: float) -> str:
    """A non-rotating sphere whose gravity at `altitude_m` equals `gravity_m_s2`.

    The default rotating WGS84 Earth makes a hover at m*9.80665 sink; the
    paper's model has neither Earth rotation nor the WGS84 gravity field.
    """
    r = PLANET_RADIUS_M
    gm = gravity_m_s2 * (r + altitude_m) ** 2
    return (
        '<planet name="fosmc flat-gravity sphere">\n'
        f'  <semimajor_axis unit="FT">{_g(r / FT_M)}</semimajor_axis>\n'
        f'  <semiminor_axis unit="FT">{_g(r / FT_M)}</semiminor_axis>\n'
        '  <rotation_rate unit="RAD/SEC">0</rotation_rate>\n'
        f'  <GM unit="FT3/SEC2">{_g(gm / FT_M**3)}</GM>\n'
        "  <J2>0</J2>\n"
        "</planet>\n"
    )


def _main() -> None:
    parser = argparse.ArgumentParser(description="Render the JSBSim aircraft from params.toml")
    parser.add_argument("--write", action="store_true", help="overwrite the committed XML")
    args = parser.parse_args()
    text = aircraft_xml(load_params())
    target = aircraft_root() / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml"
    if args.write:
        target.write_text(text)
        print(f"wrote {target}")
    else:
        print(text, end="")


if __name__ == "__main__":
    _main()
