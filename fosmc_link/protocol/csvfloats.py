"""CSV rows of floats, exact and fast: the number format of the logs and of timeseries.csv.

Every number is written as the shortest decimal that reads back as the same double: the
digits of Python's repr, with the exponent spelled as JSON spells it (1e-7 for repr's 1e-07,
1e+16 as repr has it) and small numbers in fixed point (0.00001 for repr's 1e-05). A
correctly rounding parser, such as Python's float() or numpy's, reads the text back bit for
bit (tests/test_csvfloats.py).

orjson formats a row of 60 floats in about 1.4 µs where "%r" % row takes about 22 µs on this
machine, and both flight processes write a row per control tick (BENCHMARKS.md). JSON has no
spelling for NaN and the infinities: a row holding one, or anything that is not a number, is
written field by field instead, with repr's nan, inf and -inf.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import orjson

_dumps = orjson.dumps
_NUMBER_BYTES = b"0123456789.-+e,[]"  # all orjson writes for an array of finite floats


class CsvError(ValueError):
    """A log that cannot be read back as the table it should be; the message says where."""


def require_binary(fh: object, whose: str) -> None:
    """TypeError unless `fh` (a log file, or None) takes bytes: the rows are bytes, and a
    text file would fail on the first row, mid-flight."""
    if isinstance(fh, io.TextIOBase):
        raise TypeError(f"{whose} log takes bytes: open it with 'wb'")


def format_row(values: Sequence[float]) -> bytes:
    """`values` as the fields of one CSV line, without its newline."""
    text = _dumps(values, default=float)  # numpy scalars that are not floats: float()
    if text.translate(None, _NUMBER_BYTES):  # null (NaN, inf), true, a string, ...
        return b",".join(map(_field, values))
    return text[1:-1]


def _field(value: object) -> bytes:
    if not isinstance(value, numbers.Real):  # a bool is an int, so it passes as 0 or 1
        raise TypeError(f"a CSV number must be a real number, not {value!r}")
    x = float(value)
    return _dumps(x) if math.isfinite(x) else repr(x).encode()


def quoted(text: str) -> bytes:
    """`text` as one CSV field, always quoted (a quote inside is doubled)."""
    return b'"' + text.replace('"', '""').encode() + b'"'


def minimal(text: str) -> bytes:
    """`text` as one CSV field, quoted only when it must be (csv.QUOTE_MINIMAL's rule)."""
    if any(c in text for c in ',"\r\n'):
        return quoted(text)
    return text.encode()


#: lines per orjson call: a long flight's log parses in pieces, which is faster than one call
#: (2.5 s against 6.3 s for 450,000 rows here) and never holds the whole table as lists
CHUNK_LINES = 5_000


def parse_rows(lines: Sequence[bytes], width: int, where: str = "log",
               first_line: int = 2) -> np.ndarray:
    """The (len(lines), width) float64 table of lines written by `format_row`.

    orjson parses the lines a chunk at a time; a chunk it cannot take (NaN or inf in some
    row, or a malformed line) is parsed line by line, which names the first bad line."""
    table = np.empty((len(lines), width))
    for start in range(0, len(lines), CHUNK_LINES):
        chunk = lines[start:start + CHUNK_LINES]
        try:
            rows = orjson.loads(b"[[" + b"],[".join(chunk) + b"]]")
            table[start:start + len(chunk)] = rows
            if all(len(row) == width for row in rows):
                continue
        except (orjson.JSONDecodeError, ValueError, TypeError):
            pass
        table[start:start + len(chunk)] = [
            _parse_line(line, width, where, first_line + start + i)
            for i, line in enumerate(chunk)]
    return table


def _parse_line(line: bytes, width: int, where: str, number: int) -> list[float]:
    fields = line.split(b",")
    if len(fields) != width:
        raise CsvError(f"{where}, line {number}: {len(fields)} numbers, expected {width}")
    try:
        return [float(f) for f in fields]
    except ValueError:
        bad = next(f for f in fields if not _is_float(f))
        raise CsvError(f"{where}, line {number}: {bad.decode(errors='replace')!r} is not a "
                       "number") from None


def _is_float(field: bytes) -> bool:
    try:
        float(field)
    except ValueError:
        return False
    return True


def read_log(path: Path, text_columns: int = 0) -> tuple[list[str], np.ndarray,
                                                        list[list[str]]]:
    """A log written with `format_row`: its header, its numbers, and its text columns (rows
    with the same texts share one list: read them, do not change them).

    The last `text_columns` columns are text, each written with `quoted`, after the numbers.
    A last line without its newline was cut short by a process that died while writing it,
    and is left out."""
    data = path.read_bytes()
    if not data:
        raise CsvError(f"{path} is empty")
    lines = data.split(b"\n")
    lines.pop()  # after the last newline: empty, or a row cut short
    if not lines:
        raise CsvError(f"{path} has no complete header line")
    header = lines[0].decode().split(",")
    body = lines[1:]
    width = len(header) - text_columns
    texts: list[list[str]] = []
    if text_columns:
        parsed: dict[bytes, list[str]] = {}  # a log's texts repeat from tick to tick
        numbers_part: list[bytes] = []
        for i, line in enumerate(body):
            head, sep, tail = line.partition(b',"')
            if not sep:
                raise CsvError(f"{path}, line {i + 2}: no text columns")
            numbers_part.append(head)
            fields = parsed.get(tail)
            if fields is None:
                fields = parsed[tail] = next(csv.reader(['"' + tail.decode()]))
                if len(fields) != text_columns:
                    raise CsvError(f"{path}, line {i + 2}: {len(fields)} text fields, "
                                   f"expected {text_columns}")
            texts.append(fields)
        body = numbers_part
    return header, parse_rows(body, width, str(path)), texts
