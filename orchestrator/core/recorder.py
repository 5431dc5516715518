"""Run folders: the recorded signals, streamed, plus JSON metadata.

The signals are recorded in one of two formats (``FORMATS``):

- ``arrow`` (the default): ``signals.arrows``, an Apache Arrow IPC stream of float64 columns,
  zstd-compressed, one record batch per ``Recorder.CHUNK`` rows. The stepping thread only copies
  each row into a column buffer; full buffers go through a bounded queue to a writer thread.
  The schema names every column and carries its unit (field metadata ``unit``) and the
  recording's metadata (schema metadata ``telecosim.recording``). A stream needs no footer:
  a run killed outright keeps every batch written whole, and ``load_signals`` reads those.
- ``csv`` (``telecosim run --format csv``, and ``telecosim csv RUN`` for any run):
  ``signals.csv``, a header then one line per row, floats with 17 significant digits
  (round-trip exact), written in chunks on the stepping thread.

Both hold the same float64 values bit for bit, and two runs of the same scenario and seed
produce identical bytes in either format. ``metadata.json`` names the format
(``recording.format``); ``load_signals(folder)`` reads either.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import platform
import queue
import sys
import threading
from pathlib import Path

import numpy as np

from telecosim import paths
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.observers import Observer

SIGNAL_FILES = {"arrow": "signals.arrows", "csv": "signals.csv"}
FORMATS = tuple(SIGNAL_FILES)
DEFAULT_FORMAT = "arrow"
CSV_FILE = SIGNAL_FILES["csv"]
ARROW_FILE = SIGNAL_FILES["arrow"]
ARROW_COMPRESSION = "zstd"      # benchmarks/recording_cost.py: 2.4x smaller than plain IPC, same cost off-thread
METADATA_FILE = "metadata.json"
SCHEMA_KEY = b"telecosim.recording"
PACKAGES = ("telecosim", "fmpy", "pythonfmu", "numpy", "dartpy", "pin", "opencv-python-headless",
            "control", "matplotlib", "PyYAML", "pyarrow")


def check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"recording format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return fmt


def new_run_dir(runs_root: Path, name: str, out: Path | None = None) -> Path:
    """A fresh folder; an explicit --out must not exist or be empty. Never overwrites."""
    if out is not None:
        out = Path(out)
        if out.exists() and any(out.iterdir()):
            raise FileExistsError(f"{out}: output folder exists and is not empty (choose another --out)")
        out.mkdir(parents=True, exist_ok=True)
        return out
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    runs_root.mkdir(parents=True, exist_ok=True)
    for k in range(1, 1000):
        candidate = runs_root / (f"{name}-{stamp}" + (f"-{k}" if k > 1 else ""))
        try:
            candidate.mkdir()
            return candidate
        except FileExistsError:
            continue
    raise FileExistsError(f"{runs_root}: could not create a fresh run folder for {name}")


def package_versions() -> dict:
    return paths.installed_versions(PACKAGES)


def sha256(path: Path) -> str:
    """The file's SHA-256, read in 1 MiB pieces (an FMU may be large)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for piece in iter(lambda: f.read(1 << 20), b""):
            digest.update(piece)
    return digest.hexdigest()


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=_jsonable) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _jsonable(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def recording_metadata(scenario) -> dict:
    """What the recording is: its instant, what it leaves out and why, how Enumerations read.

    ``enumerations``: for each recorded Enumeration column, its type and items (the column
    holds the item's integer). ``not_recorded``: the String outputs left out of the recording.
    """
    enumerations = {}
    for port in scenario.record:
        for scalar, column in zip(port.scalars, port.columns):
            if scalar.type == "Enumeration" and scalar.declaredType is not None:
                enumerations[column] = {"type": scalar.declaredType.name,
                                        "items": {str(int(i.value)): i.name for i in scalar.declaredType.items}}
    return {"instant": getattr(scenario, "record_instant", "end_of_step"),
            "not_recorded": list(getattr(scenario, "record_skipped", [])),
            "enumerations": enumerations}


class SignalSampler(Observer):
    """Samples the scenario's recorded ports and the links every ``record_ticks`` into rows.

    Row layout: time, then each recorded port's columns, then per link its sample count
    and the age of the sample it holds (``net.<link>.count``, ``net.<link>.age``).
    Subclasses keep the rows (``keep``).

    The instant a row shows (``record.instant``, docs/orchestrator.md):
    - ``end_of_step`` (default): what the units hold after the row's tick, so a unit
      stepped from t_k to t_k + h shows its value for t_k + h from the row after t_k on;
    - ``as_of``: every value whose time is at most the row's time t: the outputs (and
      locals) of a unit slower than the base tick show the step that ended at or before t
      (sample and hold). The sampler then looks every gcd(record, unit step) ticks and
      keeps each such unit's values at its step boundaries; nothing the units exchange changes.
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.every = scenario.record_ticks
        self.columns: list[str] = []

    def simulation_initialized(self, view):
        self._probes = [view.port_probe(port) for port in self.scenario.record]
        self._links = [view.link_probe(name) for name in view.link_names()]
        columns = ["time"]
        for port in self.scenario.record:
            columns += port.columns
        for name in view.link_names():
            columns += [f"net.{name}.count", f"net.{name}.age"]
        self.columns = columns
        if getattr(self.scenario, "record_instant", "end_of_step") == "as_of":
            self._prepare_as_of()
        self.begin()
        self.step_complete(view, 0)

    def _prepare_as_of(self):
        """Held values for the ports whose time runs ahead of the tick: outputs/locals of slow units."""
        self._held = {}                 # index into _probes -> [unit period in ticks, held values]
        every = self.scenario.record_ticks
        for k, port in enumerate(self.scenario.record):
            period = self.scenario.units[port.unit].step_ticks
            if period > 1 and all(s.causality in ("output", "local") for s in port.scalars):
                self._held[k] = [period, None]
                every = math.gcd(every, period)
        if self._held:
            self.every = every          # read once (by the master) after simulation_initialized
            self.step_complete = self._step_as_of

    def _step_as_of(self, view, tick):
        # At a multiple of its period a unit holds the values of the step that ended now: keep them.
        for k, entry in self._held.items():
            if tick % entry[0] == 0:
                entry[1] = self._probes[k]().copy()
        if tick % self.scenario.record_ticks:
            return
        parts = [np.array([tick * self.scenario.base_step])]
        parts += [self._held[k][1] if k in self._held else probe() for k, probe in enumerate(self._probes)]
        parts += [probe(tick) for probe in self._links]
        self.keep(np.concatenate(parts))

    def step_complete(self, view, tick):
        parts = [np.array([tick * self.scenario.base_step])]
        parts += [probe() for probe in self._probes]
        parts += [probe(tick) for probe in self._links]
        self.keep(np.concatenate(parts))

    def begin(self) -> None:
        pass

    def keep(self, row: np.ndarray) -> None:
        raise NotImplementedError

    def keep_rows(self, rows: np.ndarray) -> None:
        """Several rows at once (a loop that builds them elsewhere, e.g. orchestrator/core/native_loop)."""
        for row in rows:
            self.keep(row)


class Recorder(SignalSampler):
    """Streams the sampled rows to the run folder's recording, in ``format`` (``FORMATS``).

    Each row is copied into a block of ``chunk`` rows; a full block is handed to the sink:
    an ``ArrowSink`` queues it for its writer thread, a ``CsvSink`` formats and writes it
    here. Large chunks are cheapest per row. A paced CSV run uses REALTIME_CHUNK so that a
    write fits in the slack of one tick instead of stalling the loop for tens of ms; the
    Arrow sink writes off the stepping thread, so it keeps CHUNK (``for_run``).
    A failed write raises OSError from the next ``keep`` (the master stops the run cleanly)
    or is returned by ``simulation_finished`` as the run's error. ``rows_written``: the rows
    handed to the sink so far; once closed, the rows that are in the file.

    An Arrow recording of at most ``LastRecording.MAX_BYTES`` is also kept (its blocks are
    never written into again once handed over) and, the file closed whole, given to
    ``load_signals`` as its last read (``LAST_READ``): the analyses that follow the run do
    not decompress what the run has just compressed.
    """

    CHUNK = 2000
    REALTIME_CHUNK = 8

    def __init__(self, run_dir: Path, scenario, chunk: int = CHUNK, format: str = DEFAULT_FORMAT):
        super().__init__(scenario)
        self.run_dir = Path(run_dir)
        self.format = check_format(format)
        self.path = self.run_dir / SIGNAL_FILES[format]
        self.chunk = chunk
        self.rows_written = 0
        self._sink = None
        self._handed = None
        self._failure_reported = False

    @classmethod
    def for_run(cls, run_dir: Path, scenario, realtime: bool = False, format: str = DEFAULT_FORMAT) -> Recorder:
        """The recorder of a run: small CSV chunks when paced, full blocks otherwise."""
        small = realtime and format == "csv"
        return cls(run_dir, scenario, chunk=cls.REALTIME_CHUNK if small else cls.CHUNK, format=format)

    def begin(self):
        units = column_units(self.scenario, self.columns)
        sink = ArrowSink if self.format == "arrow" else CsvSink
        self._sink = sink(self.path, self.columns, units, recording_metadata(self.scenario))
        self._handed = [] if self.format == "arrow" else None      # the blocks written, while small enough
        self._new_block()

    def _new_block(self):
        self._block = np.empty((self.chunk, len(self.columns)))
        self._filled = 0

    def keep(self, row):
        self._block[self._filled] = row
        self._filled += 1
        if self._filled == self.chunk:
            self.flush()

    def keep_rows(self, rows):
        while len(rows):
            take = min(len(rows), self.chunk - self._filled)
            self._block[self._filled:self._filled + take] = rows[:take]
            self._filled += take
            rows = rows[take:]
            if self._filled == self.chunk:
                self.flush()

    def flush(self):
        if self._sink is None or not self._filled:
            return
        # A signal is raised once the block is queued and a fresh one started, never in between (the
        # queued block would be written twice); the writer drains the queue, so the wait is short.
        with interrupts.deferred():
            try:
                self._sink.write(self._block[:self._filled])
            except OSError:
                self._failure_reported = True      # raised from keep: the master puts it in the summary
                self._filled = 0
                raise
            self.rows_written += self._filled
            self._keep_handed(self._block[:self._filled])
            self._new_block()                      # a fresh block: the queued one is the writer's now

    def _keep_handed(self, block: np.ndarray) -> None:
        if self._handed is not None:
            self._handed.append(block)
            if self.rows_written * block.shape[1] * block.itemsize > LastRecording.MAX_BYTES:
                self._handed = None

    def simulation_finished(self, view, ticks_done):
        told = self._failure_reported          # raised to the master during the run: in its summary already
        try:
            self.close()
        except OSError as e:
            if not told:
                return {"completed": False, "error": f"writing the results failed: {e}"}
        return None

    def close(self):
        """Write what is buffered, wait for the writer, close the file (raises OSError if a write failed)."""
        if self._sink is None:
            return
        sink = self._sink
        try:
            self.flush()
        finally:
            self._sink = None
            try:
                sink.close()
            finally:
                self.rows_written = sink.rows
        handed, self._handed = self._handed, None
        if handed and sum(len(b) for b in handed) == sink.rows:
            LAST_READ.remember(self.path, self.columns, np.concatenate(handed))


class CsvSink:
    """``signals.csv``: the header, then each block formatted with 17 significant digits, flushed."""

    def __init__(self, path: Path, columns: list[str], units=None, recording=None):
        self.path = Path(path)
        self.rows = 0
        self._file = open(self.path, "w", encoding="utf-8", newline="\n")
        self._file.write(csv_header(columns))

    def write(self, block: np.ndarray) -> None:
        np.savetxt(self._file, block, fmt="%.17g", delimiter=",")
        self._file.flush()
        self.rows += len(block)

    def close(self) -> None:
        self._file.close()


class ArrowSink:
    """``signals.arrows``: an Arrow IPC stream written by a thread of its own.

    ``write(block)`` puts the block on a bounded queue (``QUEUE_BLOCKS``: memory stays bounded;
    a writer that falls behind makes the stepping thread wait) and returns. The writer thread
    turns each block into a record batch of float64 columns and appends it to the stream. Its
    first write is a batch of no rows, so the file names its columns from the start. A write
    error is kept and raised, as OSError naming the file, by the next ``write`` or by ``close``;
    after one the writer drops the blocks still queued and the file keeps the batches before it.
    """

    QUEUE_BLOCKS = 4

    def __init__(self, path: Path, columns: list[str], units: dict | None = None, recording: dict | None = None):
        import pyarrow as pa
        self.path = Path(path)
        self.schema = arrow_schema(columns, units or {}, recording or {})
        self._pa = pa
        self._queue: queue.Queue = queue.Queue(maxsize=self.QUEUE_BLOCKS)
        self._error: BaseException | None = None
        self._file = self._writer = None
        self.rows = 0                   # rows in the file (written by the writer thread)
        self._thread = threading.Thread(target=self._drain, name=f"recorder {self.path.name}", daemon=True)
        self._thread.start()
        self._queue.put(np.empty((0, len(columns))))

    def write(self, block: np.ndarray) -> None:
        self._raise_if_failed()
        self._queue.put(block)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        self._raise_if_failed()

    def _raise_if_failed(self):
        if self._error is not None:
            raise OSError(f"{self.path}: {self._error}") from self._error

    def _drain(self):
        while True:
            block = self._queue.get()
            if block is None:
                break
            if self._error is None:
                try:
                    self._append(block)
                except Exception as e:  # noqa: BLE001 — whatever the writer meets is the run's error
                    self._error = e
        self._finish()

    def _append(self, block: np.ndarray) -> None:
        pa = self._pa
        if self._writer is None:
            self._file = pa.OSFile(str(self.path), "wb")
            options = pa.ipc.IpcWriteOptions(compression=ARROW_COMPRESSION)
            self._writer = pa.ipc.new_stream(self._file, self.schema, options=options)
        columns = np.ascontiguousarray(block.T)
        self._writer.write_batch(pa.record_batch([float64_array(c) for c in columns], schema=self.schema))
        self.rows += len(block)

    def _finish(self):
        try:
            if self._writer is not None and self._error is None:
                self._writer.close()            # the end-of-stream marker
        except Exception as e:  # noqa: BLE001
            self._error = e
        finally:
            if self._file is not None:
                self._file.close()


def float64_array(column: np.ndarray):
    """A contiguous float64 column as an Arrow array over its own memory, with no validity bitmap: the array
    ``pa.array(column)`` makes, without its test for a masked array, which imports numpy.ma (~30 ms)."""
    import pyarrow as pa
    return pa.Array.from_buffers(pa.float64(), len(column), [None, pa.py_buffer(column)])


def arrow_schema(columns: list[str], units: dict, recording: dict):
    """float64 fields named as the columns, each with its unit; the recording's metadata as JSON."""
    import pyarrow as pa
    fields = [pa.field(c, pa.float64(), metadata={"unit": units.get(c, "")}) for c in columns]
    return pa.schema(fields, metadata={SCHEMA_KEY: json.dumps(recording, sort_keys=True)})


def column_units(scenario, columns: list[str]) -> dict:
    """Each column's unit: the FMI unit of its variable ("" if none), s for time and link ages, 1 for counts."""
    units = {"time": "s"}
    for port in scenario.record:
        for scalar, column in zip(port.scalars, port.columns):
            declared = getattr(scalar, "declaredType", None)
            units[column] = scalar.unit or (getattr(declared, "unit", None) if declared else None) or ""
    for column in columns:
        if column.startswith("net.") and column.endswith(".count"):
            units[column] = "1"
        elif column.startswith("net.") and column.endswith(".age"):
            units[column] = "s"
    return units


class MemoryRecorder(SignalSampler):
    """Keeps the sampled rows in memory: ``columns`` and ``data`` (one row per sample).

    The values are exactly those either recording holds (float64 columns; the CSV's 17
    significant digits round-trip), for analyses that need no files (the campaign, tests, benchmarks).
    """

    def begin(self):
        self._rows = []

    def keep(self, row):
        self._rows.append(row)

    @property
    def data(self) -> np.ndarray:
        rows = getattr(self, "_rows", [])
        return np.vstack(rows) if rows else np.zeros((0, max(len(self.columns), 1)))


def recording_path(run_dir: Path) -> Path:
    """The folder's recording: the file its metadata.json names; without one (a folder a test or an
    older version wrote) signals.arrows, else signals.csv (a CSV next to an Arrow file is its export)."""
    run_dir = Path(run_dir)
    fmt = None
    try:
        fmt = json.loads((run_dir / METADATA_FILE).read_text(encoding="utf-8")).get("recording", {}).get("format")
    except (OSError, ValueError, AttributeError):
        pass
    if fmt is not None:
        if fmt not in FORMATS:
            raise ValueError(f"{run_dir / METADATA_FILE}: recording.format {fmt!r}: expected one of {', '.join(FORMATS)}")
        path = run_dir / SIGNAL_FILES[fmt]
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such file (metadata.json says the run is recorded as {fmt})")
        return path
    for name in (ARROW_FILE, CSV_FILE):
        if (run_dir / name).is_file():
            return run_dir / name
    raise FileNotFoundError(f"{run_dir}: not a run folder (no {ARROW_FILE} or {CSV_FILE})")


def has_recording(run_dir: Path) -> bool:
    try:
        recording_path(run_dir)
        return True
    except (OSError, ValueError):
        return False


def load_signals(run_dir: Path) -> tuple[list[str], np.ndarray]:
    """Read a run's recording back, in either format: (column names, float64 array, one row per sample)."""
    path = recording_path(run_dir)
    return LAST_READ.read(path, read_arrow if path.name == ARROW_FILE else read_csv)


class LastRecording:
    """The last recording read, given again while its file holds the same bytes: the end of a run reads its
    recording twice (the analyses, then the video's first question, whether the run has a robot side), which
    for a short run is a large part of it. Comparing the bytes (a read of the file, not a parse) is exact where
    a file's size and time are not (a rewrite within a clock tick keeps both). A reader gets its own copy of
    the data, as a fresh read would give it (readers may write into theirs); a recording larger than
    ``MAX_BYTES`` is not kept (the memory of a long run is worth more than its second read)."""

    MAX_BYTES = 64 << 20

    def __init__(self):
        self._lock = threading.Lock()
        self._kept = None               # (path, the file's bytes, columns, data)

    def read(self, path: Path, reader) -> tuple[list[str], np.ndarray]:
        content = self._bytes(path)
        with self._lock:
            kept = self._kept
        if content is not None and kept is not None and kept[0] == path.resolve() and kept[1] == content:
            return list(kept[2]), kept[3].copy()
        columns, data = reader(path)
        unchanged = content is not None and data.nbytes <= self.MAX_BYTES and self._bytes(path) == content
        with self._lock:
            self._kept = (path.resolve(), content, list(columns), data.copy()) if unchanged else None
        return columns, data

    def remember(self, path: Path, columns: list[str], data: np.ndarray) -> None:
        """What ``read(path, ...)`` returns while the file keeps its present bytes: ``data``, the file's rows (as
        its writer knows them; kept, not copied)."""
        content = self._bytes(path)
        with self._lock:
            self._kept = (path.resolve(), content, list(columns), data) if content is not None else None

    def _bytes(self, path: Path) -> bytes | None:
        try:
            return path.read_bytes() if path.stat().st_size <= self.MAX_BYTES else None
        except OSError:
            return None


LAST_READ = LastRecording()


def csv_header(columns: list[str]) -> str:
    """The header line: RFC 4180 quoting (a name holding a comma, a quote or a line break is quoted, its quotes
    doubled: ``"m[1,2]"``), ended by ``\\n`` as the rows are; plain names are written as they are."""
    import csv
    import io
    line = io.StringIO()
    csv.writer(line, lineterminator="\n").writerow(columns)
    return line.getvalue()


def read_csv(source) -> tuple[list[str], np.ndarray]:
    """A recording in CSV (a path, or a text file positioned at its header): the header read per RFC 4180."""
    if not hasattr(source, "read"):
        with open(source, encoding="utf-8", newline="") as f:
            return read_csv(f)
    import csv
    columns = next(csv.reader(source), [])
    return columns, np.loadtxt(source, delimiter=",", ndmin=2)


def read_arrow(path: Path) -> tuple[list[str], np.ndarray]:
    """Every whole batch of the stream; a last batch cut short (the writer was killed) is left out."""
    columns, batches = read_arrow_batches(path)
    data = np.empty((sum(b.num_rows for b in batches), len(columns)))
    row = 0
    for batch in batches:
        for j in range(len(columns)):
            column = batch.column(j)
            if column.null_count:
                raise ValueError(f"{path}: column {columns[j]!r} has {column.null_count} missing values "
                                 f"(nulls); {EXPECTED_STREAM}")
            data[row:row + batch.num_rows, j] = column.to_numpy(zero_copy_only=False)
        row += batch.num_rows
    return columns, data


EXPECTED_STREAM = ("expected a recording: an Arrow IPC stream of numeric columns with a value in every row "
                   "(telecosim writes float64 columns, 'time' first)")


def _check_numeric(path: Path, schema) -> None:
    """Another tool's stream may hold strings, lists, dates ...: say which column, before converting any."""
    import pyarrow as pa
    for field in schema:
        if not (pa.types.is_floating(field.type) or pa.types.is_integer(field.type)):
            raise ValueError(f"{path}: column {field.name!r} is of Arrow type {field.type}; {EXPECTED_STREAM}")


def read_arrow_batches(path: Path):
    """(column names, record batches) of an Arrow IPC stream; the schema (fields, units) is ``batches' schema``."""
    import pyarrow as pa
    with pa.memory_map(str(path)) as source:
        try:
            reader = pa.ipc.open_stream(source)
        except (pa.ArrowInvalid, OSError) as e:
            source.seek(0)
            if source.read(6) == b"ARROW1":     # the file format's magic
                raise ValueError(f"{path}: an Arrow IPC file (the .arrow format, with a footer); {EXPECTED_STREAM}, "
                                 "the stream format (pyarrow.ipc.new_stream)") from None
            raise ValueError(f"{path}: not an Arrow IPC stream of signals ({e}); an empty file is a run "
                             "stopped before it wrote its first rows") from e
        _check_numeric(path, reader.schema)
        batches = []
        try:
            for batch in reader:
                batches.append(batch)
        except (pa.ArrowInvalid, OSError):
            pass                      # the end of a stream whose writer was killed mid-batch
        return reader.schema.names, batches


def arrow_schema_of(path: Path):
    """The schema of a recording: its field names, units (field metadata) and the recording's metadata."""
    import pyarrow as pa
    with pa.memory_map(str(path)) as source:
        return pa.ipc.open_stream(source).schema


def write_recording(run_dir: Path, columns: list[str], data: np.ndarray, fmt: str = DEFAULT_FORMAT,
                    units: dict | None = None, recording: dict | None = None, path: Path | None = None) -> Path:
    """Write a whole table as a run folder's recording (``path``: another file name), in the bytes
    a Recorder of that format writes for the same rows (blocks of ``Recorder.CHUNK``)."""
    check_format(fmt)
    path = Path(path) if path is not None else Path(run_dir) / SIGNAL_FILES[fmt]
    sink = (ArrowSink if fmt == "arrow" else CsvSink)(path, columns, units, recording)
    try:
        for start in range(0, len(data), Recorder.CHUNK):
            sink.write(np.asarray(data[start:start + Recorder.CHUNK], dtype=np.float64))
    finally:
        sink.close()
    return path


def export_csv(run_dir: Path, out: Path | None = None) -> Path:
    """The CSV of a run folder's recording (default RUN/signals.csv): the bytes ``--format csv`` writes."""
    run_dir = Path(run_dir)
    source = recording_path(run_dir)
    out = Path(out) if out is not None else run_dir / CSV_FILE
    if source.name == CSV_FILE and out.resolve() == source.resolve():
        return out                    # recorded as CSV: it is its own export
    if out.exists():
        raise FileExistsError(f"{out}: exists (choose another --out, or remove it)")
    columns, data = load_signals(run_dir) if source.name == CSV_FILE else read_arrow(source)
    return write_recording(run_dir, columns, data, "csv", path=out)


def base_metadata(scenario, argv, record_format: str = DEFAULT_FORMAT) -> dict:
    return {
        "scenario": str(scenario.path),
        "scenario_name": scenario.name,
        "scenario_text": scenario.text,
        "scenario_bases": {str(f): scenario.texts[Path(f).resolve()] for f in scenario.files   # as parsed
                           if Path(f).resolve() != Path(scenario.path).resolve()},
        "seed": scenario.seed,
        "base_step_s": scenario.base_step,
        "duration_s": scenario.duration,
        "record_every_s": scenario.record_every,
        "recording": {"format": check_format(record_format), "file": SIGNAL_FILES[record_format],
                      **recording_metadata(scenario)},
        "command": argv,
        "started": _dt.datetime.now().isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "packages": package_versions(),
        # the archive's SHA-256 taken as its description was read (resolve.read_interface), not hashed again
        "fmus": {u.name: {"fmu": str(u.fmu_path), "sha256": u.interface.digest,
                          "step_s": u.step} for u in scenario.units.values()},
        "completed": False,
    }


def column_block(columns: list[str], data: np.ndarray, label: str) -> np.ndarray:
    """The columns of a (vector) signal `unit.var` or `unit.var[i]` as an (N, k) array."""
    exact = [i for i, c in enumerate(columns) if c == label]
    if not exact:
        exact = [i for i, c in enumerate(columns) if c.startswith(label + "[")]
    if not exact:
        raise KeyError(f"signal '{label}' was not recorded")
    return data[:, exact]
