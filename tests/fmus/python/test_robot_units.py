"""The robot-side FMUs through fmpy's C interface: validation, limits, parameter errors."""
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_driver import FmuDriver

from telecosim.models.cell import CellConfig, initial_state

ROBOT_UNITS = ("SlaveCell", "Vision", "GripperController", "CameraController", "ForceCues")


def Unit(path, tmp_path, parameters=None) -> FmuDriver:
    """A project FMU in initialization mode with ``parameters`` set (the shared tests/helpers/fmu_driver.py)."""
    unit = FmuDriver(path, tmp_path / path.stem, instance_name=path.stem)
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(parameters or {})
    return unit


@pytest.mark.parametrize("name", ROBOT_UNITS)
def test_robot_fmu_validates_and_documents_every_variable(project_fmus, name):
    path = project_fmus[name]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit, f"{v.name} has no unit"


def test_slave_cell_respects_speed_and_position_limits(project_fmus, tmp_path):
    q0 = initial_state(CellConfig()).q_G
    q_max = q0 + 0.3        # the cell wants 15 deg of margin at the start
    cell = Unit(project_fmus["SlaveCell"], tmp_path, {"q_max_G": q_max, "q_min_G": q0 - 1.0})
    cell.fmu.exitInitializationMode()
    try:
        assert np.allclose(cell.get("q_G"), q0, atol=1e-9)
        t = 0.0
        cell.set({"qd_G_cmd": [10.0, 0, 0, 0, 0, 0]})      # far above joint 1's 250 deg/s
        cell.fmu.doStep(t, 0.002)
        t += 0.002
        assert cell.get("qd_G")[0] == pytest.approx(math.radians(250.0))
        for _ in range(200):
            cell.fmu.doStep(t, 0.002)
            t += 0.002
        q = cell.get("q_G")
        assert q[0] == pytest.approx(q_max[0], abs=1e-12), "stops exactly at the limit"
        assert np.all(q <= q_max + 1e-12)
        assert cell.get("limit_G")[0] == 1.0
    finally:
        cell.close()


PARAMETER_ERROR_SCRIPT = """
import sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path, tmp = sys.argv[1], sys.argv[2]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tmp), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="ctrl")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setReal([vr["k_G"]], [-1.0])
try:
    fmu.exitInitializationMode()
except Exception as e:
    print("REJECTED", e)
fmu.freeInstance()
"""


