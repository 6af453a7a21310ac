"""One flight's record: time series, metrics, CSV, and the figures (fosmc_link.experiment.plots).

Frames: positions, velocities and angles are in the paper's frame (x north,
y west, z up); U in the paper's frame; motor commands per rotor (1 front, 2 right,
3 rear, 4 left). Each row is one control tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fosmc_link.protocol.csvfloats import CsvError, format_row, minimal
from fosmc_link.protocol.logs import SERIES, column_names

_ROW_WIDTH = sum(SERIES.values())


def consecutive_columns(schema: dict[str, int]) -> dict[str, list[int]]:
    """Each name's columns in a row that holds `schema`'s names in order, each `width` wide."""
    columns, at = {}, 0
    for name, width in schema.items():
        columns[name] = list(range(at, at + width))
        at += width
    return columns


#: SERIES' columns in a row of SERIES' floats in order (FlightRecorder's)
SERIES_COLUMNS = consecutive_columns(SERIES)
#: rows write_csv turns into Python floats at a time (a full-rate 30-minute flight's
#: 450,000 at once would take about 1 GB)
WRITE_ROWS = 10_000


@dataclass
class FlightRecorder:
    """Appends one row per control tick (SERIES' floats in order, each series spread into
    its values); `finish` builds the arrays once and freezes them into a `FlightResult`."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    active_faults: list[str] = field(default_factory=list)

    def append_row(self, row: tuple[float, ...]) -> None:
        """One tick's floats, in SERIES' order (sum(SERIES.values()) of them; a flag may be a
        bool: `finish` makes it 0.0 or 1.0)."""
        self.rows.append(row)

    def append(self, **values: Any) -> None:
        """One tick by series name (each a float or an array of its width): the row of
        `append_row`, built from the names."""
        if values.keys() != SERIES.keys():
            missing = sorted(SERIES.keys() - values.keys())
            extra = sorted(values.keys() - SERIES.keys())
            raise KeyError(f"recorder row: missing {missing}, unexpected {extra}")
        row: list[float] = []
        for k, width in SERIES.items():
            v = np.asarray(values[k], dtype=float)
            if v.size != width:
                raise ValueError(f"recorder row: {k} has {v.size} values, not {width}")
            row += v.reshape(width).tolist()
        self.rows.append(tuple(row))

    def finish(self, meta: dict[str, Any]) -> FlightResult:
        table = np.array(self.rows, dtype=float).reshape(len(self.rows), _ROW_WIDTH)
        return FlightResult(data=series_data(table, SERIES_COLUMNS), meta=dict(meta),
                            active_faults=list(self.active_faults))


def series_data(table: np.ndarray, columns: dict[str, list[int]]) -> dict[str, np.ndarray]:
    """SERIES' arrays, each its own contiguous copy of `table`'s `columns` (one row per tick;
    a series of width 1 as a vector)."""
    data = {}
    for name, cols in columns.items():
        block = table.take(cols, axis=1)  # a C-contiguous copy ([:, cols] is not)
        data[name] = block if len(cols) > 1 else block.reshape(len(table))
    return data


