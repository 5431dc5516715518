"""Declared output dependencies (ModelStructure/Outputs, issue 14.4) are sound: an output changes without
a step only when an input it is declared to depend on is set; outputs of state are declared independent."""
from __future__ import annotations

import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from telecosim.fmus.spec import all_specs

UNITS = [s.name for s in all_specs() if s.kind == "native"] + ["PassivityObserver"]


def perturbed(value, type_):
    return (not value) if type_ == "Boolean" else value + (1 if type_ == "Integer" else 0.37)


@pytest.mark.parametrize("name", UNITS)
def test_outputs_change_only_with_the_inputs_they_declare(project_fmus, name):
    md = read_model_description(str(project_fmus[name]))
    declared = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert all(o.dependencies is not None for o in md.outputs), "every output says what it depends on"
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    outputs = [o.variable for o in md.outputs]
    folder = extract(str(project_fmus[name]))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="deps")
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=float(md.defaultExperiment.stepSize))

        def read(v):
            return getattr(slave, f"get{v.type}")([v.valueReference])[0]
        for inp in inputs:
            before = {o.name: read(o) for o in outputs}
            getattr(slave, f"set{inp.type}")([inp.valueReference], [perturbed(read(inp), inp.type)])
            changed = {o.name for o in outputs if read(o) != before[o.name]}
            undeclared = {o for o in changed if inp.name not in declared[o]}
            assert not undeclared, f"setting {inp.name} changed {sorted(undeclared)}, declared independent of it"
    finally:
        slave.terminate()
        slave.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)


def test_the_feedthrough_that_exists_is_declared(project_fmus):
    md = read_model_description(str(project_fmus["MasterDevice"]))
    declared = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert declared["tau[1]"] == {f"{v}[{k}]" for v in ("y_bar", "f_layer") for k in range(1, 5)}
    assert declared["power_human"] == {f"tau_h[{k}]" for k in range(1, 5)}
    assert declared["x_M[1]"] == set() and declared["work_human"] == set()
