"""The Vision FMU's processing latency (latency_frames: frames computed within the step, in a worker thread or
in a worker process, and when that process starts) and tracker switches, through fmpy's C interface."""
import gc
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_driver import FmuDriver
from processes import worker_processes_of

from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.poses import pose_vector

H = 1 / 30
OUTPUTS = ("cam_p_G", "cam_q_G", "cam_p_O", "cam_q_O", "valid_G", "valid_O", "markers_G", "markers_O",
           "reprojection_G", "reprojection_O")


@pytest.fixture(scope="module")
def vision_fmu():
    """The Vision unit built into build/fmus (incremental), alone."""
    from telecosim.fmus.builder import DEFAULT_OUT, build_unit
    from telecosim.fmus.spec import FMUS_DIR, load_spec
    return build_unit(load_spec(FMUS_DIR / "robot_side" / "Vision" / "unit.yaml"), DEFAULT_OUT).path


def scene_inputs(k: int) -> dict:
    """The cell's start scene with the gripper sliding 2 mm per frame along the world x axis."""
    cfg = CellConfig()
    st = initial_state(cfg)
    T_G = st.T_world_G.copy()
    T_G[0, 3] += 0.002 * k
    v = {"C": pose_vector(st.T_world_C), "G": pose_vector(T_G), "O": pose_vector(cfg.T_world_object())}
    return {f"{pq}_W{b}": v[b][:3] if pq == "p" else v[b][3:] for b in "CGO" for pq in "pq"}


def vision_unit(path, tmp_path, name, **parameters) -> FmuDriver:
    unit = FmuDriver(path, tmp_path / name, instance_name=name)
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(parameters)
    unit.set(scene_inputs(0))
    unit.fmu.exitInitializationMode()
    return unit


def outputs(unit) -> dict:
    return {name: unit.get(name) for name in OUTPUTS + ("age_G", "age_O", "true_cam_p_G")}


def run_open_loop(unit, steps: int) -> list[dict]:
    """Outputs after initialization, then after each step k (inputs of frame k set before it)."""
    out = [outputs(unit)]
    for k in range(steps):
        unit.set(scene_inputs(k))
        unit.step(k * H, H)
        out.append(outputs(unit))
    return out


@pytest.mark.parametrize("mode, worker", [(0, 1), (1, 1), (1, 0), (1, 2)])
def test_latency_delivers_the_frame_of_t_at_t_plus_n_frames(vision_fmu, tmp_path, mode, worker):
    """latency_frames = 2 publishes at step k exactly (bit for bit) what latency 0 published at step k - 2, its
    ages 2 frames older; before that the initialization frame is held, ageing; the truth is always current.
    The same whether the frames are computed within the step, in the worker thread or in the worker process."""
    n, steps = 2, 8
    units = [vision_unit(vision_fmu, tmp_path, f"v{latency}", mode=mode, seed=4, latency_frames=latency,
                         worker=worker) for latency in (0, n)]
    try:
        now, late = (run_open_loop(u, steps) for u in units)
    finally:
        for u in units:
            u.close()
    assert not np.array_equal(now[1]["cam_p_G"], now[4]["cam_p_G"]), "the frames differ: the test can tell them apart"
    for j in range(1, steps + 1):                       # j - 1 = the step's index k, at time k H
        src = max(j - n, 0)                             # what latency 0 had published n steps before
        for name in OUTPUTS:
            np.testing.assert_array_equal(late[j][name], now[src][name], err_msg=f"{name} after step {j - 1}")
        for body in "GO":
            expected = now[src][f"age_{body}"] + ((j - 1) * H - (src - 1) * H if src else (j - 1) * H)
            np.testing.assert_allclose(late[j][f"age_{body}"], expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(late[j]["true_cam_p_G"], now[j]["true_cam_p_G"])
    assert late[steps]["age_G"][0] == pytest.approx(n * H) and late[steps]["valid_G"][0] == 1


WORKER_FAILURE_SCRIPT = """
import sys
import numpy as np
sys.path.insert(0, sys.argv[3])
from fmu_driver import FmuDriver
from test_vision_unit import scene_inputs, H
unit = FmuDriver(sys.argv[1], sys.argv[2], instance_name="camera_vision")
unit.initialize(latency_frames=1, worker=int(sys.argv[4]), **scene_inputs(0))
unit.step(0.0, H)
bad = scene_inputs(1)
bad["p_WG"] = [np.nan, 0.0, 1.0]        # the renderer cannot place a NaN pose: fails in the worker
unit.set(bad)
unit.step(H, H)                          # starts that frame and returns
print("STARTED", flush=True)
unit.set(scene_inputs(2))
try:
    unit.step(2 * H, H)                  # joins it: the worker's error is this step's error
except Exception as e:
    print("FAILED", e)
print("LOG", unit.errors())
unit.close()                             # terminate and free with the error state: no hang, no crash
print("CLOSED")
"""


@pytest.mark.parametrize("worker, where", [(1, "thread"), (2, "process")])
def test_a_failure_in_the_worker_is_a_step_error_naming_the_unit(vision_fmu, tmp_path, worker, where):
    # In a process of its own: pythonfmu can crash a host process in which other Python-backed instances
    # failed before (docs/units.md, known issues); the unit's behaviour is what is tested.
    from pathlib import Path
    here = Path(__file__).resolve().parent
    helpers = here.parents[1] / "helpers"
    run = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(helpers)!r})\n"
                          + WORKER_FAILURE_SCRIPT, str(vision_fmu), str(tmp_path / "x"), str(here), str(worker)],
                         capture_output=True, text=True, timeout=120, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    assert "STARTED" in run.stdout and "FAILED fmi2DoStep failed with status 3" in run.stdout, run.stdout
    log = run.stdout.split("LOG", 1)[1]
    assert "Vision instance 'camera_vision': step(t=0.0666" in log
    assert "the frame at t=0.0333" in log and f"failed in the worker {where}: ValueError" in log
    assert "CLOSED" in run.stdout


