"""What a short run's start does and does not do (issue 30): the heavy packages imported only where used, and
the work a build or a cache already did not repeated (installed versions, the build's staleness check, the
units' declarations, the recording read back after the run), each cache giving what the work would.

The start-up time itself is measured by benchmarks/startup.py, never here."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from telecosim import paths
from telecosim.fmus import builder
from telecosim.fmus.spec import load_spec, project_spec
from telecosim.orchestrator.core import recorder
from telecosim.orchestrator.front.cli import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
HAPTIC = ROOT / "scenarios" / "haptic_loop.yaml"
# the packages a run imports only where it uses them (the video and the plots, the robot's models, the sweep)
HEAVY = ("matplotlib", "pyarrow", "cv2", "dartpy", "pinocchio", "dask", "distributed", "tqdm", "PIL", "pandas")

# the project's modules that only a run loading its units needs (validate loads none), and the video's
RUN_ONLY = ("telecosim.orchestrator.core.execution", "telecosim.orchestrator.core.native_loop",
            "telecosim.orchestrator.fmi.fmu_loader", "telecosim.fmus.builder.native", "telecosim.fmus.builder.python")
VIDEO = ("telecosim.orchestrator.post.animation", "telecosim.models.poses")

# Runs telecosim's command line in this process, then prints which of HEAVY (and importlib.metadata) it imported,
# and which of the modules named (RUN_ONLY, VIDEO).
COMMAND = r"""
import json, sys
from telecosim.orchestrator.front.cli import main
code = main(sys.argv[2:])
heavy = set(json.loads(sys.argv[1]))
print(json.dumps({"exit": code, "heavy": sorted({m.split(".")[0] for m in sys.modules} & heavy),
                  "modules": sorted(set(sys.modules) & set(json.loads(sys.argv[1]))),
                  "metadata": "importlib.metadata" in sys.modules}))
