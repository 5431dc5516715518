"""FMI 3.0 Co-Simulation export of the native units (issue 14.7) and the FMI 3.0 loader.

Each native unit is built twice from the same unit.yaml and model.c: FMI 2.0 (fmu.c) and FMI 3.0
(fmu3.c). The 3.0 FMU validates with fmpy, has the 2.0 FMU's variables (names, value references,
causalities, units, dependencies) and computes bit for bit the same results; the orchestrator's
FMI 3.0 loader runs it in a scenario beside FMI 2.0 units with the same results as an all-2.0 run.
"""
from __future__ import annotations

import ctypes
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from telecosim.fmus.builder.modeldescription import guid, instantiation_token
from telecosim.fmus.builder.native import native_specs
from telecosim.fmus.builder import build_all

from telecosim.fmus.builder.native import build_native
from native_harness import unpack

SPECS = {s.name: s for s in native_specs()}
NATIVE_UNITS = tuple(SPECS)     # every native unit (the harness's list leaves out NetworkChannel)
LAYERS = {name for name, spec in SPECS.items() if "passivity_layer" in spec.implements}   # they carry passivity_layer.h
VERSION = "0.1.0"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fmus2(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmi2_fmus")
    return {name: build_native(SPECS[name], out, VERSION) for name in NATIVE_UNITS}


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmi3_fmus")
    return {name: build_native(SPECS[name], out, VERSION, "3.0") for name in NATIVE_UNITS}


@pytest.fixture(scope="module")
def unzipped3(fmus3, tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("unzipped3")
    return {name: unpack(path, base / name) for name, path in fmus3.items()}


# ------------------------------------------------------------------ the archive


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_validate_fmu_no_problems(fmus3, name):
    assert validate_fmu(str(fmus3[name])) == []


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_archive_layout_and_shared_sources(fmus3, fmus2, name):
    with zipfile.ZipFile(fmus3[name]) as zf3, zipfile.ZipFile(fmus2[name]) as zf2:
        names = zf3.namelist()
        assert names == sorted(names)
        assert set(names) == {
            "modelDescription.xml", f"binaries/x86_64-linux/{name}.so", "documentation/index.html",
            "sources/buildDescription.xml", "sources/fmu3.c", "sources/fmu.h", "sources/fmu_core.c",
            "sources/fmu_core.h", "sources/model.c",
            "sources/unit_variables.h"} | ({"sources/passivity_layer.h"} if name in LAYERS else set())
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf3.infolist())
        # one model, one shared header: model.c and fmu.h are the 2.0 FMU's bytes
        for shared in ("sources/model.c", "sources/fmu.h"):
            assert zf3.read(shared) == zf2.read(shared)
        h2, h3 = (z.read("sources/unit_variables.h").decode().splitlines() for z in (zf2, zf3))
        differing = [(a, b) for a, b in zip(h2, h3) if a != b]
        assert len(h2) == len(h3) and len(differing) == 1 and "MODEL_GUID" in differing[0][0]
        doc = zf3.read("documentation/index.html").decode()
        assert "FMI 3.0 Co-Simulation" in doc and instantiation_token(SPECS[name], VERSION) in doc


def test_build_is_deterministic_and_incremental(tmp_path):
    a = build_native(SPECS["PSPM"], tmp_path / "a.fmu", VERSION, "3.0")
    b = build_native(SPECS["PSPM"], tmp_path / "b.fmu", VERSION, "3.0")
    assert a.read_bytes() == b.read_bytes()
    [built] = [r.path for r in build_all(tmp_path / "out", ["PSPM"], log=None, version=VERSION, fmi_version="3.0")]
    mtime = built.stat().st_mtime_ns
    assert [r.path for r in build_all(tmp_path / "out", ["PSPM"], log=None, version=VERSION, fmi_version="3.0")] == [built]
    assert built.stat().st_mtime_ns == mtime          # current: not rebuilt
    assert built.read_bytes() == a.read_bytes()


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_same_interface_as_the_fmi2_fmu(fmus3, fmus2, name):
    md2 = read_model_description(str(fmus2[name]))
    md3 = read_model_description(str(fmus3[name]))
    assert md3.fmiVersion == "3.0" and md3.coSimulation.modelIdentifier == name
    assert md3.instantiationToken == instantiation_token(SPECS[name], VERSION) != guid(SPECS[name], VERSION)
    time, *variables = md3.modelVariables
    assert (time.name, time.causality, time.valueReference) == ("time", "independent", len(variables))
    as2 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}
    assert [(v.name, v.valueReference, as2[v.type], v.causality, v.variability, v.initial, v.unit, v.start)
            for v in variables] == \
           [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.unit, v.start)
            for v in md2.modelVariables]
    deps2 = {u.variable.name: None if u.dependencies is None else sorted(d.name for d in u.dependencies)
             for u in md2.outputs}
    deps3 = {u.variable.name: None if u.dependencies is None else sorted(d.name for d in u.dependencies)
             for u in md3.outputs}
    assert deps3 == deps2
    assert [u.variable.name for u in md3.initialUnknowns] == [u.variable.name for u in md2.initialUnknowns]
    assert (md3.defaultExperiment.stepSize, md3.defaultExperiment.stopTime) == \
           (md2.defaultExperiment.stepSize, md2.defaultExperiment.stopTime)


