"""What a short run's start does and does not do (issue 30): the heavy packages imported only where used, and
the work a build or a cache already did not repeated (installed versions, the build's staleness check, the
units' declarations, the recording read back after the run), each cache giving what the work would.

The start-up time itself is measured by benchmarks/startup.py, never here."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from telecosim import paths
from telecosim.fmus import builder
from telecosim.fmus.spec import load_spec, project_spec
from telecosim.orchestrator.core import recorder
from telecosim.orchestrator.front.cli import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
HAPTIC = ROOT / "scenarios" / "haptic_loop.yaml"
# the packages a run imports only where it uses them (the video and the plots, the robot's models, the sweep)
HEAVY = ("matplotlib", "pyarrow", "cv2", "dartpy", "pinocchio", "dask", "distributed", "tqdm", "PIL", "pandas")

# Runs telecosim's command line in this process, then prints which of HEAVY (and importlib.metadata) it imported.
COMMAND = r"""
import json, sys
from telecosim.orchestrator.front.cli import main
code = main(sys.argv[2:])
heavy = set(json.loads(sys.argv[1]))
print(json.dumps({"exit": code, "heavy": sorted({m.split(".")[0] for m in sys.modules} & heavy),
                  "metadata": "importlib.metadata" in sys.modules}))
"""


def command_imports(tmp_path, *argv) -> dict:
    proc = subprocess.run([sys.executable, "-c", COMMAND, json.dumps(HEAVY), *map(str, argv)], cwd=tmp_path,
                          capture_output=True, text=True, encoding="utf-8", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_haptic_run_without_plots_imports_only_the_recording_s_pyarrow(tmp_path):
    command_imports(tmp_path, "run", HAPTIC, "--out", tmp_path / "warm", "--no-plots", "--quiet")   # the caches
    found = command_imports(tmp_path, "run", HAPTIC, "--out", tmp_path / "run", "--no-plots", "--quiet")
    assert found["exit"] == 0
    assert found["heavy"] == ["pyarrow"], "a haptic run needs no video, plots, robot models, Dask or bar"
    assert not found["metadata"], "the installed versions come from the cache (paths.installed_versions)"
    assert (tmp_path / "run" / "signals.arrows").is_file()


def test_a_haptic_run_recorded_as_csv_imports_none_of_them(tmp_path):
    found = command_imports(tmp_path, "run", HAPTIC, "--out", tmp_path / "run", "--no-plots", "--quiet",
                           "--format", "csv")
    assert found["exit"] == 0 and found["heavy"] == []


def test_validate_imports_none_of_them(tmp_path):
    found = command_imports(tmp_path, "validate", HAPTIC)
    assert found["exit"] == 0 and found["heavy"] == []


def test_plots_import_matplotlib(tmp_path):
    """The check above sees what a run imports: the run that draws its plots imports matplotlib."""
    found = command_imports(tmp_path, "run", HAPTIC, "--out", tmp_path / "run", "--quiet")
    assert found["exit"] == 0 and "matplotlib" in found["heavy"]
    assert (tmp_path / "run" / "x_M.png").is_file()


def test_a_run_in_memory_imports_none_of_them(tmp_path):
    code = ("import json, sys, telecosim; run = telecosim.run(telecosim.load('haptic_loop', duration=1.0)); "
            "assert run.completed; print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & "
            f"set({list(HEAVY)!r}))))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          encoding="utf-8", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


# ------------------------------------------------------------------------------------- installed versions

def _versions_in_child(tmp_path, names, site: Path) -> dict:
    code = ("import json, sys; from telecosim import paths; "
            f"v = paths.installed_versions({list(names)!r}); "
            "print(json.dumps({'versions': v, 'metadata': 'importlib.metadata' in sys.modules}))")
    env = dict(os.environ, TELECOSIM_BUILD_DIR=str(tmp_path / "build"),
               PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          encoding="utf-8", timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _distribution(site: Path, name: str, version: str) -> None:
    for old in site.glob(f"{name}-*.dist-info"):
        (old / "METADATA").unlink()
        old.rmdir()
    folder = site / f"{name}-{version}.dist-info"
    folder.mkdir(parents=True)
    (folder / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n", encoding="utf-8")


def test_installed_versions_are_importlib_metadata_s_and_follow_an_upgrade(tmp_path):
    from importlib import metadata
    site = tmp_path / "site"
    _distribution(site, "telecosim_probe_dist", "1.0")
    names = ["numpy", "fmpy", "telecosim_probe_dist", "no-such-distribution"]
    first = _versions_in_child(tmp_path, names, site)
    assert first["metadata"], "the first process asks importlib.metadata"
    assert first["versions"] == {"numpy": metadata.version("numpy"), "fmpy": metadata.version("fmpy"),
                                 "telecosim_probe_dist": "1.0", "no-such-distribution": None}
    again = _versions_in_child(tmp_path, names, site)
    assert again == {**first, "metadata": False}, "the next one is answered by the cache"
    _distribution(site, "telecosim_probe_dist", "2.0")        # an upgrade: its .dist-info renamed
    upgraded = _versions_in_child(tmp_path, names, site)
    assert upgraded["versions"]["telecosim_probe_dist"] == "2.0" and upgraded["metadata"]


# ------------------------------------------------------------------------------------- the build's check

def test_a_current_unit_is_known_by_its_files_times_and_a_moved_time_takes_the_fingerprint(tmp_path, monkeypatch):
    """make's rule over the fingerprint: while no input's size or time moved, no input is read; an input edited
    rebuilds; an input touched without an edit is hashed once, confirmed current, and known by its times again."""
    extra = tmp_path / "extra_input.txt"            # an input outside the repository (as pythonfmu's runtime is)
    extra.write_text("one\n", encoding="utf-8")
    monkeypatch.setattr(builder, "_external_inputs", lambda spec: [extra])
    fingerprints = []
    fingerprint = builder.fingerprint
    monkeypatch.setattr(builder, "fingerprint", lambda *a, **k: fingerprints.append(1) or fingerprint(*a, **k))
    spec, out = project_spec("PSPM"), tmp_path / "fmus"

    def build():
        count = len(fingerprints)
        return builder.build_unit(spec, out).rebuilt, len(fingerprints) - count

    assert build() == (True, 1)                     # no FMU yet
    assert build() == (False, 0)                    # current by the times alone
    extra.write_text("two, longer\n", encoding="utf-8")
    assert build() == (True, 1)                     # edited: rebuilt
    os.utime(extra, ns=(extra.stat().st_atime_ns, extra.stat().st_mtime_ns + 10**9))
    assert build() == (False, 1)                    # touched: hashed, the same fingerprint
    assert build() == (False, 0)
    (out / f"{spec.name}.fmu").write_bytes(b"not the unit")
    assert build() == (False, 1), "an FMU replaced is checked by its fingerprint again (as before: the stamp)"


# ------------------------------------------------------------------------------------- declarations

def test_a_declaration_is_parsed_once_per_text(tmp_path):
    source = project_spec("MasterDevice").source_dir / "unit.yaml"
    path = tmp_path / "MasterDevice" / "unit.yaml"
    path.parent.mkdir()
    text = source.read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    first = load_spec(path)
    assert load_spec(path) is first                 # the same text: the same (immutable) UnitSpec
    edited = text.replace("\n  Haptic master device", "\n  EDITED Haptic master device", 1)
    assert edited != text
    path.write_text(edited, encoding="utf-8")       # within the same clock tick, maybe: keyed by the text
    second = load_spec(path)
    assert second.description.startswith("EDITED") and not first.description.startswith("EDITED")
    assert second.variables == first.variables


# ------------------------------------------------------------------------------------- the recording

def _random_table(seed: int, rows: int = 4500) -> tuple[list[str], np.ndarray]:
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(rows, 3))
    data[::7, 1] = np.nan
    data[3, 2], data[4, 2], data[5, 2] = np.inf, -np.inf, -0.0
    return ["time", "a.x", "a.y"], data


def test_the_arrow_columns_are_those_pyarrow_array_makes_byte_for_byte(tmp_path):
    import pyarrow as pa
    columns, data = _random_table(1)
    ours = recorder.write_recording(tmp_path / "ours", columns, data, path=tmp_path / "ours.arrows")
    for c in np.ascontiguousarray(data.T):     # NaN kept as a value, no validity bitmap, the same bits
        ours_array, theirs = recorder.float64_array(c), pa.array(c)
        assert ours_array.type == theirs.type and ours_array.null_count == theirs.null_count == 0
        assert [b is None for b in ours_array.buffers()] == [b is None for b in theirs.buffers()] == [True, False]
        assert ours_array.buffers()[1].to_pybytes() == theirs.buffers()[1].to_pybytes() == c.tobytes()
    # the stream pyarrow.array's columns make, written as ArrowSink writes (same schema, options, blocks)
    schema = recorder.arrow_schema(columns, {}, {})
    with pa.OSFile(str(tmp_path / "reference.arrows"), "wb") as f:
        with pa.ipc.new_stream(f, schema, options=pa.ipc.IpcWriteOptions(compression="zstd")) as writer:
            writer.write_batch(pa.record_batch([pa.array(np.empty(0)) for _ in columns], schema=schema))
            for start in range(0, len(data), recorder.Recorder.CHUNK):
                block = np.ascontiguousarray(data[start:start + recorder.Recorder.CHUNK].T)
                writer.write_batch(pa.record_batch([pa.array(c) for c in block], schema=schema))
    assert ours.read_bytes() == (tmp_path / "reference.arrows").read_bytes()


def test_a_recording_read_again_is_the_file_s_present_content(tmp_path):
    (tmp_path / "run").mkdir()
    columns, data = _random_table(2)
    recorder.write_recording(tmp_path / "run", columns, data)
    got_columns, got = recorder.load_signals(tmp_path / "run")
    assert got_columns == columns and np.array_equal(got.view(np.uint64), data.view(np.uint64))
    got[:] = 0.0                                    # a reader writing into its copy
    again = recorder.load_signals(tmp_path / "run")[1]
    assert np.array_equal(again.view(np.uint64), data.view(np.uint64))
    other = _random_table(3)[1]                     # rewritten in place, the same size (maybe the same tick)
    (tmp_path / "run" / recorder.ARROW_FILE).unlink()
    recorder.write_recording(tmp_path / "run", columns, other)
    assert np.array_equal(recorder.load_signals(tmp_path / "run")[1].view(np.uint64), other.view(np.uint64))


def test_a_run_s_recording_read_back_is_what_the_file_holds(tmp_path):
    """The recorder hands the rows it wrote to load_signals: they are the file's, bit for bit."""
    from telecosim.orchestrator.front.runner import load_scenario, run_to_folder
    from telecosim.orchestrator.post.run_folder import analyze_folder
    scenario = load_scenario({"extends": str(HAPTIC), "duration": 5.0}, origin=tmp_path / "scenario.yaml")
    (tmp_path / "run").mkdir()
    meta = run_to_folder(scenario, tmp_path / "run", [], plots=False)
    assert meta["completed"]
    kept_columns, kept = recorder.load_signals(tmp_path / "run")
    read_columns, read = recorder.read_arrow(tmp_path / "run" / recorder.ARROW_FILE)
    assert kept_columns == read_columns and np.array_equal(kept.view(np.uint64), read.view(np.uint64))
    assert analyze_folder(scenario, tmp_path / "run", plots=False)["summary"] == meta["summary"]


