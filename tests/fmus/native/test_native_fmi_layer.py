"""The shared C layer (fmus/fmi_c/fmu.c): state machine, argument checks, reset, FMU states, on every native
unit; what each test sets, drives and breaks is read from the unit's unit.yaml (native_harness)."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy.fmi2 import (fmi2CoSimulation, fmi2Integer, fmi2LastSuccessfulTime, fmi2ModelExchange,
                       fmi2Real, fmi2Terminated, fmi2True, fmi2ValueReference)

from native_harness import (NATIVE_UNITS, bad_parameter, drive, expect_error, perturbed_parameters, probes,
                            start_of)


def _instance(make_unit, name):
    unit = make_unit(name, f"{name}_probe")
    unit.fmu.setupExperiment(startTime=0.0)
    return unit


def _last_error(unit):
    errors = unit.errors()
    assert errors, "no error was logged"
    return errors[-1]


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_set_output_is_rejected(make_unit, name):
    unit = _instance(make_unit, name)
    out, _, _ = probes(name)
    for phase in ("instantiated", "init", "step"):
        if phase == "init":
            unit.fmu.enterInitializationMode()
        if phase == "step":
            unit.fmu.exitInitializationMode()
        before = unit.fmu.getReal([unit.vr[out]]) if phase != "instantiated" else None
        expect_error(unit.fmu.setReal, [unit.vr[out]], [1.0])
        msg = _last_error(unit)
        assert f"{name}_probe" in msg and "fmi2SetReal" in msg and out in msg and "output" in msg
        if before is not None:
            assert unit.fmu.getReal([unit.vr[out]]) == before


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_set_parameter_after_initialization_is_rejected(make_unit, name):
    unit = _instance(make_unit, name)
    _, par, inp = probes(name)
    value = start_of(name, par)                      # its default: a value the unit accepts
    unit.fmu.enterInitializationMode()
    unit.fmu.setReal([unit.vr[par]], [value])        # allowed in Initialization Mode
    unit.fmu.exitInitializationMode()
    expect_error(unit.fmu.setReal, [unit.vr[par]], [value + 1.0])
    msg = _last_error(unit)
    assert "fmi2SetReal" in msg and par in msg and "after initialization" in msg
    # a rejected call changes nothing, even the valid entries before the bad one
    expect_error(unit.fmu.setReal, [unit.vr[inp], unit.vr[par]], [0.5, value + 1.0])
    assert unit.fmu.getReal([unit.vr[inp], unit.vr[par]]) == [start_of(name, inp), value]
    unit.fmu.setReal([unit.vr[inp]], [0.5])          # inputs can be set
    assert unit.fmu.getReal([unit.vr[inp]]) == [0.5]
    unit.step(0.0, 0.001)                            # and the instance goes on


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_bad_value_references_and_types(make_unit, name):
    unit = _instance(make_unit, name)
    unit.fmu.enterInitializationMode()
    n = len(unit.md.modelVariables)
    expect_error(unit.fmu.getReal, [n])
    assert f"unknown value reference {n}" in _last_error(unit)
    expect_error(unit.fmu.setReal, [n + 1000], [0.0])
    expect_error(unit.fmu.getReal, [2**32 - 1])
    out, par, _ = probes(name)
    expect_error(unit.fmu.getInteger, [unit.vr[out]])
    assert f"'{out}'" in _last_error(unit) and "is Real, not Integer" in _last_error(unit)
    expect_error(unit.fmu.setBoolean, [unit.vr[par]], [True])
    expect_error(unit.fmu.setReal, [unit.vr[par]], [float("nan")])
    assert "not finite" in _last_error(unit)
    expect_error(unit.fmu.getString, [0])
    expect_error(unit.fmu.setString, [0], ["x"])
    unit.fmu.exitInitializationMode()
    unit.step(0.0, 0.001)


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_null_pointers_and_bad_calls(make_unit, name):
    unit = _instance(make_unit, name)
    f = unit.fmu
    vr = (fmi2ValueReference * 1)(0)
    expect_error(f.fmi2GetReal, f.component, None, 1, (fmi2Real * 1)())
    expect_error(f.fmi2SetReal, f.component, vr, 1, None)
    expect_error(f.getReal, [0])                     # no Get in Instantiated
    assert "not allowed in state Instantiated" in _last_error(unit)
    expect_error(f.doStep, 0.0, 0.001)               # no DoStep before initialization
    expect_error(f.exitInitializationMode)
    f.enterInitializationMode()
    f.fmi2GetReal(f.component, vr, 0, None)          # nvr = 0 is fine even with NULL value
    expect_error(f.setupExperiment, None, 0.0)       # only in Instantiated
    f.exitInitializationMode()
    expect_error(f.doStep, 0.0, 0.0)
    expect_error(f.doStep, 0.0, -0.001)
    assert "communicationStepSize" in _last_error(unit)
    expect_error(f.fmi2CancelStep, f.component)
    for fn, args in ((f.fmi2GetDirectionalDerivative, (vr, 1, vr, 1, (fmi2Real * 1)(1.0), (fmi2Real * 1)())),
                     (f.fmi2SetRealInputDerivatives, (vr, 1, (fmi2Integer * 1)(1), (fmi2Real * 1)(1.0))),
                     (f.fmi2GetRealOutputDerivatives, (vr, 1, (fmi2Integer * 1)(1), (fmi2Real * 1)()))):
        expect_error(fn, f.component, *args)
    # NULL instance
    expect_error(f.fmi2DoStep, None, 0.0, 0.001, fmi2True)
    expect_error(f.fmi2Reset, None)
    f.fmi2FreeInstance(None)
    unit.step(0.0, 0.001)
    assert f.getRealStatus(fmi2LastSuccessfulTime) == 0.001
    assert f.getBooleanStatus(fmi2Terminated) == 0
    f.terminate()
    expect_error(f.doStep, 0.001, 0.001)
    assert f.getReal([unit.vr[probes(name)[0]]])  # values can be read when terminated


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_instantiate_checks_guid_and_type(make_unit, name):
    unit = make_unit(name)
    f = unit.fmu
    args = (b"file:///tmp", ctypes.byref(unit.callbacks), 0, 0)
    assert f.fmi2Instantiate(b"bad_guid", fmi2CoSimulation, b"{00000000-0000-0000-0000-000000000000}", *args) is None
    assert "wrong GUID" in _last_error(unit) and "bad_guid" in _last_error(unit)
    assert f.fmi2Instantiate(b"me", fmi2ModelExchange, unit.md.guid.encode(), *args) is None
    assert "Co-Simulation only" in _last_error(unit)
    assert f.fmi2Instantiate(b"", fmi2CoSimulation, unit.md.guid.encode(), *args) is None
    assert f.fmi2Instantiate(b"nocb", fmi2CoSimulation, unit.md.guid.encode(), b"x", None, 0, 0) is None
    ok = f.fmi2Instantiate(b"good", fmi2CoSimulation, unit.md.guid.encode(), *args)
    assert ok is not None
    f.fmi2FreeInstance(ok)
    assert f.fmi2GetVersion() == b"2.0" and f.fmi2GetTypesPlatform() == b"default"


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_all_variables_readable_in_initialization_mode(make_unit, name):
    unit = _instance(make_unit, name)
    unit.fmu.enterInitializationMode()
    for v in unit.md.modelVariables:
        getter = {"Real": unit.fmu.getReal, "Integer": unit.fmu.getInteger,
                  "Boolean": unit.fmu.getBoolean}[v.type]
        value = getter([v.valueReference])[0]
        if v.start is not None and v.causality in ("parameter", "input"):
            expected = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true"}[v.type](v.start)
            assert value == expected, v.name


def _run(unit, steps, h=0.001, t0=0.0, inputs=None):
    out = []
    for k in range(steps):
        if inputs:
            inputs(unit, k)
        unit.step(t0 + k * h, h)
        out.append([unit.fmu.getReal([v.valueReference])[0] for v in unit.md.modelVariables
                    if v.type == "Real" and v.causality == "output"])
    return np.array(out)


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_reset_reproduces_the_run(make_unit, name):
    unit = _instance(make_unit, name)
    unit.fmu.enterInitializationMode()
    unit.set(perturbed_parameters(name))
    unit.fmu.exitInitializationMode()
    first = _run(unit, 50, inputs=drive(name))
    unit.reset()
    # defaults are back
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    for v in unit.md.modelVariables:
        if v.causality == "parameter" and v.type == "Real":
            assert unit.fmu.getReal([v.valueReference])[0] == float(v.start), v.name
    unit.set(perturbed_parameters(name))
    unit.fmu.exitInitializationMode()
    second = _run(unit, 50, inputs=drive(name))
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize("name", [name for name in NATIVE_UNITS if bad_parameter(name)])
def test_reset_recovers_from_error_state(make_unit, name):
    unit = _instance(make_unit, name)
    param, value = bad_parameter(name)               # outside the range its unit.yaml declares
    unit.fmu.enterInitializationMode()
    unit.set({param: value})
    expect_error(unit.fmu.exitInitializationMode)
    msg = _last_error(unit)
    assert "fmi2ExitInitializationMode" in msg and param.split("[")[0] in msg
    expect_error(unit.fmu.doStep, 0.0, 0.001)
    assert "state Error" in _last_error(unit)
    unit.reset()
    unit.initialize()
    unit.step(0.0, 0.001)


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_fmu_state_get_set_serialize(make_unit, name):
    unit = _instance(make_unit, name)
    unit.fmu.enterInitializationMode()
    unit.set(perturbed_parameters(name))
    unit.fmu.exitInitializationMode()
    inputs = drive(name)
    _run(unit, 10, inputs=inputs)
    state = unit.fmu.getFMUstate()
    blob = unit.fmu.serializeFMUstate(state)
    ahead = _run(unit, 20, t0=0.01, inputs=lambda u, k: inputs(u, k + 10))
    unit.fmu.setFMUstate(state)
    again = _run(unit, 20, t0=0.01, inputs=lambda u, k: inputs(u, k + 10))
    np.testing.assert_array_equal(ahead, again)
    # a de-serialized state restores a *different* instance
    other = make_unit(name, "other")
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    third = _run(other, 20, t0=0.01, inputs=lambda u, k: inputs(u, k + 10))
    np.testing.assert_array_equal(ahead, third)
    other.fmu.freeFMUstate(restored)
    unit.fmu.freeFMUstate(state)
    # corrupted / truncated blobs are rejected
    bad = bytearray(blob)
    bad[0] ^= 0xFF
    expect_error(other.fmu.deSerializeFMUstate, bytes(bad))
    expect_error(other.fmu.deSerializeFMUstate, blob[:-1])
    expect_error(unit.fmu.fmi2SetFMUstate, unit.fmu.component, None)


def test_debug_logging_and_percent_in_messages(make_unit):
    unit = make_unit("MasterDevice", "100%_instance")
    unit.fmu.setDebugLogging(True, [])
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    expect_error(unit.fmu.setReal, [unit.vr["x_M[1]"]], [1.0])
    # the logger's message is a printf format: '%' is escaped so that a host formatting it (as fmpy's
    # logger proxy does, like most hosts) prints it as is
    assert _last_error(unit).startswith("100%_instance: fmi2SetReal")


def test_instances_are_independent(make_unit):
    a = make_unit("MasterDevice", "a")
    b = make_unit("MasterDevice", "b")
    a.initialize(x0=[0.1, 0, 0, 0])
    b.initialize(x0=[-0.2, 0, 0, 0])
    for k in range(10):
        a.step(k * 1e-3, 1e-3)
        b.step(k * 1e-3, 1e-3)
    assert a["x_M"][0] > 0 > b["x_M"][0]
