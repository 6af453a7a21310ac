"""The vehicle, stated once: params.toml parsed into a frozen `Vehicle`, Eq. 1's mixer
and the hover command derived from it.

Both processes read the vehicle here: the simulator flies a `Vehicle` (after mission
overrides, for model-mismatch tests) and the controller builds its belief from one. This
module imports neither of them, only the standard library.

Frames: the rotor layout and the mixer are in the paper's body frame (x forward, y left,
z up; docs/frames.md). Units are SI throughout.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol


class AircraftError(ValueError):
    """A parameter file or override that cannot describe a vehicle; `field` names the
    `Vehicle` field at fault, when one is."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class Rotor(NamedTuple):
    """One rotor of the plus layout, its position in units of the arm l."""

    number: int  # 1-based, as in Eq. 1
    x_arm: int  # paper body x (forward) / l
    y_arm: int  # paper body y (left) / l
    yaw_sign: int  # its sign in Eq. 1's yaw row: reaction torque = yaw_sign * d * Omega^2


#: Plus configuration: 1 front, 2 right, 3 rear, 4 left. Integers, so that every entry
#: derived from them is an exact +-coefficient or +0.0 (never -0.0).
ROTORS: tuple[Rotor, ...] = (
    Rotor(1, 1, 0, -1),
    Rotor(2, 0, -1, 1),
    Rotor(3, -1, 0, -1),
    Rotor(4, 0, 1, 1),
)


class RotorConstants(Protocol):
    """What the mixer and the hover command need (a `Vehicle` or a controller's belief)."""

    @property
    def mass_kg(self) -> float: ...
    @property
    def gravity_m_s2(self) -> float: ...
    @property
    def arm_m(self) -> float: ...
    @property
    def thrust_coeff_n_s2(self) -> float: ...
    @property
    def yaw_coeff_n_m_s2(self) -> float: ...
    @property
    def omega_max_rad_s(self) -> float: ...


def mixer_rows(v: RotorConstants) -> tuple[tuple[float, ...], ...]:
    """M of Eq. 1 for `ROTORS`: [U_z, U_phi, U_theta, U_psi] = M @ Omega^2 (N, N*m),
    paper body frame. Rows of 4 floats, rotor 1 first."""
    b, d = v.thrust_coeff_n_s2, v.yaw_coeff_n_m_s2
    bl = b * v.arm_m
    return (
        tuple(b for _ in ROTORS),
        tuple(r.y_arm * bl for r in ROTORS),  # roll: y T about +x
        tuple(-r.x_arm * bl for r in ROTORS),  # pitch: -x T about +y
        tuple(r.yaw_sign * d for r in ROTORS),
    )


def hover_command(v: RotorConstants) -> float:
    """Normalised motor command u (Omega = u * omega_max) that holds hover on four equal
    motors: 4 b Omega^2 = m g."""
    omega = math.sqrt(v.mass_kg * v.gravity_m_s2 / (4.0 * v.thrust_coeff_n_s2))
    return omega / v.omega_max_rad_s


# -- the record -------------------------------------------------------------------------

_POSITIVE, _NON_NEGATIVE, _SIGN = "> 0", ">= 0", "+-1"


class _Key(NamedTuple):
    table: str  # TOML table
    key: str  # key in that table
    field: str  # `Vehicle` field
    rule: str  # _POSITIVE, _NON_NEGATIVE or _SIGN
    triple: bool = False  # a list of 3 (x, y, z body axes)


