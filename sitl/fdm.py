"""JSBSim's executive, loaded quietly for the plant, and the property names it reads.

JSBSim specifics handled here: it prints nothing; the four integrators run
Adams-Bashforth 2; gravity comes from a non-rotating sphere (the planet file) that gives
Table 1's g at home. JSBSim reads the planet (and a rendered aircraft) at load and never
again, so the files live only as long as the loading: no process, however it ends
(SIGKILL), leaves a directory behind.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import jsbsim

from sitl.aircraft import AIRCRAFT_NAME, AircraftParams, aircraft_root, aircraft_xml, planet_xml

_INTEGRATORS = (
    "simulation/integrator/rate/rotational",
    "simulation/integrator/rate/translational",
    "simulation/integrator/position/rotational",
    "simulation/integrator/position/translational",
)
ADAMS_BASHFORTH_2 = 3
_IC_PROPERTIES = (
    "ic/lat-geod-rad", "ic/long-gc-rad", "ic/h-sl-ft", "ic/phi-rad", "ic/theta-rad",
    "ic/psi-true-rad", "ic/vn-fps", "ic/ve-fps", "ic/vd-fps", "ic/p-rad_sec", "ic/q-rad_sec",
    "ic/r-rad_sec",
)
_ENVIRONMENT_PROPERTIES = (
    "position/terrain-elevation-asl-ft", "atmosphere/wind-north-fps", "atmosphere/wind-east-fps",
    "atmosphere/wind-down-fps", "atmosphere/turb-type",
    "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps",
    "atmosphere/turbulence/milspec/severity", "atmosphere/randomseed",
)
#: the properties the plant writes by name: JSBSim creates a misspelt one silently, so the
#: plant checks each exists once loaded
WRITTEN_PROPERTIES = (*_IC_PROPERTIES, *_ENVIRONMENT_PROPERTIES)
#: what the plant reads every step for the truth (geodetic position in rad and m, velocity
#: NED in ft/s, ZYX Euler angles and FRD body rates in rad and rad/s) ...
TRUTH_PROPERTIES = (
    "position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-meters",
    "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
    "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
    "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec")
#: ... and for the rest of the state: specific force FRD (ft/s^2), the air's velocity NED
#: (ft/s), rotor speeds (rad/s)
EXTRA_PROPERTIES = (*(f"accelerations/a-pilot-{a}-ft_sec2" for a in "xyz"),
                    *(f"atmosphere/total-wind-{a}-fps" for a in ("north", "east", "down")),
                    *(f"propulsion/rotor[{i}]/omega-rad_s" for i in range(4)))


def load_fdm(params: AircraftParams, home_altitude_m: float, dt_s: float, *,
             rendered: bool):  # noqa: ANN201 - jsbsim's FGFDMExec
    """JSBSim stepping at `dt_s` with the planet of `params`' g at `home_altitude_m`, and the
    aircraft loaded: the shipped one, or (`rendered`, a model-mismatch vehicle) `params`
    rendered to a temporary file. Returns (the FGFDMExec, the XML it loaded: a rendered
    one is gone once loaded, with the planet file)."""
    with tempfile.TemporaryDirectory(prefix="fosmc-jsbsim-") as tmp_name:
        tmp = Path(tmp_name)
        if rendered:
            root = tmp / "aircraft"
            (root / AIRCRAFT_NAME).mkdir(parents=True)
            (root / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml").write_text(aircraft_xml(params))
        else:
            root = aircraft_root()
        aircraft_file = root / AIRCRAFT_NAME / f"{AIRCRAFT_NAME}.xml"
        if not aircraft_file.is_file():
            raise FileNotFoundError(f"JSBSim aircraft file not found: {aircraft_file}")
        planet = tmp / "planet.xml"
        planet.write_text(planet_xml(params.gravity_m_s2, home_altitude_m))

        jsbsim.FGJSBBase().debug_lvl = 0  # must precede construction to silence the banner
        fdm = jsbsim.FGFDMExec(str(tmp), None)
        fdm.set_debug_level(0)
        fdm.disable_output()
        fdm.set_aircraft_path(str(root))
        fdm.set_dt(dt_s)  # before load_model: FCS filters take dt when they are built
        if not fdm.load_planet(str(planet), False):
            raise RuntimeError(f"JSBSim refused the planet file {planet}")
        if not fdm.load_model(AIRCRAFT_NAME):
            raise RuntimeError(f"JSBSim could not load {aircraft_file}")
        fdm.set_dt(dt_s)
        for name in _INTEGRATORS:
            fdm[name] = ADAMS_BASHFORTH_2
    return fdm, aircraft_file