def worker_processes() -> set[int]:
    """Pids of this process's live worker processes (models/frame_pipeline.py's child command line)."""
    return worker_processes_of(os.getpid(), zombies=False)


@pytest.mark.parametrize("worker", [1, 2])
def test_terminate_and_reset_join_the_worker(vision_fmu, tmp_path, worker):
    """fmi2Terminate while a frame is in flight, fmi2Reset and a second run: the same outputs as the first.
    A worker process is gone after terminate, a new one serves the second run, none is left after free."""
    before = worker_processes()
    unit = vision_unit(vision_fmu, tmp_path, "v", latency_frames=1, seed=2, worker=worker)
    try:
        first = run_open_loop(unit, 3)
        children = worker_processes() - before
        assert len(children) == (worker == 2)
        unit.fmu.terminate()                 # frame 2 was still being computed
        assert not (worker_processes() & children), "the worker process outlived fmi2Terminate"
        unit.reset()
        unit.initialize(latency_frames=1, seed=2, worker=worker, **scene_inputs(0))
        assert len(worker_processes() - before) == (worker == 2)
        second = run_open_loop(unit, 3)
        assert unit.errors() == []
        for a, b in zip(first, second):
            for name in OUTPUTS:
                np.testing.assert_array_equal(a[name], b[name])
    finally:
        unit.close()
    assert worker_processes() - before == set(), "a worker process outlived fmi2FreeInstance"


def to_and_fro(k: int) -> int:
    """0, 1, ..., 40, 39, ..., 0, 1, ...: the gripper slides to and fro and stays in the image."""
    return 40 - abs(k % 80 - 40)


def run_to_and_fro(unit, steps: int) -> list[dict]:
    out = [outputs(unit)]
    for k in range(steps):
        unit.set(scene_inputs(to_and_fro(k)))
        unit.step(k * H, H)
        out.append(outputs(unit))
    return out


