"""The logs' number format: exact, the digits of repr, and every bad table named."""

import csv
import io
import math
from decimal import Decimal

import numpy as np
import pytest

from fosmc_link.experiment.log_read import read_series
from fosmc_link.experiment.result import FlightResult
from fosmc_link.protocol.csvfloats import CsvError, format_row, minimal, quoted
from fosmc_link.protocol.logs import BRIDGE_NUMBER_COLUMNS, BRIDGE_TEXT_COLUMNS, SERIES
from sitl.bridge_log import BridgeLog


def parse_rows(lines, width, tmp_path, name="x.csv"):
    """The (rows, width) table of `lines` written as a log and read back by the report's
    reader (experiment.log_read)."""
    path = tmp_path / name
    path.write_bytes(",".join(f"c[{i}]" for i in range(width)).encode() + b"\n"
                     + b"".join(line + b"\n" for line in lines))
    return read_series(path, {"c": width}).data["c"]


def random_doubles(n: int, seed: int = 7) -> list[float]:
    """Doubles from random bit patterns (every exponent), plus the awkward ones."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64)
    values = [v for v in bits.view(np.float64).tolist() if math.isfinite(v)]
    return values + [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
                     1e-5, 1e-7, 1e16, 1e22, 0.1, 10.004, 123456789012345680.0, 1.0]


def bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def test_every_double_reads_back_bit_for_bit_with_the_digits_of_repr(tmp_path):
    values = random_doubles(60_000)
    width = 60
    values = values[:len(values) // width * width]
    rows = [values[i:i + width] for i in range(0, len(values), width)]
    lines = [format_row(r) for r in rows]
    np.testing.assert_array_equal(bits(parse_rows(lines, width, tmp_path)), bits(rows))
    for line, row in zip(lines[:200], rows[:200], strict=True):
        fields = line.split(b",")
        assert [float(f) for f in fields] == row  # any float parser: Python's here
        assert all(Decimal(f.decode()) == Decimal(repr(v)) for f, v in zip(fields, row,
                                                                             strict=True))
    assert format_row((1e-7, 1e-5, 0.1, -0.0)) == b"1e-7,0.00001,0.1,-0.0"


def test_non_finite_values_are_written_as_repr_writes_them(tmp_path):
    row = (1.5, math.nan, math.inf, -math.inf, -0.0, 1e-7)
    line = format_row(row)
    assert line == b"1.5,nan,inf,-inf,-0.0,1e-7"
    back = parse_rows([format_row((0.25,) * 6), line], 6, tmp_path)
    assert back[0].tolist() == [0.25] * 6
    assert back[1, 0] == 1.5 and math.isnan(back[1, 1]) and back[1, 2] == math.inf
    assert back[1, 3] == -math.inf and math.copysign(1.0, back[1, 4]) == -1.0


def test_numpy_scalars_and_flags_are_numbers_and_text_is_refused():
    assert format_row((np.float64(0.5), np.float32(0.25), np.int64(3), 2)) == b"0.5,0.25,3.0,2"
    assert format_row((True, False, 1.0)) == b"1.0,0.0,1.0"
    with pytest.raises(TypeError, match="real number"):
        format_row((1.0, "2.0"))


def test_a_table_that_is_not_one_names_the_file_and_the_field(tmp_path):
    good = format_row((1.0, 2.0, 3.0))
    with pytest.raises(CsvError, match=r"x.csv: .*Expected 3 columns, got 2: 1.0,2.0"):
        parse_rows([good, b"1.0,2.0"], 3, tmp_path)
    with pytest.raises(CsvError, match=r"y.csv: .*invalid value 'abc'"):
        parse_rows([b"1.0,abc,3.0", good], 3, tmp_path, "y.csv")
    assert parse_rows([], 4, tmp_path).shape == (0, 4)
    with pytest.raises(CsvError, match=r"x.csv has no column d"):
        read_series(tmp_path / "x.csv", {"d": 1})


def test_a_log_read_back_keeps_its_text_and_leaves_a_cut_row_out(tmp_path):
    path = tmp_path / "log.csv"
    texts = [["", ""], ['motor 1 "loss", 40%', "set FLT_INJ_M1"], ["a;b", ""]]
    rows = [(0.0, 1.5), (0.004, math.nan), (0.008, -2.0)]
    body = b"".join(format_row(r) + b"," + quoted(t[0]) + b"," + quoted(t[1]) + b"\n"
                    for r, t in zip(rows, texts, strict=True))
    path.write_bytes(b"t_s,x,faults,event\n" + body + b"0.012,3.")  # killed mid-row
    log = read_series(path, {"t_s": 1, "x": 1}, ("faults", "event"))
    assert log.header == ["t_s", "x", "faults", "event"]
    assert log.rows == 3 and log.data["x"][[0, 2]].tolist() == [1.5, -2.0]
    assert math.isnan(log.data["x"][1])
    assert [list(t) for t in zip(log.texts["faults"], log.texts["event"], strict=True)] == texts
    path.write_bytes(b"")
    with pytest.raises(CsvError, match="is empty"):
        read_series(path, {"t_s": 1})
    path.write_bytes(b"t_s,x,faults,event")
    with pytest.raises(CsvError, match="no complete header line"):
        read_series(path, {"t_s": 1})
    path.write_bytes(b"t_s,x,faults,event\n0.0,1.0\n")
    with pytest.raises(CsvError, match="Expected 4 columns, got 2"):
        read_series(path, {"t_s": 1}, ("faults",))


def test_minimal_quoting_is_the_csv_modules():
    for text in ["", "motor_loss", "a;b", "a,b", 'say "hi"', "two\nlines"]:
        out = io.StringIO()
        csv.writer(out, lineterminator="\n").writerow(["x", text])
        assert b"x," + minimal(text) + b"\n" == out.getvalue().encode(), text


def test_the_bridge_log_round_trips_through_the_merge_reader(tmp_path):
    fh = io.BytesIO()
    log = BridgeLog(fh)
    rng = np.random.default_rng(3)
    states = [tuple(rng.normal(size=30).tolist()) for _ in range(3)]
    ticks = [((0.5,) * 4, (0.1, 0.0, 0.0, 0.0), (0.0,) * 6, 0.0, []),
             ((0.5,) * 4, (0.2, 0.0, 0.0, 0.0), (1e-9,) * 6, 1.0, ["thrust_loss:1", "wind"]),
             ((0.5,) * 4, (0.3, 0.0, 0.0, 0.0), (0.0,) * 6, 0.0, [])]
    events = ["", "", 'param "FLT_INJ_M1", set']
    for s, t, e in zip(states, ticks, events, strict=True):
        log.write(s, (0.25, 0.25, 0.25, 0.25), t, True, False, e)
    path = tmp_path / "bridge.csv"
    path.write_bytes(fh.getvalue())
    log = read_series(path, BRIDGE_NUMBER_COLUMNS, BRIDGE_TEXT_COLUMNS)
    assert log.header == BridgeLog.COLUMNS
    assert tuple(log.header[-len(BRIDGE_TEXT_COLUMNS):]) == BRIDGE_TEXT_COLUMNS
    assert log.texts["active_faults"] == ["", "thrust_loss:1;wind", ""]
    assert log.texts["event"] == ["", "", events[2]]
    assert log.data["t_s"].tolist() == [s[0] for s in states]
    assert log.data["dist_true"][1, 0] == 1e-9
    assert log.data["armed"].tolist() == [1.0, 1.0, 1.0]


def test_timeseries_csv_holds_every_number_exactly(tmp_path):
    n = 50
    rng = np.random.default_rng(11)
    data = {k: rng.normal(size=(n, w)) * 10.0 ** rng.integers(-12, 6) if w > 1
            else rng.normal(size=n) for k, w in SERIES.items()}
    data["t_s"] = np.arange(n) * 0.004
    data["s"][3, 1] = math.nan
    faults = ["", "thrust_loss:1"] + ["wind, gust"] * (n - 2)
    FlightResult(data=data, meta={}, active_faults=faults).write_csv(tmp_path / "t.csv")
    with (tmp_path / "t.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == FlightResult(data=data, meta={}, active_faults=[]).csv_header()
    table = np.array([r[:-1] for r in rows[1:]], dtype=float)  # numpy's parser this time
    want = np.hstack([data[k].reshape(n, -1) for k in SERIES])
    np.testing.assert_array_equal(bits(table), bits(want))
    assert [r[-1] for r in rows[1:]] == faults



def test_a_log_opened_as_text_is_refused_at_once(tmp_path):
    from fosmc_link.offboard import Offboard

    with (tmp_path / "log.csv").open("w") as fh:
        with pytest.raises(TypeError, match="open it with 'wb'"):
            BridgeLog(fh)
        with pytest.raises(TypeError, match="open it with 'wb'"):
            Offboard(None, None, None, fh)  # type: ignore[arg-type]