#: Every key of params.toml, and the field it fills.
_SCHEMA: tuple[_Key, ...] = (
    _Key("table1", "mass_kg", "mass_kg", _POSITIVE),
    _Key("table1", "gravity_m_s2", "gravity_m_s2", _POSITIVE),
    _Key("table1", "inertia_kg_m2", "inertia_kg_m2", _POSITIVE, True),
    _Key("table1", "arm_m", "arm_m", _POSITIVE),
    _Key("table1", "thrust_coeff_n_s2", "thrust_coeff_n_s2", _POSITIVE),
    _Key("table1", "yaw_coeff_n_m_s2", "yaw_coeff_n_m_s2", _POSITIVE),
    _Key("table1", "rotor_inertia_kg_m2", "rotor_inertia_kg_m2", _NON_NEGATIVE),
    _Key("table1", "drag_coeff_n_s_m", "drag_coeff_n_s_m", _NON_NEGATIVE, True),
    _Key("table1", "rot_drag_coeff_n_m_s2", "rot_drag_coeff_n_m_s2", _NON_NEGATIVE, True),
    _Key("motor", "omega_max_rad_s", "omega_max_rad_s", _POSITIVE),
    _Key("motor", "time_constant_s", "motor_time_constant_s", _NON_NEGATIVE),
    _Key("ground", "contact_below_cg_m", "contact_below_cg_m", _POSITIVE),
    _Key("ground", "spring_n_m", "contact_spring_n_m", _POSITIVE),
    _Key("ground", "damping_n_s_m", "contact_damping_n_s_m", _NON_NEGATIVE),
    _Key("ground", "static_friction", "static_friction", _NON_NEGATIVE),
    _Key("ground", "dynamic_friction", "dynamic_friction", _NON_NEGATIVE),
    _Key("conventions", "gyroscopic_sign", "gyroscopic_sign", _SIGN),
    _Key("aero", "rotor_drag_xy_n_s2_m", "rotor_drag_xy_n_s2_m", _NON_NEGATIVE),
    _Key("aero", "rotor_drag_z_n_s2_m", "rotor_drag_z_n_s2_m", _NON_NEGATIVE),
    _Key("aero", "parasitic_drag_area_m2", "parasitic_drag_area_m2", _NON_NEGATIVE),
)
#: The `Vehicle` fields of [aero]: what the "paper" variant leaves out.
AERO_FIELDS = tuple(k.field for k in _SCHEMA if k.table == "aero")
#: Tables params.toml may leave out, with the defaults of their keys (no [aero]: Table 1
#: alone, the "paper" variant).
_OPTIONAL = {"conventions": {"gyroscopic_sign": 1.0},
             "aero": dict.fromkeys(AERO_FIELDS, 0.0)}
#: `with_overrides`' "variant": "aero" (params.toml as written, the default) or "paper"
#: (Table 1 alone: every [aero] term zero, the physics of Shi et al. 2020 exactly).
VARIANTS = ("aero", "paper")


def _check(k: _Key, name: str, value: float) -> None:
    if k.rule == _SIGN:
        if value not in (1.0, -1.0):
            raise AircraftError(f"{name} must be +1 or -1, got {value!r}", k.field)
    elif not (math.isfinite(value) and (value > 0 if k.rule == _POSITIVE else value >= 0)):
        raise AircraftError(f"{name} must be a finite number {k.rule}, got {value!r}", k.field)


