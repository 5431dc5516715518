"""The recording (orchestrator/core/recorder.py): Arrow IPC by default, written off the stepping thread; CSV on
request and as an export. Same values bit for bit, same CSV bytes either way; failures and interrupts keep
a readable file; every reader takes both formats."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from telecosim.fmus.builder.native import build_native
from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.core import recorder as R
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.core.execution import run
from telecosim.orchestrator.core.observers import Observer
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory, run_to_folder

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    spec = load_spec(HERE.parent / "fixtures" / "units" / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


def probe_path(tmp_path, probe_fmu, duration=0.5, fail_at=-1.0) -> Path:
    """Two probes over a lossy, jittery link (so the net.* columns move), u(t) = t; a row every tick."""
    path = tmp_path / "probe.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: probe
        duration: {duration}
        base_step: 0.001
        seed: 3
        units:
          a: {{fmu: {probe_fmu}, step: 0.001, parameters: {{fail_at: {fail_at}}}}}
          b: {{fmu: {probe_fmu}, step: 0.002}}
        channels:
          link: {{delay: 0.004, jitter: 0.002, loss: {{model: bernoulli, p: 0.2}}}}
        connections: [{{from: a.y, to: b.u, channel: link}}]
        inputs:
          - to: a.u
            signal: {{type: table, times: [0.0, 10.0], values: [0.0, 10.0]}}
        record: {{every: 0.001}}
        """), encoding="utf-8")
    return path


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def awkward_table(rows=4321, seed=1):
    """float64 values a text format gets wrong if anything is off: -0, NaN, inf, subnormals, 1/3, huge."""
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((rows, 6)) * 10.0 ** rng.integers(-300, 300, (rows, 6))
    data[::7, 1] = -0.0
    data[::11, 2] = np.nan
    data[::13, 3] = np.inf
    data[::17, 3] = -np.inf
    data[::5, 4] = 5e-324
    data[:, 5] = np.arange(rows) / 3.0
    data[:, 0] = np.arange(rows) * 0.001
    return ["time", "a.x[1]", "a.x[2]", "b.y", "b.z", "net.l.age"], data


# ------------------------------------------------------------------ values and bytes

def test_an_arrow_table_reads_back_bit_for_bit_and_exports_the_csv_bytes(tmp_path):
    columns, data = awkward_table()
    (tmp_path / "arrow").mkdir()
    (tmp_path / "csv").mkdir()
    R.write_recording(tmp_path / "arrow", columns, data, "arrow", units={"time": "s", "b.y": "rad"})
    R.write_recording(tmp_path / "csv", columns, data, "csv")
    back_columns, back = R.load_signals(tmp_path / "arrow")
    assert back_columns == columns and back.shape == data.shape
    assert np.array_equal(bits(back), bits(data)), "every float64 bit pattern survives (-0, NaN, subnormals)"
    assert back.flags.c_contiguous
    exported = R.export_csv(tmp_path / "arrow", tmp_path / "export.csv")
    assert exported.read_bytes() == (tmp_path / "csv" / "signals.csv").read_bytes()
    schema = R.arrow_schema_of(tmp_path / "arrow" / R.ARROW_FILE)
    assert schema.field("b.y").metadata[b"unit"] == b"rad" and schema.field("time").metadata[b"unit"] == b"s"
    assert schema.field("a.x[1]").metadata[b"unit"] == b""
    assert (tmp_path / "arrow" / R.ARROW_FILE).stat().st_size < exported.stat().st_size


def test_a_stream_cut_anywhere_reads_back_its_whole_batches(tmp_path):
    """What a writer killed mid-write leaves: no end-of-stream marker, the last batch cut short."""
    columns, data = awkward_table(rows=3 * R.Recorder.CHUNK + 5)
    whole = R.write_recording(tmp_path, columns, data, "arrow").read_bytes()
    cut_file = tmp_path / "cut" / R.ARROW_FILE
    cut_file.parent.mkdir()
    rows_seen = set()
    for cut in np.linspace(len(whole) * 0.2, len(whole) - 9, 9).astype(int):   # 8 bytes: end of stream
        cut_file.write_bytes(whole[:cut])
        _, back = R.load_signals(cut_file.parent)
        assert back.shape[0] % R.Recorder.CHUNK == 0 and back.shape[0] < len(data)
        assert np.array_equal(bits(back), bits(data[:back.shape[0]]))
        rows_seen.add(back.shape[0])
    assert len(rows_seen) >= 3, "cuts in different batches keep different numbers of whole batches"


