"""The Python-backed units as FMI 3.0 Co-Simulation (issue 29): `telecosim export` writes fmi3/<Name>.fmu for
every Python unit (Vision and its String parameter included), the unit's own FMI 2.0 FMU plus the FMI 3.0
modelDescription and fmus/fmi_python/export_shim3.c's library, an FMI 3.0 layer over the unit's 2.0 front end.
So both versions run the same Python chain: the same outputs bit for bit, in a Python host (fmpy), in a C host
without Python and in our master (a short experiment 1 with either Vision)."""
from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from export_helpers import extract, model_description, run_host
from telecosim.fmus.spec import all_specs

ROOT = Path(__file__).resolve().parents[2]
SPECS = {s.name: s for s in all_specs() if s.kind == "python"}
WITH_FMI3 = list(SPECS)                 # every Python unit
STEPS = 20


def fmi3_copy(exported, name):
    return next(path for path, _ in exported["result"].fmi3 if path.stem == name)


def test_every_python_unit_has_a_valid_fmi3_copy(exported):
    copies = {path.stem: problems for path, problems in exported["result"].fmi3 if path.stem in SPECS}
    assert sorted(copies) == sorted(WITH_FMI3) and len(WITH_FMI3) >= 6 and "Vision" in copies
    assert all(problems == [] for problems in copies.values()), copies
    for name in WITH_FMI3:
        md = model_description(fmi3_copy(exported, name))
        assert md.fmiVersion == "3.0" and not md.coSimulation.canGetAndSetFMUstate
        two = {v.name: (v.valueReference, v.causality) for v in model_description(exported[name]).modelVariables}
        three = {v.name: (v.valueReference, v.causality) for v in md.modelVariables if v.name != "time"}
        assert three == two, name     # the same names and value references: scenarios address either


def test_visions_string_parameter_is_an_fmi3_string_with_a_start_element(exported):
    """FMI 3.0 writes a String's start as a <Start value=".."/> child (fmpy reads it as the start)."""
    md = model_description(fmi3_copy(exported, "Vision"))
    frames_dir = next(v for v in md.modelVariables if v.name == "frames_dir")
    assert (frames_dir.type, frames_dir.causality, frames_dir.start) == ("String", "parameter", "")
    import zipfile
    with zipfile.ZipFile(fmi3_copy(exported, "Vision")) as zf:
        text = zf.read("modelDescription.xml").decode()
    assert '<Start value="" />' in text and "<String " in text


def _string_at_vr(slave, vr):
    """fmi3GetString's raw pointer for ``vr`` (fmpy's getString decodes at once, so the pointer is never seen)."""
    from fmpy.fmi3 import fmi3String, fmi3ValueReference
    out = (ctypes.c_void_p * 1)()
    status = slave.fmi3GetString(slave.component, (fmi3ValueReference * 1)(vr), 1,
                                 ctypes.cast(out, ctypes.POINTER(fmi3String)), 1)
    assert status == 0
    return out[0]