def test_controller_rejects_bad_parameter_with_a_message(project_fmus, tmp_path):
    # In a process of its own: pythonfmu can crash a host process in which other Python-backed
    # instances failed before (see docs/units.md, known issues); the unit's behaviour is what we test.
    import subprocess
    import sys
    run = subprocess.run([sys.executable, "-c", PARAMETER_ERROR_SCRIPT, str(project_fmus["GripperController"]),
                          str(tmp_path / "x")], capture_output=True, text=True, timeout=120, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    assert "REJECTED fmi2ExitInitializationMode failed with status 3" in run.stdout
    assert "parameter 'k_G': must be >= 0 (0: primary task off), got -1.0" in run.stdout + run.stderr


def test_cues_zero_inside_thresholds_and_saturated(project_fmus, tmp_path):
    q0 = initial_state(CellConfig()).q_G
    cues = Unit(project_fmus["ForceCues"], tmp_path, {"q_min": q0 - 0.6, "q_max": q0 + 0.6, "q_th": 0.3,
                                                      "k_H": 1000.0, "f_max": 5.0})
    cues.set({"q_G": q0, "d": 0.4, "s": [0.0, 0.0, 1.0]})
    cues.fmu.exitInitializationMode()
    try:
        cues.fmu.doStep(0.0, 0.002)
        assert cues.get("H")[0] == 0.0 and np.all(cues.get("f") == 0.0)
        q = q0.copy()
        q[5] += 0.55                       # joint 6 deep in its cue zone
        cues.set({"q_G": q})
        cues.fmu.doStep(0.002, 0.002)
        f = cues.get("f")
        assert cues.get("H")[0] > 0 and np.max(np.abs(f)) == pytest.approx(5.0)
        assert f[1] < 0, "rolling back (negative lambda_2) lowers H: the roll cue points that way"
    finally:
        cues.close()


@pytest.mark.parametrize("mode", [0, 1])
def test_vision_measures_the_start_scene_in_both_modes(project_fmus, tmp_path, mode):
    from telecosim.models.poses import pose_vector
    cfg = CellConfig()
    st = initial_state(cfg)
    vision = Unit(project_fmus["Vision"], tmp_path, {})
    vision.set(mode=mode)
    inputs = {"p_WC": pose_vector(st.T_world_C)[:3], "q_WC": pose_vector(st.T_world_C)[3:],
              "p_WG": pose_vector(st.T_world_G)[:3], "q_WG": pose_vector(st.T_world_G)[3:],
              "p_WO": pose_vector(cfg.T_world_object())[:3], "q_WO": pose_vector(cfg.T_world_object())[3:]}
    vision.set(inputs)
    vision.fmu.exitInitializationMode()
    try:
        for k in range(5):
            vision.fmu.doStep(k / 30, 1 / 30)
        assert vision.get("valid_G")[0] == 1 and vision.get("valid_O")[0] == 1
        assert np.linalg.norm(vision.get("cam_p_G") - vision.get("true_cam_p_G")) < 0.01
        assert np.linalg.norm(vision.get("cam_p_O") - vision.get("true_cam_p_O")) < 0.01
        assert vision.get("markers_G")[0] >= 1 and vision.get("markers_O")[0] >= 1
    finally:
        vision.close()


def _zeros_in_initialization(unit):
    """Into initialization mode with every Real input at 0, as a master may leave them."""
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    inputs = [v.valueReference for v in unit.md.modelVariables if v.causality == "input" and v.type == "Real"]
    unit.fmu.setReal(inputs, [0.0] * len(inputs))


@pytest.mark.parametrize("name", ROBOT_UNITS + ("PassivityObserver",))
def test_initialization_takes_the_zeros_a_master_may_give(project_fmus, tmp_path, name):
    """A master may set every input to 0 and read the outputs before any value has propagated (libcosim does):
    the unit initializes and its outputs are finite; nothing is commanded (issue 14.2)."""
    unit = FmuDriver(project_fmus[name], tmp_path / name, instance_name=name)
    try:
        _zeros_in_initialization(unit)
        outputs = [v for v in unit.md.modelVariables if v.causality == "output" and v.type == "Real"]
        values = unit.fmu.getReal([v.valueReference for v in outputs])
        unit.fmu.exitInitializationMode()
        assert not unit.errors() and all(math.isfinite(x) for x in values)
        commanded = [v.name for v, x in zip(outputs, values) if v.name.startswith(("qd_", "v_", "w_")) and x != 0.0]
        assert not commanded, commanded
    finally:
        unit.close()


@pytest.mark.parametrize("name", ("Vision", "GripperController", "CameraController"))
def test_a_step_before_the_first_exchange_holds(project_fmus, tmp_path, name):
    """fmpy.ssp (issue 29) steps every unit once before it exchanges any value: the units that read pose
    estimates get zeros in their first step too. They hold (nothing measured, nothing commanded) and step on
    without an error, and their outputs stay finite."""
    unit = FmuDriver(project_fmus[name], tmp_path / name, instance_name=name)
    try:
        _zeros_in_initialization(unit)
        unit.fmu.exitInitializationMode()
        for k in range(3):
            unit.fmu.doStep(k * 0.002, 0.002)
        outputs = [v for v in unit.md.modelVariables if v.causality == "output" and v.type in ("Real", "Boolean")]
        values = {v.name: (unit.fmu.getReal if v.type == "Real" else unit.fmu.getBoolean)([v.valueReference])[0]
                  for v in outputs}
        assert not unit.errors() and all(math.isfinite(float(x)) for x in values.values())
        commanded = [n for n, x in values.items() if n.startswith(("qd_", "v_", "w_")) and x != 0.0]
        assert not commanded, commanded
        held = {n: x for n, x in values.items() if n in ("holding", "valid_G", "valid_O")}
        assert held and all(bool(x) == (n == "holding") for n, x in held.items()), held
    finally:
        unit.close()
