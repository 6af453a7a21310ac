"""The flight's CSV logs read column-wise into numpy (controller.csv, bridge.csv,
timeseries.csv), for the merge and the report.

pyarrow's CSV reader parses the file a block at a time, each number correctly rounded, so
the doubles come back bit for bit as protocol.csvfloats wrote them (nan, inf and -inf
included); each block's columns are copied into arrays made once for the whole file, one
per series, and the block is freed. A 30-minute flight's full-rate timeseries.csv
(450,000 rows, 230 MB) is then held as its 210 MB of doubles and little more, where rows
of Python floats took some GB. A last line without its newline was cut short by a process
that died while writing it, and is left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fosmc_link.protocol.csvfloats import CsvError
from fosmc_link.protocol.logs import column_names

#: bytes pyarrow parses at a time (about 1,000 rows of timeseries.csv): what the reader holds
#: besides the arrays; 8 MB blocks cost 40 MB more RSS and were no faster here
BLOCK_BYTES = 1 << 20
_READ_BYTES = 1 << 20


@dataclass
class LogColumns:
    """A log's header, its row count, its series (name -> array of (rows,) or (rows, width))
    and its text columns (name -> one str per row)."""

    header: list[str]
    rows: int
    data: dict[str, np.ndarray]
    texts: dict[str, list[str]]


def _layout(path: Path) -> tuple[list[str], int, int]:
    """The header, the byte length up to the last newline, and the number of lines after
    the header that end with one."""
    with path.open("rb") as fh:
        first = fh.readline()
        if not first:
            raise CsvError(f"{path} is empty")
        if not first.endswith(b"\n"):
            raise CsvError(f"{path} has no complete header line")
        lines, end, offset = 0, len(first), len(first)
        while chunk := fh.read(_READ_BYTES):
            n = chunk.count(b"\n")
            if n:
                lines += n
                end = offset + chunk.rindex(b"\n") + 1
            offset += len(chunk)
    return first.decode().rstrip("\n").split(","), end, lines


def _values(col: object, dtype: type) -> np.ndarray:
    """The values of a pyarrow array without nulls, as a numpy view of its buffer
    (Array.to_numpy's view held on to some 2 MB a column per block here)."""
    return np.frombuffer(col.buffers()[1], dtype=dtype, count=len(col),  # type: ignore[attr-defined]
                         offset=col.offset * np.dtype(dtype).itemsize)  # type: ignore[attr-defined]


def read_series(path: Path | str, series: dict[str, int],
                text: Sequence[str] = ()) -> LogColumns:
    """The columns of `series` (a schema of protocol.logs: name -> width) and the text
    columns `text` of the CSV log at `path`; CsvError naming the file for a missing column
    or a field that is not a number."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    path = Path(path)
    header, end, lines = _layout(path)
    names = column_names(series)
    for name in (*names, *text):
        if name not in header:
            raise CsvError(f"{path} has no column {name}")
    data = {k: np.empty((lines, w) if w > 1 else lines) for k, w in series.items()}
    where = [(data[k], None if w == 1 else i) for k, w in series.items() for i in range(w)]
    texts: dict[str, list[str]] = {t: [] for t in text}
    types = {n: pa.float64() for n in names} | {t: pa.dictionary(pa.int32(), pa.string())
                                                 for t in text}
    pool = pa.system_memory_pool()  # freed blocks go back to the system
    row = 0
    try:
        with pa.OSFile(str(path)) as raw:
            reader = pacsv.open_csv(
                raw.get_stream(0, end), memory_pool=pool,
                read_options=pacsv.ReadOptions(block_size=BLOCK_BYTES),
                convert_options=pacsv.ConvertOptions(
                    column_types=types, include_columns=[*names, *text], null_values=[],
                    strings_can_be_null=False, quoted_strings_can_be_null=False))
            for batch in reader:
                m = batch.num_rows
                for j, (arr, i) in enumerate(where):
                    values = _values(batch.column(j), np.float64)
                    if i is None:
                        arr[row:row + m] = values
                    else:
                        arr[row:row + m, i] = values
                for j, t in enumerate(text, start=len(where)):
                    col = batch.column(j)
                    words = col.dictionary.to_pylist()
                    texts[t] += [words[k] for k in _values(col.indices, np.int32).tolist()]
                row += m
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise CsvError(f"{path}: {exc}") from None
    if row != lines:  # a quoted newline in a text field: fewer rows than lines
        data = {k: np.ascontiguousarray(v[:row]) for k, v in data.items()}
    return LogColumns(header, row, data, texts)