def test_strings_set_come_back_and_stay_valid_until_the_next_get_string(exported, tmp_path):
    """fmi3SetString/fmi3GetString reach the unit's attribute (XML-special and non-ASCII characters included);
    the returned pointer is the layer's own copy, still readable after other calls and a step; a NULL string is
    refused with the reason."""
    from fmpy.fmi3 import FMU3Slave, fmi3String, fmi3ValueReference
    unzipdir = extract(fmi3_copy(exported, "Vision"), tmp_path / "vision")
    md = model_description(unzipdir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages = []
    slave = FMU3Slave(guid=md.guid, unzipDirectory=str(unzipdir), modelIdentifier="Vision", instanceName="v")
    slave.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
    try:
        assert slave.getString([vr["frames_dir"]]) == [""]
        raw_set = slave.dll.fmi3SetString       # fmpy's own wrapper raises before the log can be read
        assert raw_set(slave.component, (fmi3ValueReference * 1)(vr["frames_dir"]), ctypes.c_size_t(1),
                       (fmi3String * 1)(None), ctypes.c_size_t(1)) == 3       # fmi3Error
        assert any("fmi3SetString: values[0] (value reference %d) is NULL" % vr["frames_dir"] in m
                   for m in messages), messages
        value = str(tmp_path / 'frames & <"§">')
        slave.setString([vr["frames_dir"]], [value])
        pointer = _string_at_vr(slave, vr["frames_dir"])
        slave.setFloat64([vr["noise_px"]], [0.5])
        slave.getInt32([vr["mode"], vr["seed"]])
        slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        slave.doStep(0.0, float(md.defaultExperiment.stepSize))
        assert ctypes.string_at(pointer).decode() == value
        assert slave.getString([vr["frames_dir"]]) == [value]
    finally:
        slave.terminate()
        slave.freeInstance()


def sine_inputs(md, stop: float):
    """A sine about its start value on every Real input, different per input, sampled finely (fmpy
    interpolates): the units see moving, valid inputs (a camera point stays in front of the camera)."""
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type in ("Real", "Float64")]
    names = [v.name for v in inputs]
    t = np.linspace(0.0, stop, 201)
    rows = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    rows["time"] = t
    for k, v in enumerate(inputs):
        start = float(v.start or 0.0)   # 5 % about a nonzero start; +-2 (rad: joints into their limits' zones) about 0
        rows[v.name] = start + (0.05 * abs(start) if start else 2.0) * np.sin(2 * np.pi * (k + 1) * t / stop)
    return rows


@pytest.mark.parametrize("name", WITH_FMI3)
def test_fmpy_gives_the_same_outputs_from_both_versions_bit_for_bit(exported, name):
    from fmpy import simulate_fmu
    md = model_description(exported[name])
    step = float(md.defaultExperiment.stepSize)
    stop = STEPS * step
    runs = [simulate_fmu(str(fmu), stop_time=stop, output_interval=step, input=sine_inputs(md, stop),
                         validate=False) for fmu in (exported[name], fmi3_copy(exported, name))]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert len(runs[1]) == STEPS + 1
    for n in outputs:
        assert np.array_equal(runs[0][n], runs[1][n]), n
    assert any(len(set(runs[0][n].tolist())) > 1 for n in outputs), "some output moves: not a comparison of constants"


@pytest.mark.parametrize("name", WITH_FMI3)
def test_the_c_host_without_python_runs_both_versions_alike(exported, host_exe, tmp_path, name):
    """An empty environment, no Python in the host: the 3.0 layer reaches the 2.0 front end, which starts
    the interpreter (its log line comes through the FMI 3.0 logger)."""
    two = run_host(host_exe, extract(exported[name], tmp_path / "2"), 10, env={}, extra=["--no-python"])
    three = run_host(host_exe, extract(fmi3_copy(exported, name), tmp_path / "3"), 10, env={},
                     extra=["--fmi3", "--no-python", "--logging"])
    assert two.returncode == 0 and three.returncode == 0, three.stderr
    assert "no Python in the host process" in three.stderr and "UTF-8 mode" in three.stderr
    outputs = {k: v for k, v in three.last.items() if k != "time"}   # the host counts its own time per version
    assert outputs == {k: v for k, v in two.last.items() if k != "time"} and len(outputs) > 0
    assert math.isclose(three.last["time"], two.last["time"], rel_tol=1e-12)
    assert all(map(math.isfinite, outputs.values()))


@pytest.mark.parametrize("token, event_mode, why", [
    ("{not-this-one}", False, "instantiationToken mismatch"),
    (None, True, "Event Mode is not supported (hasEventMode = false)")])
def test_a_wrong_token_and_event_mode_are_refused_with_the_reason(exported, tmp_path, token, event_mode, why):
    from fmpy.fmi3 import FMU3Slave
    unzipdir = extract(fmi3_copy(exported, "PassivityObserver"), tmp_path / "po")
    md = model_description(unzipdir)
    messages = []
    slave = FMU3Slave(guid=token or md.guid, unzipDirectory=str(unzipdir),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="po")
    with pytest.raises(Exception):
        slave.instantiate(eventModeUsed=event_mode,
                          logMessage=lambda env, status, category, message: messages.append(message.decode()))
    assert any(why in m for m in messages), messages


