"""A campaign's table on disk: a journal of finished flights, merged at the end.

    DIR/flown.jsonl        one JSON line per finished flight, appended as the flight ends
    DIR/results.parquet    every row, sorted by index (the table and the journal merged)

A line is written whole and flushed at once; a kill can only cut the last line short, and
a rerun skips that line (its flight is flown again). A rerun reads results.parquet and the
journal and flies only the rows missing from both. JSON keeps every float exactly (its
shortest repr; NaN and infinities as Python writes them), so a row read back is the row.
One appended line costs the client a few microseconds where a Parquet file per flight
cost milliseconds, and a campaign of 10,000 flights is one file, not 10,000.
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
JOURNAL = "flown.jsonl"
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


class Journal:
    """DIR/flown.jsonl, open for appending: one line per finished flight."""

    def __init__(self, out_dir: Path) -> None:
        self.path = out_dir / JOURNAL
        self._file = self.path.open("a+b")
        self._drop_a_cut_line()

    def _drop_a_cut_line(self) -> None:
        """A last line a kill cut short is cut off, so that new lines start on their own."""
        self._file.seek(0)
        text = self._file.read()
        if text and not text.endswith(b"\n"):
            self._file.truncate(text.rfind(b"\n") + 1)  # 0 when the only line is cut

    def append(self, row: dict[str, Any]) -> None:
        self._file.write((json.dumps(row, separators=(",", ":")) + "\n").encode())
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _journal_rows(path: Path) -> list[dict[str, Any]]:
    """The journal's whole lines; a last line cut short by a kill is left out."""
    if not path.is_file():
        return []
    lines = path.read_text(encoding="utf-8").split("\n")
    rows = []
    for n, line in enumerate(lines, 1):
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if n == len(lines):  # the last line, with no newline: the write a kill cut
                break
            raise CampaignError(f"{path}:{n}: not a journal line (delete the file to fly "
                                "its rows again)") from None
    return rows


def _table_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowInvalid) as exc:
        raise CampaignError(f"{path}: not a readable Parquet file ({exc}); delete it to "
                            "fly its rows again") from None


def finished_rows(out_dir: Path, campaign: Campaign) -> dict[int, dict[str, Any]]:
    """The rows already in DIR, by index; CampaignError if DIR holds another campaign's."""
    ids = {p.index: p.flight_id for p in campaign.plans}
    rows: dict[int, dict[str, Any]] = {}
    for path, found in ((out_dir / TABLE, _table_rows(out_dir / TABLE)),
                        (out_dir / JOURNAL, _journal_rows(out_dir / JOURNAL))):
        for row in found:
            if ids.get(row["index"]) != row["flight_id"]:
                raise CampaignError(
                    f"{out_dir} holds flights of another campaign ({path.name}: row "
                    f"{row['index']} is flight {row['flight_id']}, this campaign's is "
                    f"{ids.get(row['index'])}); choose another --out")
            rows[row["index"]] = {k: v for k, v in row.items() if v is not None or k in ROW_KEYS}
    return rows


def merge(out_dir: Path, campaign: Campaign) -> tuple[Path, dict[int, dict[str, Any]]]:
    """results.parquet from every finished row, and those rows by index; the journal is
    then deleted."""
    rows = finished_rows(out_dir, campaign)
    path = out_dir / TABLE
    write_atomic(to_table(list(rows.values()), list(campaign.axes)), path)
    (out_dir / JOURNAL).unlink(missing_ok=True)
    return path, rows


def read_rows(path: Path) -> list[dict[str, Any]]:
    """A campaign table's rows, sorted by index (for tests and scripts without pandas)."""
    return sorted(pq.read_table(path).to_pylist(), key=lambda r: r["index"])
