"""CSV rows of floats, exact and fast: the number format of the logs and of timeseries.csv.

Every number is written as the shortest decimal that reads back as the same double: the
digits of Python's repr, with the exponent spelled as JSON spells it (1e-7 for repr's 1e-07,
1e+16 as repr has it) and small numbers in fixed point (0.00001 for repr's 1e-05). A
correctly rounding parser, such as Python's float() or numpy's, reads the text back bit for
bit (tests/test_csvfloats.py).

orjson formats a row of 60 floats in about 1.4 µs where "%r" % row takes about 22 µs on this
machine, and both flight processes write a row per control tick (BENCHMARKS.md). JSON has no
spelling for NaN and the infinities: a row holding one, or anything that is not a number, is
written field by field instead, with repr's nan, inf and -inf. The logs are read back
column-wise by fosmc_link.experiment.log_read.
"""

from __future__ import annotations

import io
import math
import numbers
from collections.abc import Sequence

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
