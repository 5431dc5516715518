"""The Python-backed units as FMI 3.0 Co-Simulation (issue 29): `telecosim export` writes fmi3/<Name>.fmu for
every Python unit the FMI 3.0 writer covers, the unit's own FMI 2.0 FMU plus the FMI 3.0 modelDescription and
fmus/fmi_python/export_shim3.c's library, an FMI 3.0 layer over the unit's 2.0 front end. So both versions run
the same Python chain: the same outputs bit for bit, in a Python host (fmpy) and in a C host without Python."""
from __future__ import annotations

import math

import numpy as np
import pytest

from export_helpers import extract, model_description, run_host
from telecosim.fmus.spec import all_specs
from telecosim.orchestrator.fmi.export import fmi3_unsupported

SPECS = {s.name: s for s in all_specs() if s.kind == "python"}
WITH_FMI3 = [name for name, spec in SPECS.items() if fmi3_unsupported(spec) is None]
STEPS = 20


def fmi3_copy(exported, name):
    return next(path for path, _ in exported["result"].fmi3 if path.stem == name)


def test_every_python_unit_but_those_with_a_string_has_a_valid_fmi3_copy(exported):
    copies = {path.stem: problems for path, problems in exported["result"].fmi3 if path.stem in SPECS}
    assert sorted(copies) == sorted(WITH_FMI3) and len(WITH_FMI3) >= 5
    assert all(problems == [] for problems in copies.values()), copies
    assert fmi3_unsupported(SPECS["Vision"]).startswith("a String variable (frames_dir)")
    for name in WITH_FMI3:
        md = model_description(fmi3_copy(exported, name))
        assert md.fmiVersion == "3.0" and not md.coSimulation.canGetAndSetFMUstate
        two = {v.name: (v.valueReference, v.causality) for v in model_description(exported[name]).modelVariables}
        three = {v.name: (v.valueReference, v.causality) for v in md.modelVariables if v.name != "time"}
        assert three == two, name     # the same names and value references: scenarios address either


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
