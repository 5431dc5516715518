"""``signals.csv`` and ``telecosim csv``: a header quoted per RFC 4180, and another tool's Arrow stream refused
with a message naming the file and what was expected (exit 2, nothing written)."""
import csv
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from telecosim.orchestrator.core import recorder as R

NAMES = ["time", "m[1,2]", 'say "hi"', "plain.x[3]"]


def bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def table(n=5):
    return np.arange(n * len(NAMES), dtype=float).reshape(n, len(NAMES)) / 7.0


def test_a_header_with_commas_and_quotes_is_quoted_and_read_back(tmp_path):
    data = table()
    path = R.write_recording(tmp_path, NAMES, data, "csv")
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == 'time,"m[1,2]","say ""hi""",plain.x[3]'
    rows = list(csv.reader(text.splitlines()))
    assert rows[0] == NAMES and all(len(r) == len(NAMES) for r in rows), "every line has as many fields as names"
    columns, back = R.load_signals(tmp_path)
    assert columns == NAMES and np.array_equal(bits(back), bits(data))


def test_plain_names_are_written_as_before(tmp_path):
    path = R.write_recording(tmp_path, ["time", "a.b[1]"], table()[:, :2], "csv")
    assert path.read_text(encoding="utf-8").splitlines()[0] == "time,a.b[1]"


def test_the_csv_of_an_arrow_recording_keeps_the_columns_apart(tmp_path):
    data = table()
    R.write_recording(tmp_path, NAMES, data, "arrow")
    out = R.export_csv(tmp_path)
    columns, back = R.read_csv(out)
    assert columns == NAMES and np.array_equal(bits(back), bits(data))


def write_stream(path, tbl):
    with pa.OSFile(str(path), "wb") as f, pa.ipc.new_stream(f, tbl.schema) as writer:
        writer.write_table(tbl)


def telecosim_csv(run_dir):
    return subprocess.run([sys.executable, "-m", "telecosim.orchestrator.front.cli", "csv", str(run_dir)], capture_output=True,
                          text=True, timeout=120, encoding="utf-8")


@pytest.mark.parametrize("columns, what", [
    ({"time": [0.0, 1.0], "label": ["a", "b"]}, "'label' is of Arrow type string"),
    ({"time": [0.0, 1.0], "count": pa.array([1, None])}, "'count' has 1 missing values"),
])
def test_another_tools_stream_is_refused_naming_the_file_and_what_was_expected(tmp_path, columns, what):
    run_dir = tmp_path / "other"
    run_dir.mkdir()
    write_stream(run_dir / "signals.arrows", pa.table(columns))
    done = telecosim_csv(run_dir)
    assert done.returncode == 2, done
    assert str(run_dir / "signals.arrows") in done.stderr and what in done.stderr
    assert "expected a recording: an Arrow IPC stream of numeric columns" in done.stderr
    assert "zero_copy" not in done.stderr and "Traceback" not in done.stderr
    assert not (run_dir / "signals.csv").exists()


def test_an_arrow_file_instead_of_a_stream_is_named_as_such(tmp_path):
    tbl = pa.table({"time": [0.0, 1.0]})
    with pa.OSFile(str(tmp_path / "signals.arrows"), "wb") as f, pa.ipc.new_file(f, tbl.schema) as writer:
        writer.write_table(tbl)
    with pytest.raises(ValueError, match="an Arrow IPC file .*the stream format"):
        R.load_signals(tmp_path)


def test_a_numeric_stream_of_another_tool_converts(tmp_path):
    write_stream(tmp_path / "signals.arrows", pa.table({"time": [0.0, 0.5], "n": pa.array([3, 4], pa.int32()),
                                                         "x": pa.array([1.5, 2.5], pa.float32())}))
    columns, data = R.read_csv(R.export_csv(tmp_path))
    assert columns == ["time", "n", "x"] and data.tolist() == [[0.0, 3.0, 1.5], [0.5, 4.0, 2.5]]