@pytest.mark.parametrize("mode, steps", [(0, 300), (1, 200)])
def test_every_worker_gives_the_in_step_outputs_bit_for_bit(vision_fmu, tmp_path, mode, steps):
    """A few hundred frames (noise stream, tracker state, ages): worker 1 (thread) and 2 (process) publish
    exactly what worker 0 (within the step) publishes, at every step."""
    runs = {}
    for worker in (0, 1, 2):
        unit = vision_unit(vision_fmu, tmp_path, f"w{worker}", mode=mode, seed=7, latency_frames=1, worker=worker)
        try:
            runs[worker] = run_to_and_fro(unit, steps)
            assert unit.errors() == []
        finally:
            unit.close()
    assert len({float(r["cam_p_G"][0]) for r in runs[0]}) > steps // 4, "the measurements change: a real check"
    for worker in (1, 2):
        for k, (a, b) in enumerate(zip(runs[0], runs[worker])):
            for name in a:
                np.testing.assert_array_equal(b[name], a[name], err_msg=f"worker {worker}: {name} after step {k}")


def test_the_worker_process_saves_the_frames_the_step_would(vision_fmu, tmp_path):
    """save_every with worker 2: the child writes the same PNG files, byte for byte, as worker 0."""
    saved = {}
    for worker in (0, 2):
        folder = tmp_path / f"frames{worker}"
        unit = vision_unit(vision_fmu, tmp_path, f"s{worker}", seed=3, latency_frames=1, worker=worker,
                           save_every=3, frames_dir=str(folder))
        try:
            run_to_and_fro(unit, 10)
        finally:
            unit.close()
        saved[worker] = {f.name: f.read_bytes() for f in sorted(folder.glob("*.png"))}
    # the initialization frame and the 10 frames published at steps 1..9 (latency 1): 10 frames, every 3rd
    assert sorted(saved[0]) == ["frame_000000_t0000.000.png", "frame_000003_t0000.067.png",
                                "frame_000006_t0000.167.png", "frame_000009_t0000.267.png"]
    assert saved[2] == saved[0]


def noise_in_corner(png: Path) -> float:
    """Fraction of the top-left 48 x 48 pixels (far from both bodies) that differ from the noise-free
    background: ~0.8 in a whole frame (noise of 2 grey levels), 0 where only the regions were rendered."""
    import cv2
    from telecosim.models.render import MarkerSceneRenderer
    background = MarkerSceneRenderer(seed=0).render(None, None, noise_std=0.0)[:48, :48]
    return float((cv2.imread(str(png))[:48, :48, 0] != background).mean())


@pytest.mark.parametrize("worker", [0, 2])
def test_with_render_regions_the_saved_frames_are_whole_images(vision_fmu, tmp_path, worker):
    """render_regions (default true) renders the tracked frames in parts, but every saved frame whole; the
    switch reaches the model (the outputs differ from render_regions = false: other noise in the regions)."""
    runs, noise = {}, {}
    for on in (True, False):
        folder = tmp_path / f"frames{worker}{on}"
        unit = vision_unit(vision_fmu, tmp_path, f"r{worker}{on}", seed=3, latency_frames=1, worker=worker,
                           save_every=3, frames_dir=str(folder), render_regions=on)
        try:
            runs[on] = run_to_and_fro(unit, 10)
        finally:
            unit.close()
        saved = sorted(folder.glob("*.png"))
        assert len(saved) == 4
        noise[on] = [noise_in_corner(f) for f in saved]
    assert min(noise[True]) > 0.5 and min(noise[False]) > 0.5, noise
    assert any(not np.array_equal(a["cam_p_G"], b["cam_p_G"]) for a, b in zip(runs[True], runs[False]))


@pytest.mark.parametrize("worker", [0, 2])
def test_lean_tracking_reaches_the_model_and_false_is_the_default(vision_fmu, tmp_path, worker):
    """lean_tracking = false publishes what the unit publishes without it, bit for bit; true, other estimates
    in some frames (ArUco's thresholds of the tracked frames find other candidates), all valid."""
    runs = {}
    for name, extra in (("unset", {}), ("false", {"lean_tracking": False}), ("true", {"lean_tracking": True})):
        unit = vision_unit(vision_fmu, tmp_path, f"l{worker}{name}", seed=3, latency_frames=1, worker=worker, **extra)
        try:
            runs[name] = run_to_and_fro(unit, 60)
        finally:
            unit.close()
    for a, b in zip(runs["unset"], runs["false"]):
        for key in OUTPUTS:
            np.testing.assert_array_equal(a[key], b[key])
    assert any(not np.array_equal(a[key], b[key]) for a, b in zip(runs["true"], runs["false"]) for key in OUTPUTS)
    assert all(o["valid_G"] and o["valid_O"] for o in runs["true"])


