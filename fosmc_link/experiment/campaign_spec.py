"""A campaign file: a base mission and axes over its dotted keys, checked whole.

    mission = "hover-motor-loss"        # a shipped name, or a file relative to this one
    zip = [["faults[0].rho", "seed"]]   # optional: axes that advance together
    [set]                               # optional: changes every flight shares
    duration_s = 3.0
    [axes]                              # a full product, in the order written
    "faults[0].rho" = { start = 1.0, stop = 0.0, num = 5 }        # a grid (or step = ...)
    "faults[0].target" = ["motor1", "motor2", "motor3", "motor4"]  # a list
    "vehicle.mass_kg" = { uniform = [0.5, 0.7], n = 4, seed = 1 }  # seeded samples
    controller = ["fosmc:tuned", "smc", { kind = "pid" }]           # kind[:preset] or tables
    transport = ["in-process", "mavlink"]   # optional: each flight over its own link

`load_campaign` checks every combination through the typed mission spec
(`Mission.with_changes`) before anything flies: a bad file, key or value raises
CampaignError naming the campaign file and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fosmc_link.experiment.spec import (
    Mission,
    MissionError,
    load_mission,
    parse_controller,
    read_toml,
    shipped_or_file,
)

TOP_KEYS = {"name", "description", "mission", "transport", "zip", "set", "axes"}
TRANSPORTS = ("in-process", "mavlink")


class CampaignError(ValueError):
    """A campaign that cannot fly; the message names the file and the key."""


@dataclass(frozen=True)
class FlightPlan:
    """One flight of a campaign: its index in the product, the axis values as written
    (`values`), the checked mission as plain data, and an id from that mission."""

    index: int
    flight_id: str
    values: dict[str, Any]
    mission: dict[str, Any]
    source: str
    transport: str


@dataclass(frozen=True)
class Campaign:
    name: str
    source: str
    base: Mission
    axes: dict[str, list[Any]]
    plans: tuple[FlightPlan, ...]
    transport: str

    def __len__(self) -> int:
        return len(self.plans)


def _number(value: Any, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CampaignError(f"{where}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def _count(value: Any, where: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise CampaignError(f"{where}: '{key}' must be a whole number >= 1, got {value!r}")
    return value


def _grid(spec: dict[str, Any], where: str) -> list[float]:
    extra = sorted(set(spec) - {"start", "stop", "num", "step"})
    if extra or "start" not in spec or "stop" not in spec or ("num" in spec) == ("step" in spec):
        raise CampaignError(f"{where}: a grid takes start, stop and one of num or step, got "
                            f"{sorted(spec)}")
    start, stop = _number(spec["start"], where, "start"), _number(spec["stop"], where, "stop")
    if "num" in spec:
        values = np.linspace(start, stop, _count(spec["num"], where, "num"))
    else:
        step = _number(spec["step"], where, "step")
        if step == 0 or (stop - start) * step < 0:
            raise CampaignError(f"{where}: step {step:g} never goes from {start:g} to {stop:g}")
        values = start + step * np.arange(math.floor((stop - start) / step + 1e-9) + 1)
    return [round(float(v), 12) for v in values]


def _samples(spec: dict[str, Any], where: str) -> list[float]:
    kind = "uniform" if "uniform" in spec else "log_uniform"
    extra = sorted(set(spec) - {kind, "n", "seed"})
    if extra or "n" not in spec or "seed" not in spec:
        raise CampaignError(f"{where}: a sample takes {kind} = [low, high], n and seed, got "
                            f"{sorted(spec)}")
    bounds = spec[kind]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise CampaignError(f"{where}: '{kind}' must be [low, high], got {bounds!r}")
    low, high = (_number(b, where, kind) for b in bounds)
    if not low < high or (kind == "log_uniform" and low <= 0):
        raise CampaignError(f"{where}: '{kind}' needs low < high" +
                            (" and low > 0" if kind == "log_uniform" else "") +
                            f", got {bounds!r}")
    seed = spec["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"{where}: 'seed' must be a whole number >= 0, got {seed!r}")
    u = np.random.default_rng(seed).random(_count(spec["n"], where, "n"))
    if kind == "uniform":
        values = low + (high - low) * u
    else:
        values = np.exp(math.log(low) + (math.log(high) - math.log(low)) * u)
    return [float(v) for v in values]


def axis_values(key: str, spec: Any, where: str) -> list[Any]:
    """An axis's values: a list as written, a grid, or seeded samples."""
    where = f"{where}: axis '{key}'"
    if isinstance(spec, list):
        if not spec:
            raise CampaignError(f"{where} is empty")
        return list(spec)
    if not isinstance(spec, dict):
        raise CampaignError(f"{where} must be a list, a grid {{start, stop, num|step}} or a "
                            f"sample {{uniform|log_uniform, n, seed}}, got {spec!r}")
    if "uniform" in spec or "log_uniform" in spec:
        return _samples(spec, where)
    return _grid(spec, where)


def change_value(key: str, value: Any) -> Any:
    """What `with_changes` gets for an axis value: a controller's "kind[:preset]" becomes
    its table; everything else goes as written."""
    if key == "controller" and isinstance(value, str):
        return parse_controller(value)
    return value


def label(value: Any) -> Any:
    """An axis value as the table holds it: a table as compact JSON, the rest as written."""
    return json.dumps(value, sort_keys=True, separators=(",", ":")) \
        if isinstance(value, dict) else value