@dataclass
class FlightResult:
    data: dict[str, np.ndarray]
    meta: dict[str, Any]
    active_faults: list[str]

    def __getattr__(self, name: str) -> np.ndarray:
        data = self.__dict__.get("data", {})
        if name in data:
            return data[name]
        raise AttributeError(name)

    @property
    def position_error_m(self) -> np.ndarray:
        """3-D distance between the vehicle and the reference, per tick."""
        return np.linalg.norm(self.data["position_m"] - self.data["ref_position_m"], axis=1)

    def window(self, start_s: float = 0.0, end_s: float = math.inf) -> np.ndarray:
        t = self.data["t_s"]
        return (t >= start_s) & (t <= end_s)

    def rms_position_error_m(self, start_s: float = 0.0, end_s: float = math.inf) -> float:
        e = self.position_error_m[self.window(start_s, end_s)]
        return float(np.sqrt(np.mean(e**2))) if len(e) else math.nan

    def max_position_error_m(self, start_s: float = 0.0, end_s: float = math.inf) -> float:
        e = self.position_error_m[self.window(start_s, end_s)]
        return float(np.max(e)) if len(e) else math.nan

    def rms_attitude_error_rad(self, start_s: float = 0.0, end_s: float = math.inf) -> float:
        w = self.window(start_s, end_s)
        e = self.data["euler_rad"][w] - self.data["attitude_ref_rad"][w]
        e[:, 2] = np.remainder(e[:, 2] + math.pi, math.tau) - math.pi
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1)))) if len(e) else math.nan

    def chattering_index(self, start_s: float = 0.0, end_s: float = math.inf) -> dict[str, float]:
        """Total variation of each U_i per second: sum |U_i[k+1] - U_i[k]| / T.

        Units: N/s for U_1, N*m/s for U_2..U_4. Lower means smoother control."""
        w = self.window(start_s, end_s)
        u = self.data["u_achieved"][w]
        t = self.data["t_s"][w]
        if len(t) < 2:
            return {f"U{i + 1}": math.nan for i in range(4)}
        tv = np.sum(np.abs(np.diff(u, axis=0)), axis=0) / (t[-1] - t[0])
        return {f"U{i + 1}": float(v) for i, v in enumerate(tv)}

    def saturation_fraction(self) -> float:
        return float(np.mean(self.data["saturated"])) if len(self.data["saturated"]) else 0.0

    @property
    def altitude_error_m(self) -> np.ndarray:
        """|z - z_ref| per tick (m)."""
        return np.abs(self.data["position_m"][:, 2] - self.data["ref_position_m"][:, 2])

    def altitude_deviation_m(self, start_s: float = 0.0, end_s: float = math.inf) -> float:
        dz = self.altitude_error_m[self.window(start_s, end_s)]
        return float(np.max(dz)) if len(dz) else math.nan

    def metrics(self, settle_s: float = 5.0) -> dict[str, Any]:
        """Summary figures; tracking metrics from `settle_s` on (the paper's start has a
        1 m error by construction)."""
        t_end = float(self.data["t_s"][-1]) if len(self.data["t_s"]) else 0.0
        return {
            "rms_position_error_m": self.rms_position_error_m(settle_s),
            "max_position_error_m": self.max_position_error_m(settle_s),
            "rms_attitude_error_rad": self.rms_attitude_error_rad(settle_s),
            "chattering_index": self.chattering_index(settle_s),
            "saturation_fraction": self.saturation_fraction(),
            "final_fault_hat": self.data["fault_hat"][-1].tolist() if t_end else [],
            "final_fault_true": self.data["fault_true"][-1].tolist() if t_end else [],
            "final_dist_hat": self.data["dist_hat"][-1].tolist() if t_end else [],
            "final_dist_true": self.data["dist_true"][-1].tolist() if t_end else [],
            "metrics_window_s": [settle_s, t_end],
        }

    # -- files and tables ---------------------------------------------------------
    def csv_header(self) -> list[str]:
        return column_names(SERIES) + ["active_faults"]

    def to_pandas(self) -> Any:
        """The time series as a pandas DataFrame, one row per control tick, its columns
        those of timeseries.csv (pandas is the optional extra `fosmc-link[pandas]`)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas() needs pandas, an optional extra of fosmc-link: "
                              "pip install 'fosmc-link[pandas]'") from None
        n = len(self.data["t_s"])
        table = np.hstack([self.data[k].reshape(n, -1) for k in SERIES])
        frame = pd.DataFrame(table, columns=column_names(SERIES))
        faults = self.active_faults
        frame["active_faults"] = [faults[i] if i < len(faults) else "" for i in range(n)]
        return frame

    @classmethod
    def read_csv(cls, path: Path, meta: dict[str, Any]) -> FlightResult:
        """The FlightResult that `write_csv` wrote to `path` (every double back bit for
        bit), with `meta`; CsvError naming the file and line for a log it cannot read."""
        from fosmc_link.experiment.log_read import read_series

        path = Path(path)
        log = read_series(path, SERIES, ("active_faults",))  # column-wise, into numpy
        if log.header != [*column_names(SERIES), "active_faults"]:
            raise CsvError(f"{path}: not a timeseries.csv (its header is not "
                           "FlightResult.csv_header())")
        return cls(data=log.data, meta=dict(meta), active_faults=log.texts["active_faults"])

    def write_csv(self, path: Path) -> Path:
        """All series, one row per control tick; every number exact (protocol.csvfloats)."""
        path = Path(path)
        n = len(self.data["t_s"])
        faults = self.active_faults
        with path.open("wb") as fh:
            fh.write(",".join(self.csv_header()).encode() + b"\n")
            for start in range(0, n, WRITE_ROWS):  # a block of rows as floats at a time
                stop = min(n, start + WRITE_ROWS)
                table = np.hstack([self.data[k][start:stop].reshape(stop - start, -1)
                                   for k in SERIES]).tolist()
                fh.writelines(format_row(row) + b"," + minimal(
                    faults[i] if i < len(faults) else "") + b"\n"
                    for i, row in enumerate(table, start=start))
        return path