# --------------------------------------------------------- same numbers as FMI 2.0


def _input_signals(md, t):
    reals = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    signals = np.zeros(len(t), dtype=[("time", float)] + [(v.name, float) for v in reals])
    signals["time"] = t
    for k, v in enumerate(reals):
        signals[v.name] = float(v.start or 0.0) + 0.1 * np.sin(2 * np.pi * (0.5 + 0.3 * k) * t)
    return signals


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_simulate_fmu_matches_fmi2_bit_for_bit(fmus3, fmus2, name):
    """fmpy's own master on both FMUs, 2 s at the unit's step with sine inputs: identical outputs."""
    spec = SPECS[name]
    md2 = read_model_description(str(fmus2[name]))
    outputs = [v.name for v in md2.modelVariables if v.causality == "output"]
    signals = _input_signals(md2, np.arange(0.0, 2.0 + 1e-9, 0.01))
    kwargs = dict(stop_time=2.0, step_size=spec.default_step, output_interval=spec.default_step,
                  input=signals, output=outputs)
    r2 = simulate_fmu(str(fmus2[name]), **kwargs)
    r3 = simulate_fmu(str(fmus3[name]), **kwargs)
    assert len(r3) == len(r2) > 1000
    for out in outputs:
        assert np.array_equal(r3[out].astype(float), r2[out].astype(float)), out
    assert any(np.ptp(r2[out].astype(float)) > 0 for out in outputs)   # not a trivial run


@pytest.mark.skipif(__import__("shutil").which("cmake") is None, reason="fmpy compile needs cmake")
def test_source_fmu_rebuilds_from_its_build_description(fmus3, tmp_path):
    """sources/buildDescription.xml is enough for fmpy to rebuild the binary (FMI 3.0 has no
    <SourceFiles>); the rebuilt PSPM computes the same default experiment."""
    import shutil
    from fmpy.build import build_platform_binary
    unzipped = unpack(fmus3["PSPM"], tmp_path / "source_fmu")
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    assert (unzipped / "binaries" / "x86_64-linux" / "PSPM.so").is_file()
    ours, rebuilt = simulate_fmu(str(fmus3["PSPM"])), simulate_fmu(str(unzipped))
    assert ours.dtype.names == rebuilt.dtype.names and len(ours) == len(rebuilt) > 10
    for field in ours.dtype.names:
        assert np.allclose(ours[field], rebuilt[field], rtol=1e-12, atol=1e-12), field


# ------------------------------------------------------------------ the C layer