def _groups(axes: dict[str, list[Any]], zipped: Any, where: str) -> list[list[str]]:
    """The product's factors: each zip group, then each axis in none, in file order."""
    if not isinstance(zipped, list) or not all(
            isinstance(g, list) and g and all(isinstance(k, str) for k in g) for g in zipped):
        raise CampaignError(f"{where}: 'zip' must be a list of lists of axis keys, "
                            f"got {zipped!r}")
    seen: set[str] = set()
    for group in zipped:
        for k in group:
            if k not in axes:
                raise CampaignError(f"{where}: zip names '{k}', which is not an axis")
            if k in seen:
                raise CampaignError(f"{where}: zip names '{k}' twice")
            seen.add(k)
        lengths = {len(axes[k]) for k in group}
        if len(lengths) > 1:
            raise CampaignError(f"{where}: zipped axes {group} must have equal lengths, got "
                                f"{[len(axes[k]) for k in group]}")
    factors: list[list[str]] = []
    for key in axes:
        group = next((g for g in zipped if key in g), None)
        if group is None:
            factors.append([key])
        elif key == next(k for k in axes if k in group):  # the group's first axis
            factors.append([k for k in axes if k in group])
    return factors


def combinations(axes: dict[str, list[Any]], factors: list[list[str]]) -> list[dict[str, Any]]:
    """Every flight's axis values, the last factor varying fastest."""
    rows: list[dict[str, Any]] = []
    ranges = [range(len(axes[f[0]])) for f in factors]
    for picks in itertools.product(*ranges):
        rows.append({k: axes[k][i] for f, i in zip(factors, picks, strict=True) for k in f})
    return rows


def flight_id(mission: dict[str, Any], transport: str) -> str:
    """A short hash of the mission as flown: the same flight has the same id in any run."""
    text = json.dumps({"mission": mission, "transport": transport}, sort_keys=True,
                      default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _base_mission(ref: Any, path: Path) -> Mission:
    if not isinstance(ref, str) or not ref:
        raise CampaignError(f"{path}: 'mission' must be a shipped name or a file path, "
                            f"got {ref!r}")
    local = path.parent / ref
    try:
        return load_mission(local if local.is_file() else ref)
    except MissionError as exc:
        raise CampaignError(f"{path}: key 'mission': {exc}") from None


def campaign_from_dict(data: dict[str, Any], path: Path,
                       transport: str | None = None) -> Campaign:
    """The one check of a campaign: its keys, every axis, and every flight's mission."""
    where = str(path)
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise CampaignError(f"{where}: key '{unknown[0]}' is unknown; a campaign takes "
                            f"{sorted(TOP_KEYS)}")
    if "mission" not in data:
        raise CampaignError(f"{where}: missing key 'mission'")
    base = _base_mission(data["mission"], path)
    transport_override = transport
    transport = transport or data.get("transport", "in-process")
    if transport not in TRANSPORTS:
        raise CampaignError(f"{where}: key 'transport' must be one of {TRANSPORTS}, "
                            f"got {transport!r}")
    fixed, raw_axes = data.get("set", {}), data.get("axes", {})
    for key, table in (("set", fixed), ("axes", raw_axes)):
        if not isinstance(table, dict):
            raise CampaignError(f"{where}: key '{key}' must be a table, got {table!r}")
    if not raw_axes:
        raise CampaignError(f"{where}: key 'axes' is missing or empty: a campaign needs one "
                            "axis at least")
    both = sorted(set(fixed) & set(raw_axes))
    if both:
        raise CampaignError(f"{where}: '{both[0]}' is both in [set] and in [axes]")
    axes = {k: axis_values(k, v, where) for k, v in raw_axes.items()}
    _check_transport_axis(axes, where, override=transport_override)
    try:
        base = base.with_changes({k: change_value(k, v) for k, v in fixed.items()})
    except MissionError as exc:
        raise CampaignError(f"{where}: [set]: {exc}") from None
    plans = []
    for i, values in enumerate(combinations(axes, _groups(axes, data.get("zip", []), where))):
        flown_over = values.get("transport", transport)
        try:
            m = base.with_changes({k: change_value(k, v) for k, v in values.items()
                                   if k != "transport"})
        except MissionError as exc:
            shown = ", ".join(f"{k} = {label(v)!r}" for k, v in values.items())
            raise CampaignError(f"{where}: axes ({shown}): {exc}") from None
        d = m.to_dict()
        plans.append(FlightPlan(i, flight_id(d, flown_over),
                                {k: label(v) for k, v in values.items()}, d, m.source,
                                flown_over))
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise CampaignError(f"{where}: key 'name' must be a non-empty string, got {name!r}")
    if "transport" in axes:
        transport = "+".join(dict.fromkeys(axes["transport"]))
    return Campaign(name, where, base, axes, tuple(plans), transport)


def _check_transport_axis(axes: dict[str, list[Any]], where: str, override: str | None) -> None:
    """`transport` as an axis: each flight over its own link (not a mission key)."""
    if "transport" not in axes:
        return
    if override:
        raise CampaignError(f"{where}: 'transport' is an axis of this campaign, so a "
                            f"transport of {override!r} for every flight cannot be applied")
    bad = [v for v in axes["transport"] if v not in TRANSPORTS]
    if bad:
        raise CampaignError(f"{where}: axis 'transport' takes {TRANSPORTS}, got {bad[0]!r}")


def load_campaign(path: str | Path, transport: str | None = None) -> Campaign:
    """A campaign file, or the name of a shipped one ('fault-envelope'), checked whole
    (every flight's mission) before anything flies."""
    p = shipped_or_file(path, "fosmc_campaigns", "campaign", CampaignError)
    try:
        data = read_toml(p)
    except MissionError as exc:
        raise CampaignError(str(exc)) from None
    return campaign_from_dict(data, p, transport)