def test_a_run_recorded_either_way_holds_the_memory_values_and_the_same_csv(tmp_path, probe_fmu):
    scenario = load_scenario(probe_path(tmp_path, probe_fmu), build=False)
    memory = run_in_memory(scenario)
    for fmt in R.FORMATS:
        out = tmp_path / fmt
        out.mkdir()
        meta = run_to_folder(scenario, out, ["test"], plots=False, record_format=fmt)
        assert meta["completed"], meta["error"]
        assert meta["recording"]["format"] == fmt and (out / R.SIGNAL_FILES[fmt]).is_file()
        assert not (out / R.SIGNAL_FILES["csv" if fmt == "arrow" else "arrow"]).exists()
        columns, data = R.load_signals(out)
        assert columns == memory.columns and np.array_equal(bits(data), bits(memory.data)), fmt
    assert len(memory.data) == 501 and memory.data[:, memory.columns.index("net.link.b.u.count")].max() > 10
    R.export_csv(tmp_path / "arrow")
    assert (tmp_path / "arrow" / "signals.csv").read_bytes() == (tmp_path / "csv" / "signals.csv").read_bytes()
    assert R.load_signals(tmp_path / "arrow")[1].shape == memory.data.shape   # metadata.json still says arrow
    # the schema: names and units of the scenario's variables, of the links and of time
    schema = R.arrow_schema_of(tmp_path / "arrow" / R.ARROW_FILE)
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units["time"] == "s" and units["a.t_end"] == "s" and units["a.y"] == "1" and units["a.steps"] == ""
    assert units["net.link.b.u.age"] == "s" and units["net.link.b.u.count"] == "1"
    assert json.loads(schema.metadata[R.SCHEMA_KEY])["instant"] == "end_of_step"


def test_two_runs_write_the_same_arrow_bytes(tmp_path, probe_fmu):
    scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=2.5), build=False)
    files = []
    for name in ("one", "two"):
        (tmp_path / name).mkdir()
        assert run(scenario, [R.Recorder(tmp_path / name, scenario)])["completed"]
        files.append((tmp_path / name / R.ARROW_FILE).read_bytes())
    assert files[0] == files[1] and len(files[0]) > 1000


# ------------------------------------------------------------------ failures and interrupts

def failing_append(after):
    """An ArrowSink._append that fails (as a full disk does) from its ``after``-th block on."""
    real, calls = R.ArrowSink._append, []

    def append(sink, block):
        calls.append(len(block))
        if len(calls) > after:
            raise OSError(28, "No space left on device")
        real(sink, block)
    return append


def test_a_failing_writer_stops_the_run_and_keeps_the_batches_before(tmp_path, probe_fmu, monkeypatch):
    scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=10.0), build=False)
    monkeypatch.setattr(R.ArrowSink, "_append", failing_append(4))   # the empty first batch, then 3 of 100 rows
    summary = run(scenario, [R.Recorder(tmp_path, scenario, chunk=100)])
    assert not summary["completed"]
    assert "writing the results failed" in summary["error"] and R.ARROW_FILE in summary["error"]
    assert "No space left" in summary["error"]
    assert summary["simulated_time_s"] < 10.0, "the run stopped at the next write, not at its end"
    columns, data = R.load_signals(tmp_path)
    assert data.shape == (300, len(columns))
    memory = run_in_memory(load_scenario(probe_path(tmp_path, probe_fmu, duration=0.3), build=False))
    assert np.array_equal(bits(data), bits(memory.data[:300]))


