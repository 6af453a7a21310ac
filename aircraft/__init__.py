"""The vehicle, shared by the simulator and the controller (installed as `fosmc_aircraft`).

`fosmc_quad/params.toml` is Table 1, the one statement of the vehicle; `fosmc_quad.xml`
is the JSBSim aircraft rendered from it (by `python -m sitl.aircraft --write`).
`load_vehicle()` gives the parsed, validated `Vehicle`: `sitl` flies it (the truth,
after mission overrides) and `fosmc_link` builds the controller's belief from it. The
package imports neither of them.
"""

from __future__ import annotations

import functools
from pathlib import Path

from fosmc_aircraft.params import (
    AERO_FIELDS,
    ROTORS,
    VARIANTS,
    AircraftError,
    Rotor,
    RotorConstants,
    Vehicle,
    hover_command,
    mixer_rows,
    parse_params,
)

__all__ = ["AERO_FIELDS", "AIRCRAFT_NAME", "ROOT", "ROTORS", "VARIANTS", "AircraftError",
           "Rotor", "RotorConstants", "Vehicle", "hover_command", "load_vehicle", "mixer_rows",
           "params_path",
           "parse_params"]

AIRCRAFT_NAME = "fosmc_quad"
ROOT = Path(__file__).resolve().parent


def params_path(name: str = AIRCRAFT_NAME) -> Path:
    """Path of `<name>/params.toml`; raises FileNotFoundError naming the path searched."""
    path = ROOT / name / "params.toml"
    if not path.is_file():
        raise FileNotFoundError(f"vehicle parameter file not found: {path}")
    return path


@functools.lru_cache(maxsize=8)
def _shipped(path: Path) -> Vehicle:
    return parse_params(path)


def load_vehicle(path: Path | str | None = None) -> Vehicle:
    """The vehicle of the params.toml at `path`; by default the shipped one, parsed once
    per process (a `Vehicle` is frozen, so every caller may share it)."""
    if path is None:
        return _shipped(params_path())
    return parse_params(Path(path))
