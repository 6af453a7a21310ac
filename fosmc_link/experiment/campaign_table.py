"""A campaign's table on disk: one Parquet part per finished flight, merged at the end.

    DIR/parts/000012-<flight id>.parquet    one finished row, written as the flight ends
    DIR/results.parquet                     every row, sorted by index (the parts merged)

A part is written to a temporary name and renamed, so a kill leaves whole parts only;
a rerun reads results.parquet and the parts and flies only the rows missing from both.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from fosmc_link.experiment.campaign_flight import ROW_KEYS
from fosmc_link.experiment.campaign_spec import Campaign, CampaignError

TABLE = "results.parquet"
PARTS = "parts"
AXES_META = "fosmc_link.campaign.axes"  # the table's axis columns, in its Parquet metadata


def _column(values: list[Any]) -> pa.Array:
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds: each value as JSON text
        return pa.array([None if v is None else json.dumps(v) for v in values], pa.string())


def to_table(rows: list[dict[str, Any]], axis_keys: list[str]) -> pa.Table:
    """Rows as one table: index and id, the axes, the outcome, then the metrics by name."""
    rows = sorted(rows, key=lambda r: r["index"])
    names: dict[str, None] = dict.fromkeys([*ROW_KEYS[:2], *axis_keys, *ROW_KEYS[2:]])
    metrics = sorted({k for r in rows for k in r} - set(names))
    names.update(dict.fromkeys(metrics))
    table = pa.table({k: _column([r.get(k) for r in rows]) for k in names})
    return table.replace_schema_metadata({AXES_META: json.dumps(axis_keys)})


def axis_keys_of(path: Path) -> list[str]:
    """The axis columns of a campaign table (its Parquet metadata)."""
    meta = pq.read_schema(path).metadata or {}
    return list(json.loads(meta.get(AXES_META.encode(), b"[]")))


def write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def write_part(out_dir: Path, row: dict[str, Any], axis_keys: list[str]) -> Path:
    parts = out_dir / PARTS
    parts.mkdir(parents=True, exist_ok=True)
    path = parts / f"{row['index']:06d}-{row['flight_id']}.parquet"
    write_atomic(to_table([row], axis_keys), path)
    return path


def finished_rows(out_dir: Path, campaign: Campaign) -> dict[int, dict[str, Any]]:
    """The rows already in DIR, by index; CampaignError if DIR holds another campaign's."""
    files = ([out_dir / TABLE] if (out_dir / TABLE).is_file() else []) + \
        sorted((out_dir / PARTS).glob("*.parquet"))
    ids = {p.index: p.flight_id for p in campaign.plans}
    rows: dict[int, dict[str, Any]] = {}
    for path in files:
        try:
            found = pq.read_table(path).to_pylist()
        except (OSError, pa.ArrowInvalid) as exc:
            raise CampaignError(f"{path}: not a readable Parquet file ({exc}); delete it to "
                                "fly its rows again") from None
        for row in found:
            if ids.get(row["index"]) != row["flight_id"]:
                raise CampaignError(
                    f"{out_dir} holds flights of another campaign ({path.name}: row "
                    f"{row['index']} is flight {row['flight_id']}, this campaign's is "
                    f"{ids.get(row['index'])}); choose another --out")
            rows[row["index"]] = {k: v for k, v in row.items() if v is not None or k in ROW_KEYS}
    return rows


def merge(out_dir: Path, campaign: Campaign) -> Path:
    """results.parquet from every finished row; the parts it holds are then deleted."""
    rows = finished_rows(out_dir, campaign)
    path = out_dir / TABLE
    write_atomic(to_table(list(rows.values()), list(campaign.axes)), path)
    for part in (out_dir / PARTS).glob("*.parquet"):
        part.unlink()
    return path


def read_rows(path: Path) -> list[dict[str, Any]]:
    """A campaign table's rows, sorted by index (for tests and scripts without pandas)."""
    return sorted(pq.read_table(path).to_pylist(), key=lambda r: r["index"])