@pytest.mark.parametrize("after", [0, 1], ids=["nothing", "the header only"])
def test_a_write_that_fails_at_the_end_fails_the_run(tmp_path, probe_fmu, monkeypatch, after):
    """All rows handed over at close (a short run, the native loop's one stretch): the failure is the run's."""
    scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=0.05), build=False)
    monkeypatch.setattr(R.ArrowSink, "_append", failing_append(after))
    recorder = R.Recorder(tmp_path / "direct", scenario)
    (tmp_path / "direct").mkdir()
    summary = run(scenario, [recorder])
    assert not summary["completed"] and "writing the results failed" in summary["error"]
    assert recorder.rows_written == 0, "once closed: the rows in the file"
    if after:
        assert R.load_signals(tmp_path / "direct")[1].shape[0] == 0
    (tmp_path / "folder").mkdir()
    meta = run_to_folder(scenario, tmp_path / "folder", ["test"])       # no analysis of rows that are not there
    assert not meta["completed"] and "writing the results failed" in meta["error"] and meta["plots"] == []


def test_a_full_disk_is_exit_1_with_the_file_named(tmp_path, probe_fmu, monkeypatch, capsys):
    path = probe_path(tmp_path, probe_fmu, duration=5.0)
    real_init = R.ArrowSink.__init__

    def to_dev_full(sink, file, *args):       # the path is set before the writer thread starts (no race)
        full = Path(file).parent / "full"
        full.symlink_to("/dev/full")
        real_init(sink, full, *args)
    monkeypatch.setattr(R.ArrowSink, "__init__", to_dev_full)
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet", "--no-plots"]) == 1
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text(encoding="utf-8"))
    assert not meta["completed"] and "full" in meta["error"] and "No space left" in meta["error"]
    assert "INCOMPLETE" in capsys.readouterr().out


class InterruptAt(Observer):
    """Raises what Ctrl-C raises (orchestrator/core/interrupts.py) after ``tick`` ticks."""

    def __init__(self, tick):
        self.every, self.tick = 1, tick

    def step_complete(self, view, tick):
        if tick == self.tick:
            raise KeyboardInterrupt


@pytest.mark.parametrize("stop", ["interrupt", "unit failure"])
def test_a_run_stopped_midway_keeps_every_row_so_far(tmp_path, probe_fmu, stop):
    """Stopped after tick 4321 (Ctrl-C there, or unit a's step from 4.321 s failing): rows 0 .. 4321 on disk."""
    if stop == "interrupt":
        scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=10.0), build=False)
        summary = run(scenario, [R.Recorder(tmp_path, scenario), InterruptAt(4321)])
    else:
        scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=10.0, fail_at=4.3205), build=False)
        summary = run(scenario, [R.Recorder(tmp_path, scenario)])
        assert summary["failed_unit"] == "a"
    assert not summary["completed"] and summary["simulated_time_s"] == pytest.approx(4.321)
    columns, data = R.load_signals(tmp_path)
    assert data.shape[0] == 4322 and data[-1, 0] == pytest.approx(4.321)   # rows 0 .. 4321 ticks, none lost
    memory = run_in_memory(load_scenario(probe_path(tmp_path, probe_fmu, duration=4.321), build=False))
    assert np.array_equal(bits(data), bits(memory.data))


def test_a_killed_run_leaves_the_whole_batches_readable(tmp_path, project_fmus):
    """SIGKILL: no end-of-stream marker, maybe a half-written batch; every whole batch reads back."""
    scenario = tmp_path / "long.yaml"
    scenario.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 600.0\n", encoding="utf-8")
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.front.cli", "run", str(scenario), "--out", str(run_dir),
                             "--quiet", "--no-plots"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT)
    deadline = time.monotonic() + 60
    arrows = run_dir / R.ARROW_FILE
    while not (arrows.is_file() and arrows.stat().st_size > 300_000):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    columns, data = R.load_signals(run_dir)
    assert columns[0] == "time" and data.shape[0] >= 2000 and data.shape[0] % R.Recorder.CHUNK == 0
    assert np.array_equal(data[:, 0], np.arange(data.shape[0]) * 0.001)    # every row, in order