@pytest.fixture
def slave3(fmus3, unzipped3):
    """slave3('PSPM') -> an instantiated FMU3Slave with a message list; freed after the test."""
    made = []

    def make(name, token=None, **instantiate):
        md = read_model_description(str(fmus3[name]))
        slave = FMU3Slave(guid=token or md.instantiationToken, unzipDirectory=str(unzipped3[name]),
                          modelIdentifier=name, instanceName=f"{name.lower()}3")
        slave.messages = []
        slave.md = md
        slave.vr = {v.name: v.valueReference for v in md.modelVariables}

        def log(env, status, category, message):
            slave.messages.append((status, message.decode()))
        slave.instantiate(logMessage=log, **instantiate)
        made.append(slave)
        return slave

    yield make
    for slave in made:
        slave.freeInstance()


def test_wrong_token_and_event_mode_are_refused(slave3):
    with pytest.raises(Exception, match="instantiate"):
        slave3("PSPM", token="{not-this-one}")
    with pytest.raises(Exception, match="instantiate"):
        slave3("PSPM", eventModeUsed=True)


def test_state_machine_and_value_checks(slave3):
    from fmpy.fmi1 import FMICallException
    s = slave3("MasterDevice")
    vr = s.vr
    with pytest.raises(FMICallException):
        s.doStep(0.0, 0.001)                                    # not in Step Mode yet
    s.enterInitializationMode(startTime=0.5, stopTime=2.0)
    s.setFloat64([vr["M[1]"]], [0.4])                            # a parameter, before exit: fine
    s.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.setFloat64([vr["M[1]"]], [0.5])                        # fixed after initialization
    with pytest.raises(FMICallException):
        s.setFloat64([vr["x_M[1]"]], [1.0])                      # an output
    with pytest.raises(FMICallException):
        s.setFloat64([vr["tau_h[1]"]], [float("nan")])
    with pytest.raises(FMICallException):
        s.setFloat64([vr["time"]], [1.0])                        # the independent variable
    with pytest.raises(FMICallException):
        s.getInt32([vr["x_M[1]"]])                               # wrong type
    assert s.getFloat64([vr["time"]]) == [0.5]
    s.setFloat64([vr["tau_h[1]"]], [1.0])
    event, terminate, early, last = s.doStep(0.5, 0.001)
    assert (event, terminate, early, last) == (False, False, False, 0.501)
    assert s.getFloat64([vr["time"]]) == [0.501] and s.getFloat64([vr["x_M[1]"]])[0] != 0.0
    with pytest.raises(FMICallException):
        s.enterEventMode()
    errors = [m for status, m in s.messages if status == 3]
    assert any("fixed" in m for m in errors) and any("is an output" in m for m in errors)
    assert any("independent variable" in m for m in errors) and any("hasEventMode" in m for m in errors)
    assert all(m.startswith("masterdevice3: fmi3") for m in errors)
    s.terminate()


def test_fmu_state_round_trip(slave3):
    """fmi3Get/SetFMUState and (de)serialization: stepping again from a saved state repeats the run."""
    s = slave3("MasterDevice")
    vr = s.vr
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    out = [vr[f"x_M[{i}]"] for i in range(1, 5)]
    s.setFloat64([vr[f"tau_h[{i}]"] for i in range(1, 5)], [1.0, -2.0, 0.5, 0.0])
    s.doStep(0.0, 0.001)
    state = s.getFMUState()
    data = s.serializeFMUState(state)

    def run():
        steps = []
        for k in range(1, 20):
            s.doStep(k * 0.001, 0.001)
            steps.append(s.getFloat64(out))
        return steps
    trajectory = run()
    s.setFMUState(s.deserializeFMUState(data))
    assert s.getFloat64([vr["time"]]) == [0.001]
    assert run() == trajectory and any(v != 0.0 for v in trajectory[-1])
    s.freeFMUState(state)


def test_unsupported_functions_return_error_with_a_message(slave3):
    s = slave3("Operator")
    s.enterInitializationMode(startTime=0.0)
    fn = s._functions
    assert fn["fmi3GetVersion"]() == b"3.0"
    n = ctypes.c_size_t()
    assert fn["fmi3GetNumberOfContinuousStates"](s.component, ctypes.byref(n)) == 3
    assert fn["fmi3EnterConfigurationMode"](s.component) == 3
    empty = (ctypes.c_uint32 * 0)()
    assert fn["fmi3GetUInt16"](s.component, empty, 0, (ctypes.c_uint16 * 0)(), 0) == 0   # nothing asked
    assert fn["fmi3GetUInt16"](s.component, (ctypes.c_uint32 * 1)(0), 1, (ctypes.c_uint16 * 1)(), 1) == 3
    texts = [m for _, m in s.messages]
    assert any("Co-Simulation only" in m for m in texts) and any("no UInt16 variables" in m for m in texts)