# ------------------------------------------------------------------------------------- the progress bar

def test_a_short_run_shows_no_bar_and_a_long_one_does(capsys, monkeypatch):
    bar = ProgressBar(1000, "short")
    for ticks in (100, 500, 1000):
        bar.update_to(ticks)
    bar.write("[unit] WARNING: heard")
    bar.close()
    assert capsys.readouterr().err == "[unit] WARNING: heard\n"
    monkeypatch.setattr(ProgressBar, "DELAY", 0.0)
    bar = ProgressBar(1000, "long")
    bar.update_to(400)
    bar.update_to(1000)
    bar.close()
    err = capsys.readouterr().err
    assert "long" in err and "100%" in err and "1.00k/1.00k" in err


def test_a_recorder_closed_before_its_first_rows_leaves_a_stream_of_no_rows(tmp_path):
    """Nothing handed over (a run stopped at once): closing keeps nothing, the file reads back as no rows."""
    from types import SimpleNamespace
    (tmp_path / "run").mkdir()
    rec = recorder.Recorder(tmp_path / "run", SimpleNamespace(record=[], record_ticks=1))
    rec.columns = ["time", "a.x"]
    rec.begin()
    rec.close()
    columns, data = recorder.load_signals(tmp_path / "run")
    assert columns == ["time", "a.x"] and data.shape == (0, 2) and rec.rows_written == 0