def test_cv_threads_sets_opencvs_threads_in_the_process_computing_the_frames(vision_fmu, tmp_path):
    """Worker 0: the frames are computed in this process, so cv_threads is OpenCV's count here after setup;
    a negative count is a parameter error naming it."""
    import cv2
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.fmus.fmi_python.pyunit import ParameterError
    before = cv2.getNumThreads()
    try:
        for n in (1, 2):
            unit = vision_unit(vision_fmu, tmp_path, f"t{n}", latency_frames=0, cv_threads=n)
            try:
                assert cv2.getNumThreads() == n
            finally:
                unit.close()
    finally:
        cv2.setNumThreads(before)
    unit = Vision(instance_name="v")
    unit.cv_threads = -1
    with pytest.raises(ParameterError, match=r"parameter 'cv_threads': must be >= 0 .*got -1"):
        unit.setup()


def test_worker_must_be_0_1_or_2():
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.fmus.fmi_python.pyunit import ParameterError
    unit = Vision(instance_name="v")
    unit.worker = 3
    with pytest.raises(ParameterError, match=r"parameter 'worker': must be 0 \(within the step\), 1 \(a worker "
                                             r"thread\), 2 \(a worker process\), got 3"):
        unit.setup()
    unit.worker, unit.worker_thread = 2, True
    with pytest.raises(ParameterError, match=r"parameter 'worker_thread': is true \(worker 1\) but worker is 2"):
        unit.setup()


def test_a_worker_process_without_a_python_to_start_is_a_parameter_error(monkeypatch, tmp_path):
    """In a host whose program is not a python and whose prefix has none: a clear error naming worker."""
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.fmus.fmi_python.pyunit import ParameterError
    monkeypatch.setattr(sys, "executable", str(tmp_path / "host"))
    monkeypatch.setattr(sys, "_base_executable", str(tmp_path / "host"), raising=False)
    for name in ("prefix", "exec_prefix", "base_prefix"):
        monkeypatch.setattr(sys, name, str(tmp_path / "nowhere"))
    unit = Vision(instance_name="v")
    unit.worker = 2
    with pytest.raises(ParameterError, match=r"parameter 'worker': 2 \(a worker process\) cannot be used here: "
                                             r"no python interpreter"):
        unit.setup()


@pytest.mark.parametrize("name, value", [("latency_frames", -1), ("full_search_every", -2)])
def test_a_negative_frame_count_is_a_parameter_error(name, value):
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.fmus.fmi_python.pyunit import ParameterError
    unit = Vision(instance_name="v")
    setattr(unit, name, value)
    with pytest.raises(ParameterError, match=rf"parameter '{name}': must be >= 0 .*got {value}"):
        unit.setup()


@pytest.mark.parametrize("track", [False, True])
def test_a_body_that_leaves_the_image_and_comes_back_is_measured_again(vision_fmu, tmp_path, track):
    """The gripper pushed out of the image for 1 s, then back where it was: valid again within 3 frames (with
    one frame of latency), and accurate; meanwhile held, not valid, ageing."""
    unit = vision_unit(vision_fmu, tmp_path, "v", latency_frames=1, track=track)
    try:
        def step(k, away):
            inputs = scene_inputs(0)
            if away:
                inputs["p_WG"] = inputs["p_WG"] + np.array([0.0, 2.0, 0.0])
            unit.set(inputs)
            unit.step(k * H, H)
        for k in range(3):
            step(k, False)
        for k in range(3, 33):
            step(k, True)
        assert unit.get("valid_G")[0] == 0 and unit.get("age_G")[0] > 0.9 and unit.get("valid_O")[0] == 1
        back = []
        for k in range(33, 40):
            step(k, False)
            back.append((unit.get("valid_G")[0], np.linalg.norm(unit.get("cam_p_G") - unit.get("true_cam_p_G"))))
        first = next(j for j, (valid, _) in enumerate(back) if valid)
        assert first <= 2 and all(valid and err < 2e-3 for valid, err in back[first:]), back
    finally:
        unit.close()