@dataclass(frozen=True, slots=True)
class Vehicle:
    """Table 1 of Shi et al. (2020) and the values the paper leaves open; SI units,
    body axes principal. Validated on construction."""

    mass_kg: float
    gravity_m_s2: float  # the paper's g
    inertia_kg_m2: tuple[float, float, float]  # Ix, Iy, Iz
    arm_m: float  # l: centre to rotor axis
    thrust_coeff_n_s2: float  # b: thrust = b Omega^2 (N per (rad/s)^2)
    yaw_coeff_n_m_s2: float  # d: reaction torque = d Omega^2 (N*m per (rad/s)^2)
    rotor_inertia_kg_m2: float  # I_r of Eq. 7's gyroscopic term
    drag_coeff_n_s_m: tuple[float, float, float]  # K_dx, K_dy, K_dz
    rot_drag_coeff_n_m_s2: tuple[float, float, float]  # K_ax, K_ay, K_az
    omega_max_rad_s: float  # Omega = u * omega_max, u in [0, 1]
    motor_time_constant_s: float  # first-order motor lag; 0 = ideal actuators
    contact_below_cg_m: float  # ground contacts under the rotor arms
    contact_spring_n_m: float
    contact_damping_n_s_m: float
    static_friction: float
    dynamic_friction: float
    #: +1 applies Eq. 7's gyroscopic torque as printed; -1 the opposite sign, which is
    #: what the rotor spin directions implied by Eq. 1's yaw row give (docs/frames.md).
    gyroscopic_sign: float = 1.0
    #: [aero], not in the paper (0 = off). Rotor drag: F = -k * sum_i Omega_i * v_air on the
    #: body axes, k_xy in the rotor plane (x, y), k_z along the rotor axis (N*s^2/m: N per
    #: (rad/s of rotor speed) per (m/s of air-relative velocity)).
    rotor_drag_xy_n_s2_m: float = 0.0
    rotor_drag_z_n_s2_m: float = 0.0
    #: C_d * A of the body (m^2): F = -1/2 rho C_d A |v_air| v_air.
    parasitic_drag_area_m2: float = 0.0

    def __post_init__(self) -> None:
        for k in _SCHEMA:
            value = getattr(self, k.field)
            if k.triple:
                for i, v in enumerate(value):
                    _check(k, f"{k.field}[{i}]", v)
            else:
                _check(k, k.field, value)

    @property
    def hover_thrust_n(self) -> float:
        """m g (N)."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_command(self) -> float:
        """Normalised motor command u that holds hover with four equal motors."""
        return hover_command(self)

    @property
    def mixer_rows(self) -> tuple[tuple[float, ...], ...]:
        """M of Eq. 1 (see `mixer_rows`)."""
        return mixer_rows(self)

    @property
    def has_aero(self) -> bool:
        """Whether any [aero] term acts (False: Table 1 alone)."""
        return any(getattr(self, f) != 0.0 for f in AERO_FIELDS)

    def paper_variant(self) -> Vehicle:
        """Table 1 alone: this vehicle with every [aero] term zero."""
        return dataclasses.replace(self, **dict.fromkeys(AERO_FIELDS, 0.0))

    def with_overrides(self, overrides: dict[str, Any]) -> Vehicle:
        """A copy with fields replaced (a number for a triple sets all three axes), after
        `overrides["variant"]` if given (`VARIANTS`; "paper" refuses [aero] fields);
        unknown names raise `AircraftError`."""
        overrides = dict(overrides)
        base = self._variant(overrides.pop("variant", "aero"), overrides)
        fields = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise AircraftError(
                f"unknown vehicle parameter(s) {unknown}; expected variant or any of "
                f"{sorted(fields)}"
            )
        return base._replaced(overrides)

    def _variant(self, variant: Any, overrides: dict[str, Any]) -> Vehicle:
        if variant not in VARIANTS:
            raise AircraftError(f"variant must be one of {VARIANTS}, got {variant!r}", "variant")
        if variant == "aero":
            return self
        clash = sorted(set(overrides) & set(AERO_FIELDS))
        if clash:
            raise AircraftError(f"variant 'paper' is Table 1 alone and takes no {clash}",
                                "variant")
        return self.paper_variant()

    def _replaced(self, overrides: dict[str, Any]) -> Vehicle:
        cleaned: dict[str, Any] = {}
        for name, value in overrides.items():
            if isinstance(getattr(self, name), tuple):
                if isinstance(value, (int, float)):
                    value = (float(value),) * 3
                if not (isinstance(value, (list, tuple)) and len(value) == 3):
                    raise AircraftError(f"{name} must be a number or a list of 3 numbers")
                cleaned[name] = tuple(float(v) for v in value)
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise AircraftError(f"{name} must be a number, got {value!r}")
                cleaned[name] = float(value)
        return dataclasses.replace(self, **cleaned)


# -- the parser ---------------------------------------------------------------------------


def _value(data: dict[str, Any], k: _Key, where: str) -> float | tuple[float, ...]:
    """The number (or list of 3) under `k`, as floats; `where` names the file and key."""

    def number(value: Any, label: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise AircraftError(f"{label} must be a number, got {value!r}", k.field)
        return float(value)

    value = data[k.key]
    if not k.triple:
        return number(value, where)
    if not (isinstance(value, list) and len(value) == 3):
        raise AircraftError(f"{where} must be a list of 3 numbers, got {value!r}", k.field)
    return tuple(number(v, f"{where}[{i}]") for i, v in enumerate(value))


def _tables(data: dict[str, Any], path: Path) -> dict[str, dict[str, Any]]:
    """The tables of `data` with optional ones filled in; unknown tables or keys raise."""
    keys: dict[str, set[str]] = {}
    for k in _SCHEMA:
        keys.setdefault(k.table, set()).add(k.key)
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise AircraftError(f"{path}: unknown table(s) {unknown}; expected {sorted(keys)}")
    tables: dict[str, dict[str, Any]] = {}
    for table, names in keys.items():
        given = data.get(table)
        if given is None and table in _OPTIONAL:
            given = {}
        if given is None:
            raise AircraftError(f"{path}: missing table [{table}]")
        if not isinstance(given, dict):
            raise AircraftError(f"{path}: [{table}] must be a table, got {given!r}")
        extra = sorted(set(given) - names)
        if extra:
            raise AircraftError(
                f"{path}: [{table}] has unknown key(s) {extra}; expected {sorted(names)}")
        tables[table] = {**_OPTIONAL.get(table, {}), **given}
    return tables


def parse_params(path: Path) -> Vehicle:
    """Read and validate the params.toml at `path`; every error names the file and key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"vehicle parameter file not found: {path}")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise AircraftError(f"{path}: not valid TOML: {exc}") from None
    tables = _tables(data, path)
    values: dict[str, Any] = {}
    for k in _SCHEMA:
        if k.key not in tables[k.table]:
            raise AircraftError(f"{path}: [{k.table}] {k.key} is missing", k.field)
        values[k.field] = _value(tables[k.table], k, f"{path}: [{k.table}] {k.key}")
    try:
        return Vehicle(**values)
    except AircraftError as exc:  # name the key in the file, not only the field
        k = next(k for k in _SCHEMA if k.field == exc.field)
        raise AircraftError(f"{path}: [{k.table}] {k.key}: {exc}", exc.field) from None