"""


def command_imports(tmp_path, *argv) -> dict:
    asked = list(HEAVY + RUN_ONLY + VIDEO)
    proc = subprocess.run([sys.executable, "-c", COMMAND, json.dumps(asked), *map(str, argv)], cwd=tmp_path,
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
    assert not set(VIDEO) & set(found["modules"]), "no robot side: no video, told without the animation's module"
    assert set(RUN_ONLY[:3]) <= set(found["modules"]), "the check above sees the run's own modules"
    assert not set(RUN_ONLY[3:]) & set(found["modules"]), "current FMUs: no builder imported"
    meta = json.loads((tmp_path / "run" / recorder.METADATA_FILE).read_text(encoding="utf-8"))
    assert meta["video_skipped"] == "no robot side: no SlaveCell unit"
    assert {name: recorder.sha256(Path(u["fmu"])) for name, u in meta["fmus"].items()} == \
        {name: u["sha256"] for name, u in meta["fmus"].items()}, "the FMUs' digests are their archives'"


def test_a_haptic_run_recorded_as_csv_imports_none_of_them(tmp_path):
    found = command_imports(tmp_path, "run", HAPTIC, "--out", tmp_path / "run", "--no-plots", "--quiet",
                           "--format", "csv")
    assert found["exit"] == 0 and found["heavy"] == []


def test_validate_imports_none_of_them_nor_the_run_s_machinery(tmp_path):
    """validate loads no unit: neither the master, the native loop, the FMU loader nor a builder (fmpy's own
    C interface comes with its package: ``import fmpy.model_description`` runs fmpy/__init__.py)."""
    found = command_imports(tmp_path, "validate", HAPTIC)
    assert found["exit"] == 0 and found["heavy"] == []
    assert found["modules"] == [], "validate imports only the loading and the checks"


def test_the_exit_collects_none_of_what_a_command_leaves(tmp_path):
    """The objects left at the exit are frozen (the interpreter's last collection skips them), after main
    returned: a handler registered before main runs after main's (atexit: last in, first out)."""
    code = ("import atexit, gc, sys; atexit.register(lambda: print('frozen', gc.get_freeze_count())); "
            "from telecosim.orchestrator.front.cli import main; code = main(sys.argv[1:]); "
            "print('before the exit', gc.get_freeze_count()); sys.exit(code)")
    proc = subprocess.run([sys.executable, "-c", code, "validate", str(HAPTIC)], cwd=tmp_path, capture_output=True,
                          text=True, encoding="utf-8", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    before, frozen = (int(line.split()[-1]) for line in proc.stdout.strip().splitlines()[-2:])
    assert before == 0 and frozen > 10_000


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


def _unit_copy(tmp_path, name: str, monkeypatch):
    """A copy of the project unit ``name``'s folder (its role's folder name kept), outside the repository:
    the fingerprint names its inputs from the file system's root."""
    monkeypatch.setattr(builder, "PROJECT_ROOT", Path("/"))
    source = project_spec(name).source_dir
    folder = tmp_path / "units" / source.parent.name / name
    folder.mkdir(parents=True)
    for f in source.iterdir():
        if f.is_file():
            (folder / f.name).write_bytes(f.read_bytes())
    return folder


def test_a_current_fmu_is_known_by_its_stamp_without_its_declaration_and_an_edit_is_seen(tmp_path, monkeypatch):
    """``build_project_unit``: a current unit's declaration is not parsed (nor is its builder imported); an
    edited declaration or model.c, a header added beside them, another project version or $CC rebuilds."""
    folder, out = _unit_copy(tmp_path, "PSPM", monkeypatch), tmp_path / "fmus"
    parsed = []
    monkeypatch.setattr(builder, "project_spec", lambda name: parsed.append(name) or load_spec(folder / "unit.yaml"))

    def build():
        count = len(parsed)
        return builder.build_project_unit("PSPM", out).rebuilt, len(parsed) - count

    assert build() == (True, 1)                     # no FMU yet
    assert build() == (False, 0)                    # current by the stamp alone: nothing parsed
    for edit in (lambda: (folder / "unit.yaml").write_text((folder / "unit.yaml").read_text(encoding="utf-8")
                                                           .replace("\ndescription: >-\n", "\ndescription: >-\n  EDITED\n", 1),
                                                           encoding="utf-8"),
                 lambda: (folder / "model.c").write_bytes((folder / "model.c").read_bytes() + b"\n/* edited */\n"),
                 lambda: (folder / "extra.h").write_text("/* a header added */\n", encoding="utf-8")):
        edit()
        assert not builder.stamped_current("PSPM", out)
        assert build() == (True, 1), "an edited input: parsed and rebuilt"
        assert build() == (False, 0)
    os.utime(folder / "model.c", ns=(0, (folder / "model.c").stat().st_mtime_ns + 10**9))
    assert build() == (False, 1), "touched without an edit: parsed, the same fingerprint, not rebuilt"
    assert build() == (False, 0)
    monkeypatch.setattr(builder, "project_version", lambda: "0.0.0+another")
    assert build() == (True, 1), "another project version"
    monkeypatch.setattr(builder, "PROJECT_ROOT", ROOT)
    assert not builder.stamped_current("PSPM", out), "a record taken for another checkout names other files"
    monkeypatch.setattr(builder, "PROJECT_ROOT", Path("/"))
    assert builder.stamped_current("PSPM", out)
    monkeypatch.setenv("CC", "gcc")
    assert not builder.stamped_current("PSPM", out), "another $CC"
    (out / "PSPM.fmu").write_bytes(b"not the unit")
    assert not builder.stamped_current("PSPM", out), "an FMU replaced"


def test_a_python_unit_s_stamp_sees_its_unit_py_and_a_file_added_to_its_tree(tmp_path, monkeypatch):
    folder, out = _unit_copy(tmp_path, "PassivityObserver", monkeypatch), tmp_path / "fmus"
    spec = load_spec(folder / "unit.yaml")
    monkeypatch.setattr(builder, "project_spec", lambda name: load_spec(folder / "unit.yaml"))
    assert builder.build_unit(spec, out).rebuilt and builder.stamped_current("PassivityObserver", out)
    source = folder / "unit.py"
    source.write_text(source.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    assert not builder.stamped_current("PassivityObserver", out), "an edited unit.py"
    assert builder.build_project_unit("PassivityObserver", out).rebuilt
    assert builder.stamped_current("PassivityObserver", out)
    (folder / "data").mkdir()                        # a folder of the unit's tree: bundled with it
    assert not builder.stamped_current("PassivityObserver", out)
    assert not builder.build_project_unit("PassivityObserver", out).rebuilt   # an empty folder bundles nothing
    (folder / "data" / "table.txt").write_text("1 2 3\n", encoding="utf-8")
    assert not builder.stamped_current("PassivityObserver", out), "a file added to the unit's tree"
    assert builder.build_project_unit("PassivityObserver", out).rebuilt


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


# ------------------------------------------------------------------------------------- the FMU caches

from telecosim.orchestrator.fmi import fmu_cache, fmu_loader   # noqa: E402


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """Both FMU caches in a folder of this test's own, on; the archive reads and extractions counted."""
    root = tmp_path / "cache"
    monkeypatch.setattr(fmu_cache, "cache_root", lambda: root)
    monkeypatch.delenv(fmu_cache.ENV, raising=False)
    counts = {"read": 0, "extract": 0}
    import fmpy
    read, extract = fmpy.read_model_description, fmu_loader.safe_extract

    def counted_read(*args, **kwargs):
        counts["read"] += 1
        return read(*args, **kwargs)

    def counted_extract(*args, **kwargs):
        counts["extract"] += 1
        return extract(*args, **kwargs)
    monkeypatch.setattr(fmpy, "read_model_description", counted_read)
    monkeypatch.setattr(fmu_loader, "safe_extract", counted_extract)
    return type("Cache", (), {"root": root, "counts": counts})


def _haptic_run():
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
    return run_in_memory(load_scenario({"extends": str(HAPTIC), "duration": 2.0}, origin=HAPTIC.with_name("x.yaml")))


def test_a_second_run_reads_and_extracts_no_fmu_and_the_results_are_the_same(cache, monkeypatch):
    first = _haptic_run()
    assert cache.counts == {"read": 3, "extract": 3}
    entries = sorted(p.name for p in (cache.root / fmu_cache.EXTRACTED).iterdir())
    assert len(entries) == 3 and all(name.endswith("-0") for name in entries)
    second = _haptic_run()
    assert cache.counts == {"read": 3, "extract": 3}, "the second run takes the checked descriptions and folders"
    monkeypatch.setenv(fmu_cache.ENV, "0")
    off = _haptic_run()
    assert cache.counts == {"read": 6, "extract": 6}, "TELECOSIM_FMU_CACHE=0: read and extracted as before"
    for run in (second, off):
        assert run.columns == first.columns and np.array_equal(run.data.view(np.uint64), first.data.view(np.uint64))
        assert run.summary["channels"] == first.summary["channels"]


def test_every_project_unit_s_description_from_the_cache_is_the_one_read(cache, project_fmus):
    from telecosim.orchestrator.core.resolve import read_interface
    for name, path in project_fmus.items():
        if Path(path).suffix != ".fmu":
            continue
        read = read_interface(path)
        cached = read_interface(path)
        assert cached.md is not read.md and cached.digest == read.digest == recorder.sha256(path)
        assert fmu_cache.encode(cached.md) == fmu_cache.encode(read.md), name
        assert [(v.name, v.valueReference, v.type, v.causality, v.start) for v in cached.md.modelVariables] == \
            [(v.name, v.valueReference, v.type, v.causality, v.start) for v in read.md.modelVariables]
    assert cache.counts["read"] == len([p for p in project_fmus.values() if Path(p).suffix == ".fmu"])


def test_an_fmi3_description_with_arrays_comes_back_whole(cache, tmp_path):
    sys.path.insert(0, str(ROOT / "tests" / "orchestrator"))
    try:
        from test_fmi3_import import UNITS, _fmu
    finally:
        sys.path.pop(0)
    from telecosim.orchestrator.core.resolve import read_interface
    fmu = _fmu(tmp_path, "Foreign3", [UNITS / "Foreign3" / "foreign3.c", UNITS / "Foreign3" / "stubs3.c"],
               UNITS / "Foreign3" / "modelDescription.xml", "x86_64-linux")
    read, cached = read_interface(fmu), read_interface(fmu)
    assert cache.counts["read"] == 1
    elements = [v for v in cached.md.modelVariables if getattr(v, "array", None) is not None]
    assert elements and all(isinstance(v, fmu_loader.ArrayElement) for v in elements)
    assert fmu_cache.encode(cached.md) == fmu_cache.encode(read.md)
    assert cached.vectors.keys() == read.vectors.keys()
    assert [(v.name, v.element, v.array_size, v.type, v.valueReference) for v in elements] == \
        [(v.name, v.element, v.array_size, v.type, v.valueReference)
         for v in read.md.modelVariables if getattr(v, "array", None) is not None]


def _pspm_copy(tmp_path, project_fmus) -> Path:
    fmu = tmp_path / "PSPM.fmu"
    fmu.write_bytes(Path(project_fmus["PSPM"]).read_bytes())
    return fmu


def _rezip(fmu: Path, change) -> None:
    """The archive rewritten with ``change(name, data) -> data`` applied to each entry, its times kept."""
    import zipfile
    times = fmu.stat()
    with zipfile.ZipFile(fmu) as zf:
        entries = [(info, zf.read(info)) for info in zf.infolist()]
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in entries:
            zf.writestr(info, change(info.filename, data))
    os.utime(fmu, ns=(times.st_atime_ns, times.st_mtime_ns))


def test_a_changed_fmu_is_read_and_extracted_again(cache, tmp_path, project_fmus):
    from telecosim.orchestrator.core.resolve import read_interface
    fmu = _pspm_copy(tmp_path, project_fmus)
    first = read_interface(fmu)
    read_interface(fmu)
    assert cache.counts["read"] == 1
    _rezip(fmu, lambda name, data: data.replace(b"Passive", b"PASSIVE") if name == "modelDescription.xml" else data)
    changed = read_interface(fmu)                 # the same name and time, another content
    assert cache.counts["read"] == 2 and changed.digest != first.digest
    assert changed.md.description != first.md.description and "PASSIVE" in changed.md.description
    folders = fmu_cache.UnitFolders()
    path = folders.folder(fmu, changed.digest, "pspm")
    assert b"PASSIVE" in (path / "modelDescription.xml").read_bytes()
    folders.close()
    with pytest.raises(fmu_loader.BadFmu, match="changed since the scenario was checked"):
        fmu_cache.UnitFolders().folder(fmu, first.digest, "pspm")    # checked as one content, now another


def test_a_tampered_folder_is_extracted_again_and_one_in_use_is_left_alone(cache, tmp_path, project_fmus):
    fmu = _pspm_copy(tmp_path, project_fmus)
    digest = fmu_cache.archive_digest(fmu)[0]
    lease = fmu_cache.lease_folder(fmu, digest)
    binary = next((lease.path / "binaries" / "linux64").iterdir())
    original = binary.read_bytes()
    lease.release()
    assert cache.counts["extract"] == 1
    for tamper in (lambda: binary.write_bytes(original[:-1] + b"\0"),          # a changed byte
                   lambda: (binary.parent / "extra.so").write_bytes(b"x"),    # a file added
                   lambda: os.symlink("/etc/passwd", binary.parent / "link"),      # a link
                   lambda: os.symlink(tmp_path, binary.parent / "folder")):     # a link to a folder
        os.chmod(binary.parent, 0o755)
        if binary.exists():
            os.chmod(binary, 0o644)
        tamper()
        assert not fmu_cache.verify(lease.path.parent, digest)
        before = cache.counts["extract"]
        lease = fmu_cache.lease_folder(fmu, digest)
        assert cache.counts["extract"] == before + 1, "a changed folder is never loaded: extracted again"
        assert binary.read_bytes() == original and sorted(p.name for p in binary.parent.iterdir()) == [binary.name]
        lease.release()
    holder = fmu_cache.lease_folder(fmu, digest)      # in use: a changed copy there is not removed under it
    os.chmod(binary.parent, 0o755)
    (binary.parent / "extra.so").write_bytes(b"x")
    import subprocess as sp
    child = sp.run([sys.executable, "-c", _LEASE_CHILD, str(cache.root), str(fmu), digest, "0"],
                   capture_output=True, text=True, encoding="utf-8", timeout=120)
    assert child.returncode == 0, child.stderr
    assert json.loads(child.stdout)["lease"] is None, "another process leaves the held folder and extracts privately"
    assert (binary.parent / "extra.so").exists()
    holder.release()


def test_a_tampered_description_is_not_taken(cache, tmp_path, project_fmus):
    from telecosim.orchestrator.core.resolve import read_interface
    fmu = _pspm_copy(tmp_path, project_fmus)
    read_interface(fmu)
    (stored,) = (cache.root / fmu_cache.DESCRIPTIONS).glob("*.json")
    document = json.loads(stored.read_text(encoding="utf-8"))
    document["objects"][0][0] = "builtins.eval"            # a class that is not fmpy's
    stored.write_text(json.dumps(document), encoding="utf-8")
    assert read_interface(fmu).md.coSimulation.modelIdentifier == "PSPM" and cache.counts["read"] == 2
    os.chmod(stored, 0o666)                               # writable by others: not trusted
    assert read_interface(fmu) and cache.counts["read"] == 3


def test_a_cache_others_can_write_is_not_used(cache, tmp_path, project_fmus):
    fmu = _pspm_copy(tmp_path, project_fmus)
    (cache.root / fmu_cache.EXTRACTED).mkdir(parents=True)
    os.chmod(cache.root / fmu_cache.EXTRACTED, 0o777)
    assert fmu_cache.lease_folder(fmu, None) is None
    folders = fmu_cache.UnitFolders()
    path = folders.folder(fmu, None, "pspm")
    assert cache.root not in path.parents and (path / "modelDescription.xml").is_file()
    folders.close()
    assert not path.exists()


def test_two_instances_of_one_fmu_get_two_copies(cache, tmp_path, project_fmus):
    fmu = _pspm_copy(tmp_path, project_fmus)
    folders = fmu_cache.UnitFolders()
    a, b = folders.folder(fmu, None, "a"), folders.folder(fmu, None, "b")
    assert a != b and a.parent.name.endswith("-0") and b.parent.name.endswith("-1")
    folders.close()
    again = fmu_cache.UnitFolders()
    assert again.folder(fmu, None, "a") == a and cache.counts["extract"] == 2
    again.close()


_LEASE_CHILD = r"""
import json, os, sys, time
from pathlib import Path
from telecosim.orchestrator.fmi import fmu_cache, fmu_loader
root, fmu, digest, wait = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
fmu_cache.cache_root = lambda: root
extract, extracted = fmu_loader.safe_extract, []
def slow(*args, **kwargs):                 # both processes inside their extraction at once
    out = extract(*args, **kwargs)
    extracted.append(1)
    time.sleep(1.0 if wait else 0.0)
    return out
fmu_loader.safe_extract = slow
if wait:                                   # both ready (imported), then both at once
    (root.parent / f"ready-{os.getpid()}").write_text("", encoding="utf-8")
    while not (root.parent / "go").exists():
        time.sleep(0.005)
lease = fmu_cache.lease_folder(fmu, digest)
print(json.dumps({"lease": None if lease is None else str(lease.path), "extracted": len(extracted),
                  "verified": lease is not None and fmu_cache.verify(lease.path.parent, digest)}))
"""


def test_two_processes_extracting_at_once_end_with_one_whole_folder(cache, tmp_path, project_fmus):
    fmu = _pspm_copy(tmp_path, project_fmus)
    digest = fmu_cache.archive_digest(fmu)[0]
    children = [subprocess.Popen([sys.executable, "-c", _LEASE_CHILD, str(cache.root), str(fmu), digest, "1"],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8") for _ in range(2)]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("ready-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    (tmp_path / "go").write_text("", encoding="utf-8")
    results = []
    for child in children:
        out, err = child.communicate(timeout=120)
        assert child.returncode == 0, err
        results.append(json.loads(out))
    assert [r["extracted"] for r in results] == [1, 1], "both extracted, one rename won"
    assert results[0]["lease"] == results[1]["lease"] and all(r["verified"] for r in results)
    assert sorted(p.name for p in (cache.root / fmu_cache.EXTRACTED).iterdir()) == [f"{digest}-0"]


def test_a_sweep_run_keeps_the_fingerprint_of_what_it_ran_without_parsing_it_again(tmp_path, monkeypatch):
    from telecosim.orchestrator.front import sweep
    point_sweep = sweep.parse_sweep(ROOT / "scenarios" / "sweeps" / "haptic_variants.yaml")
    point_sweep["duration"] = 0.5
    point = sweep.run_points(point_sweep)[1]
    text, mapping, layers = (sweep.run_document(point_sweep, point, 1), sweep.run_mapping(point_sweep, point, 1),
                             sweep.run_layers(point_sweep, point))
    assert layers, "a point of a sweep over variants: its scenario extends a layer in its folder"
    parsed = []
    tree = sweep.load_scenario_tree
    monkeypatch.setattr(sweep, "load_scenario_tree", lambda *a, **k: parsed.append(a) or tree(*a, **k))
    result = sweep.execute_run(text, str(tmp_path / "run"), mapping, layers)
    assert result["completed"], result["error"]
    assert parsed == [], "the run's tree is the one it loaded"
    kept = json.loads((tmp_path / "run" / "metadata.json").read_text(encoding="utf-8"))["sweep_fingerprint"]
    monkeypatch.undo()
    assert kept == sweep.fingerprint(tmp_path / "run" / "scenario.yaml")   # what a resumed sweep compares