# -- worker 2 in the exported FMU, in hosts that are not this project's interpreter -----------------------------
EXPORT_DIR = Path(__file__).resolve().parents[2] / "export"

ISOLATED_DRIVER = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
reals = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
results = {}
for worker in (0, 2):
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"isolated{worker}")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([vr["worker"]], [worker])
    slave.exitInitializationMode()
    rows = []
    for k in range(20):
        slave.setReal([vr["p_WG[1]"]], [0.002 * k])
        slave.doStep(currentCommunicationPoint=k / 30, communicationStepSize=1 / 30)
        rows.append([float.hex(x) for x in slave.getReal(reals)])
    slave.terminate()
    slave.freeInstance()
    results[worker] = rows
print(json.dumps(results))
"""


@pytest.fixture(scope="module")
def exported_vision(tmp_path_factory) -> Path:
    from telecosim.orchestrator.fmi.export import export
    out = tmp_path_factory.mktemp("export") / "fmus"
    return {f.name: f.path for f in export(["Vision"], out, log=None).fmus}["Vision"]


def third_party_python(root: Path) -> Path:
    """A venv seeing our third-party packages but not this project (as tests/export/conftest.py makes)."""
    import sysconfig
    import venv
    venv.EnvBuilder(with_pip=False).create(root / "env")
    site = next((root / "env" / "lib").glob("python*/site-packages"))
    (site / "third_party.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    return root / "env" / "bin" / "python"


def test_the_exported_fmu_runs_worker_2_in_an_interpreter_without_the_project(exported_vision, tmp_path):
    """fmpy in a venv without this project: the child must take the FMU's bundled code (there is no other),
    and publish what worker 0 publishes, bit for bit."""
    python = third_party_python(tmp_path)
    probe = subprocess.run([str(python), "-c", "import importlib.util as u; print(u.find_spec('models'))"],
                           cwd=tmp_path, capture_output=True, text=True, encoding="utf-8")
    assert probe.stdout.strip() == "None", probe
    run = subprocess.run([str(python), "-c", ISOLATED_DRIVER, str(exported_vision)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300, encoding="utf-8")
    assert run.returncode == 0, run.stderr[-3000:]
    import json
    rows = json.loads(run.stdout.strip().splitlines()[-1])
    assert rows["0"][0] != rows["0"][-1] and rows["2"] == rows["0"]


def test_the_exported_fmu_runs_worker_2_in_the_c_host(exported_vision, tmp_path):
    """tests/export/host.c (no Python in the process: the FMU loads libpython, sys.executable is the exporting
    environment's python): worker 2 prints the outputs of worker 0, and the host exits cleanly."""
    import shutil
    from telecosim.fmus.builder.native import fmi_include_dir
    sys.path.insert(0, str(EXPORT_DIR))
    from export_helpers import BARE_ENV, HOST_SOURCE, extract, run_host
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip(f"no C compiler '{cc}'")
    host = tmp_path / "host"
    subprocess.run([cc, "-std=c99", "-O1", "-I", str(fmi_include_dir()), str(HOST_SOURCE), "-o", str(host), "-ldl"],
                   check=True)
    unzipdir = extract(exported_vision, tmp_path / "vision")
    outputs = ["cam_p_G[1]", "cam_p_G[2]", "cam_p_O[3]", "age_G", "markers_O"]
    runs = {w: run_host(host, unzipdir, 10, None, {"worker": w}, outputs, every=1, env=BARE_ENV,
                        extra=["--no-python"]) for w in (0, 2)}
    for w, run in runs.items():
        assert run.returncode == 0, (w, run.stderr[-3000:])
    assert runs[2].stdout == runs[0].stdout and runs[0].stdout.count("t=") == 10


# -- worker 2 started as soon as the parameters ask for it ---------------------------------------------------------
# before fmi2ExitInitializationMode, so that its start-up overlaps the loading of the other units; it serves the
# run bit for bit as one started at setup would, is stopped when the parameters stop asking for it, and is never
# left behind: not by fmi2FreeInstance before the end of initialization, not by a unit failing elsewhere during
# loading, not by Ctrl-C during loading.

SCENARIOS = Path(__file__).resolve().parents[3] / "scenarios"


def in_initialization_mode(path, tmp_path, name, **parameters) -> FmuDriver:
    unit = FmuDriver(path, tmp_path / name, instance_name=name)
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(parameters)
    return unit


def test_the_worker_starts_when_worker_2_is_set_and_serves_the_run_as_worker_0(vision_fmu, tmp_path):
    """Set in initialization mode, worker 2 has its process before fmi2ExitInitializationMode; the same
    process then computes the frames, and the outputs are worker 0's, bit for bit."""
    before = worker_processes()
    runs = {}
    for worker in (0, 2):
        unit = in_initialization_mode(vision_fmu, tmp_path, f"w{worker}", latency_frames=1, seed=5, worker=worker)
        try:
            started = worker_processes() - before
            assert len(started) == (worker == 2), "the worker process starts when the parameters are set"
            unit.set(scene_inputs(0))
            unit.fmu.exitInitializationMode()
            assert worker_processes() - before == started, "setup builds the vision object in that process"
            runs[worker] = run_open_loop(unit, 6)
            assert unit.errors() == []
        finally:
            unit.close()
    for k, (a, b) in enumerate(zip(runs[0], runs[2])):
        for name in a:
            np.testing.assert_array_equal(b[name], a[name], err_msg=f"{name} after step {k}")
    assert worker_processes() - before == set()


def test_values_set_before_initialization_mode_start_it_at_enter(vision_fmu, tmp_path):
    before = worker_processes()
    unit = FmuDriver(vision_fmu, tmp_path / "early", instance_name="early")
    try:
        unit.fmu.setupExperiment(startTime=0.0)
        unit.set(latency_frames=1, worker=2)
        assert worker_processes() - before == set(), "not before fmi2EnterInitializationMode"
        unit.fmu.enterInitializationMode()
        assert len(worker_processes() - before) == 1
        unit.set(scene_inputs(0))
        unit.fmu.exitInitializationMode()
        assert unit.errors() == [] and unit["valid_G"]
    finally:
        unit.close()
    assert worker_processes() - before == set()


@pytest.mark.parametrize("change", [{"worker": 0}, {"latency_frames": 0}, {"worker": 1}])
def test_a_worker_no_longer_asked_for_is_stopped_when_the_parameter_changes(vision_fmu, tmp_path, change):
    before = worker_processes()
    unit = in_initialization_mode(vision_fmu, tmp_path, "v", latency_frames=1, worker=2)
    try:
        assert len(worker_processes() - before) == 1
        unit.set(change)
        assert worker_processes() - before == set()
        unit.set(scene_inputs(0))
        unit.fmu.exitInitializationMode()
        assert unit.errors() == [] and worker_processes() - before == set()
    finally:
        unit.close()


def test_worker_thread_set_after_worker_2_stops_it_with_the_setup_error(vision_fmu, tmp_path):
    """worker_thread (a Boolean) contradicts worker 2: the setup error as before, and the process is gone."""
    before = worker_processes()
    unit = in_initialization_mode(vision_fmu, tmp_path, "v", latency_frames=1, worker=2)
    try:
        unit.set(worker_thread=True)
        with pytest.raises(Exception):
            unit.fmu.exitInitializationMode()
        assert any("parameter 'worker_thread': is true (worker 1) but worker is 2" in e for e in unit.errors())
        assert worker_processes() - before == set()
    finally:
        unit.close()


def test_free_before_the_end_of_initialization_leaves_no_worker(vision_fmu, tmp_path):
    """fmi2Terminate + fmi2FreeInstance (what the master does) stops it at once; fmi2FreeInstance alone drops
    the instance, whose worker ends when Python collects it (pythonfmu's instances are reference cycles)."""
    before = worker_processes()
    for terminate in (True, False):
        unit = in_initialization_mode(vision_fmu, tmp_path, f"free{terminate}", latency_frames=1, worker=2)
        assert len(worker_processes() - before) == 1
        if terminate:
            unit.fmu.terminate()
            assert worker_processes() - before == set(), "fmi2Terminate in initialization mode stops it"
        unit.fmu.freeInstance()
        unit.freed = True
        gc.collect()
        assert worker_processes() - before == set()


def test_a_worker_that_cannot_be_started_early_is_still_the_setup_parameter_error(monkeypatch, tmp_path):
    """No python to start the worker with: nothing started when worker 2 is set, the same ParameterError at
    setup as without the early start."""
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.fmus.fmi_python.pyunit import ParameterError
    monkeypatch.setattr(sys, "executable", str(tmp_path / "host"))
    monkeypatch.setattr(sys, "_base_executable", str(tmp_path / "host"), raising=False)
    for name in ("prefix", "exec_prefix", "base_prefix"):
        monkeypatch.setattr(sys, name, str(tmp_path / "nowhere"))
    unit = Vision(instance_name="v")
    vr = {s.name: s.vr for s in unit.spec.scalars}
    unit.enter_initialization_mode()
    unit.set_integer([vr["worker"], vr["latency_frames"]], [2, 1])
    assert unit.worker_pid is None
    with pytest.raises(ParameterError, match=r"parameter 'worker': 2 \(a worker process\) cannot be used here: "
                                             r"no python interpreter"):
        unit.setup()


# -- in the master ------------------------------------------------------------------------------------------------

def experiment1(tmp_path, **changes):
    from telecosim.orchestrator.front.runner import load_scenario
    document = {"extends": str(SCENARIOS / "experiment1.yaml"), "duration": 0.01, **changes}
    return load_scenario(document, origin=tmp_path / "short.yaml")


def test_a_unit_failing_after_vision_during_loading_leaves_no_worker(tmp_path, project_fmus, monkeypatch):
    """The camera fails to instantiate (after the Vision unit started its worker), then the gripper fails its
    initialization: each run fails naming the unit and the phase, and no worker process is left."""
    from telecosim.orchestrator.fmi import fmu_loader
    from telecosim.orchestrator.front.runner import run_in_memory
    before = worker_processes()
    instantiate = fmu_loader.LoadedUnit.instantiate
    seen = {}

    def failing(self):
        if self.name == "camera":
            seen["workers"] = worker_processes() - before
            raise RuntimeError("no camera today")
        return instantiate(self)
    monkeypatch.setattr(fmu_loader.LoadedUnit, "instantiate", failing)
    run = run_in_memory(experiment1(tmp_path))
    assert run.summary["failed_unit"] == "camera" and "instantiate: no camera today" in run.summary["error"]
    assert len(seen["workers"]) == 1, "the Vision unit had started its worker when the camera was instantiated"
    assert worker_processes() - before == set()
    monkeypatch.setattr(fmu_loader.LoadedUnit, "instantiate", instantiate)
    run = run_in_memory(experiment1(tmp_path, units={"gripper": {"parameters": {"k_G": -1.0}}}))
    assert run.summary["failed_unit"] == "gripper" and "initialization: " in run.summary["error"]
    assert "parameter 'k_G'" in run.summary["error"]
    assert worker_processes() - before == set()


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_ctrl_c_during_loading_leaves_no_worker(tmp_path, project_fmus):
    """SIGINT as soon as the run's Vision worker exists (the other units still loading): exit 1, no
    traceback, and the worker process ends too (it ignores SIGINT: its parent ends it)."""
    scenario = tmp_path / "long.yaml"
    scenario.write_text(f"extends: {SCENARIOS / 'experiment1.yaml'}\nduration: 3600\n", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.front.cli", "run", str(scenario), "--out",
                             str(tmp_path / "run"), "--quiet", "--no-plots", "--no-video"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8")
    try:
        deadline, child = time.monotonic() + 60, None
        while child is None and time.monotonic() < deadline and proc.poll() is None:
            found = worker_processes_of(proc.pid)
            child = next(iter(found), None)
            time.sleep(0.005)
        assert child is not None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err
    assert "fmi2Terminate" not in err, "a unit still in initialization mode is freed, not terminated"
    deadline = time.monotonic() + 10
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not alive(child), "the worker process outlived the interrupted run"