def _experiment1_with_vision(vision_fmu: Path, frames: Path, duration: float = 0.2):
    """scenarios/experiment1.yaml for ``duration`` with the vision unit from ``vision_fmu`` (by path: its
    frames_dir is then passed as given), saving every 3rd rendered frame into ``frames``."""
    import yaml
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
    path = ROOT / "scenarios" / "experiment1.yaml"
    raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    raw["duration"] = duration
    raw["units"]["vision"]["fmu"] = str(vision_fmu)
    raw["units"]["vision"]["parameters"].update(save_every=3, frames_dir=str(frames))
    raw["record"]["signals"] += ["vision.cam_p_O", "vision.cam_q_G", "vision.reprojection_O"]
    scenario = load_scenario(raw, build=False, origin=path)
    return scenario.units["vision"].interface.md.fmiVersion, run_in_memory(scenario)


def test_experiment1_with_visions_fmi3_copy_matches_its_fmi2_fmu_bit_for_bit(exported, tmp_path):
    """A short experiment 1 (0.2 s: 6 camera frames, rendered and detected in a worker process) in our master,
    Vision's FMI 2.0 FMU against its FMI 3.0 copy: every recorded signal the same bit for bit, and the same saved
    frames (frames_dir reaches the unit through fmi3SetString)."""
    version2, two = _experiment1_with_vision(exported["Vision"], tmp_path / "two")
    version3, three = _experiment1_with_vision(fmi3_copy(exported, "Vision"), tmp_path / "three")
    assert (version2, version3) == ("2.0", "3.0")
    assert two.summary["completed"] and three.summary["completed"], three.summary
    assert three.columns == two.columns and three.data.shape == two.data.shape
    assert np.array_equal(three.data, two.data, equal_nan=True)
    measured = two.get("vision.cam_p_O")[5:]     # from the first published frame on (latency_frames = 1)
    assert two.get("vision.valid_O")[-1, 0] and np.isfinite(measured).all() and np.ptp(measured, axis=0).max() > 0
    frames = {p.name: p.read_bytes() for p in (tmp_path / "two").iterdir()}
    assert len(frames) >= 2 and frames == {p.name: p.read_bytes() for p in (tmp_path / "three").iterdir()}


def _vision_with_frames_dir_start(start: str):
    import dataclasses
    spec = SPECS["Vision"]
    variables = tuple(dataclasses.replace(v, start=(start,)) if v.name == "frames_dir" else v for v in spec.variables)
    return dataclasses.replace(spec, variables=variables)


@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_a_string_start_is_escaped_and_reads_back_exactly(tmp_path, fmi_version):
    """XML's special characters, a tab, a newline and non-ASCII in a String's start survive the writer (2.0: the
    start attribute, 3.0: the <Start> element) as fmpy reads them back."""
    from fmpy import read_model_description
    from telecosim.fmus.builder.modeldescription import model_description as write
    start = 'a&b <"c"> \'d\'\tnew\nline §'
    path = tmp_path / "modelDescription.xml"
    path.write_bytes(write(_vision_with_frames_dir_start(start), "1.0", "test", fmi_version=fmi_version))
    md = read_model_description(str(path), validate=False)
    assert next(v for v in md.modelVariables if v.name == "frames_dir").start == start


@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_a_string_start_xml_cannot_hold_is_refused_by_name(fmi_version):
    from telecosim.fmus.builder.modeldescription import model_description as write
    with pytest.raises(ValueError, match=r"Vision: variable frames_dir: start 'a\\x01b' holds '\\x01', a control"):
        write(_vision_with_frames_dir_start("a\x01b"), "1.0", "test", fmi_version=fmi_version)