# ------------------------------------------------------------------ the loader


def _mixed_scenario(tmp_path, fmus2, fmus3, fmi3_units, duration=3.0) -> Path:
    raw = yaml.safe_load((ROOT / "scenarios" / "haptic_loop.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    for key, unit in raw["units"].items():
        unit["fmu"] = str((fmus3 if key in fmi3_units else fmus2)[unit["fmu"]])
    path = tmp_path / f"haptic_{'_'.join(sorted(fmi3_units)) or 'fmi2'}.yaml"
    path.write_text(yaml.safe_dump(raw), encoding="utf-8")
    return path


@pytest.fixture
def fmi3_orchestrator(monkeypatch):
    """The units the master loads, by name (it loads FMI 2.0 and 3.0 FMUs through fmu_loader.load_unit)."""
    import telecosim.orchestrator.core.execution as master
    from telecosim.orchestrator.fmi import fmu_loader
    loaded = {}

    def load_unit(name, interface, extract_dir, log):
        unit = loaded[name] = fmu_loader.load_unit(name, interface, extract_dir, log)
        return unit

    monkeypatch.setattr(master, "load_unit", load_unit)
    return loaded


def test_mixed_fmi2_fmi3_scenario_matches_all_fmi2(tmp_path, fmus2, fmus3, fmi3_orchestrator):
    """haptic_loop.yaml (3 s, 1 kHz, bursty-lossy cue link) with MasterDevice and PSPM as FMI 3.0
    and Operator as FMI 2.0: every recorded signal equals the all-FMI 2.0 run's, bit for bit."""
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
    ref = run_in_memory(load_scenario(_mixed_scenario(tmp_path, fmus2, fmus3, set()), build=False))
    scenario = load_scenario(_mixed_scenario(tmp_path, fmus2, fmus3, {"master", "pspm"}), build=False)
    assert scenario.units["master"].interface.md.fmiVersion == "3.0"
    assert scenario.units["operator"].interface.md.fmiVersion == "2.0"
    mixed = run_in_memory(scenario)
    assert {name: unit.fmi.version for name, unit in fmi3_orchestrator.items()} == \
           {"master": "3.0", "pspm": "3.0", "operator": "2.0"}
    assert ref.summary["completed"] and mixed.summary["completed"]
    assert mixed.columns == ref.columns and mixed.data.shape == ref.data.shape == (3001, len(ref.columns))
    assert np.array_equal(mixed.data, ref.data, equal_nan=True)
    assert np.nanmax(np.abs(ref.get("master.x_M"))) > 1e-3        # the device moved


def test_loader_keeps_every_fmi3_type_and_refuses_an_fmu_without_its_binary(tmp_path, fmus3):
    """Issue 29: a Float32 variable no longer blocks loading (normalize_types keeps it; its conversions are checked
    where a connection uses it, tests/orchestrator/test_fmi3_import.py); an FMU without its platform's binary is
    refused by name."""
    from telecosim.orchestrator.fmi.fmu_loader import BadFmu, check_model_description, normalize_types
    md = read_model_description(str(fmus3["PSPM"]))
    md.modelVariables[1].type = "Float32"
    normalize_types(md, "PSPM.fmu")
    assert md.modelVariables[1].type == "Float32"
    broken = tmp_path / "PSPM.fmu"
    with zipfile.ZipFile(fmus3["PSPM"]) as src, zipfile.ZipFile(broken, "w") as dst:
        for info in src.infolist():
            if not info.filename.startswith("binaries/"):
                dst.writestr(info, src.read(info))
    with pytest.raises(BadFmu, match="x86_64-linux"):
        check_model_description(broken, read_model_description(str(broken)))
