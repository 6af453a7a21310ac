"""Vehicle data shared by the simulator and the controller (installed as `fosmc_aircraft`).

This package holds data only: `fosmc_quad/params.toml` (Table 1, the one statement
of the vehicle) and the JSBSim aircraft rendered from it. Both `sitl` (the truth)
and `fosmc_link` (the controller's belief) read the parameters through `params_path`.
"""

from pathlib import Path

AIRCRAFT_NAME = "fosmc_quad"
ROOT = Path(__file__).resolve().parent


def params_path(name: str = AIRCRAFT_NAME) -> Path:
    """Path of `<name>/params.toml`; raises FileNotFoundError naming the path searched."""
    path = ROOT / name / "params.toml"
    if not path.is_file():
        raise FileNotFoundError(f"vehicle parameter file not found: {path}")
    return path


def load_table(name: str = AIRCRAFT_NAME) -> dict:
    """The parsed params.toml of vehicle `name` (a plain dict of its TOML tables)."""
    import tomllib

    with params_path(name).open("rb") as fh:
        return tomllib.load(fh)