# ------------------------------------------------------------------ the folder, the command line, the readers

def test_the_folder_says_its_format_and_bad_folders_are_named(tmp_path):
    columns, data = awkward_table(10)
    R.write_recording(tmp_path, columns, data, "csv")
    (tmp_path / R.METADATA_FILE).write_text(json.dumps({"recording": {"format": "arrow"}}), encoding="utf-8")
    with pytest.raises(FileNotFoundError, match=r"signals\.arrows.*recorded as arrow"):
        R.load_signals(tmp_path)
    (tmp_path / R.METADATA_FILE).write_text(json.dumps({"recording": {"format": "parquet"}}), encoding="utf-8")
    with pytest.raises(ValueError, match=r"metadata\.json: recording\.format 'parquet': expected one of arrow, csv"):
        R.load_signals(tmp_path)
    (tmp_path / R.METADATA_FILE).unlink()
    assert R.recording_path(tmp_path).name == "signals.csv"       # an older folder: no format in metadata
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        R.load_signals(tmp_path / "nothing")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / R.ARROW_FILE).write_bytes(b"")
    with pytest.raises(ValueError, match="not an Arrow IPC stream"):
        R.load_signals(tmp_path / "bad")
    with pytest.raises(ValueError, match="recording format 'hdf5': expected one of arrow, csv"):
        R.write_recording(tmp_path, columns, data, "hdf5")


def test_the_csv_command_exports_a_run_once(tmp_path, capsys):
    columns, data = awkward_table(50)
    R.write_recording(tmp_path, columns, data, "arrow")
    assert main(["csv", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "signals.csv")
    assert np.array_equal(bits(R.read_csv(tmp_path / "signals.csv")[1]), bits(data))
    assert main(["csv", str(tmp_path)]) == 2
    assert "signals.csv: exists" in capsys.readouterr().err
    assert main(["csv", str(tmp_path / "none")]) == 2
    assert "not a run folder" in capsys.readouterr().err


def test_run_format_option_is_checked(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", "x.yaml", "--format", "parquet"])
    assert stop.value.code == 2 and "invalid choice: 'parquet'" in capsys.readouterr().err


def test_the_analyses_and_plots_read_both_formats_alike(tmp_path, project_fmus):
    scenario = load_scenario({"extends": str(SCENARIOS / "haptic_loop.yaml"), "duration": 1.0},
                             origin=tmp_path / "short.yaml")
    metas = {}
    for fmt in R.FORMATS:
        out = tmp_path / fmt
        out.mkdir()
        metas[fmt] = run_to_folder(scenario, out, ["test"], record_format=fmt)
        assert metas[fmt]["completed"], metas[fmt]["error"]
        assert all((out / name).stat().st_size > 1000 for name in metas[fmt]["plots"])
    assert metas["arrow"]["summary"] == metas["csv"]["summary"] and metas["arrow"]["summary"]
    assert metas["arrow"]["plots"] == metas["csv"]["plots"] and "passivity.png" in metas["arrow"]["plots"]


def test_rows_kept_one_by_one_or_in_blocks_write_the_same_file(tmp_path, probe_fmu):
    scenario = load_scenario(probe_path(tmp_path, probe_fmu, duration=0.05), build=False)
    memory = run_in_memory(scenario)
    rows = np.vstack([memory.data] * 97)             # 4947 rows: blocks that straddle the chunks
    for name, keep in (("one", lambda r, rows: [r.keep(row) for row in rows]), ("block", lambda r, rows: r.keep_rows(rows))):
        (tmp_path / name).mkdir()
        recorder = R.Recorder(tmp_path / name, scenario)
        recorder.columns = memory.columns
        recorder.begin()
        keep(recorder, rows[:1234])
        keep(recorder, rows[1234:])
        recorder.close()
    assert (tmp_path / "one" / R.ARROW_FILE).read_bytes() == (tmp_path / "block" / R.ARROW_FILE).read_bytes()
    assert np.array_equal(bits(R.load_signals(tmp_path / "block")[1]), bits(rows))
