"""The Python-backed FMU chain (fmus/fmi_python/pyunit.py, fmus/builder/python.py) and PassivityObserver."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import telecosim.fmus.fmi_python.pyunit
from telecosim.fmus.builder.modeldescription import guid
from telecosim.fmus.builder.python import BuildError, build_python, python_external_inputs, python_inputs
from telecosim.fmus.spec import FMUS_DIR, load_spec

from .conftest import VERSION, write_unit

fmi2Error = 3
DT = 0.001


# ---------------------------------------------------------------- the build
def test_validates(po_fmu):
    assert validate_fmu(str(po_fmu)) == []


def test_layout(po_fmu):
    names = zipfile.ZipFile(po_fmu).namelist()
    assert names == sorted(names)
    for required in ("modelDescription.xml", "documentation/index.html",
                     "binaries/linux64/PassivityObserver.so", "binaries/linux64/pythonfmu-export.so",
                     "resources/slavemodule.txt", "resources/telecosim_bundle.json",
                     "resources/telecosim/fmus/fmi_python/pyunit.py", "resources/telecosim/fmus/spec.py",
                     "resources/telecosim/fmus/units.yaml", "resources/telecosim/errors.py",
                     "resources/telecosim/fmus/operator_side/PassivityObserver/unit.py",
                     "resources/telecosim/fmus/operator_side/PassivityObserver/unit.yaml",
                     "resources/pythonfmu/fmi2slave.py"):
        assert required in names
    entry = zipfile.ZipFile(po_fmu).read("resources/slavemodule.txt").decode()
    assert f"resources/{entry}.py" in names
    # byte-code only as the __pycache__ of a bundled source (tests/fmus/python/test_byte_code.py checks it)
    sources = {n for n in names if n.endswith(".py")}
    for n in names:
        if "__pycache__" in n or n.endswith(".pyc"):
            folder, _, rest = n.partition("/__pycache__/")
            assert f"{folder}/{rest.split('.', 1)[0]}.py" in sources, n
    for info in zipfile.ZipFile(po_fmu).infolist():
        assert info.date_time == (1980, 1, 1, 0, 0, 0)


def test_model_description(po_fmu, po_spec):
    root = ET.fromstring(zipfile.ZipFile(po_fmu).read("modelDescription.xml"))
    assert root.get("guid") == guid(po_spec, VERSION)
    cs = root.find("CoSimulation").attrib
    assert cs["modelIdentifier"] == "PassivityObserver"
    assert cs["needsExecutionTool"] == "true"
    assert cs["canGetAndSetFMUstate"] == "false"
    assert root.find("DefaultExperiment").get("stepSize") == "0.001"
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [(sv.get("name"), int(sv.get("valueReference"))) for sv in svs] == \
        [(s.name, s.vr) for s in po_spec.scalars]
    by_name = {sv.get("name"): sv for sv in svs}
    assert by_name["passive"].get("variability") == "discrete"     # pythonfmu would say continuous
    assert by_name["force[3]"].find("Real").get("unit") == "N"
    outputs = [s for s in po_spec.scalars if s.causality == "output"]
    initial = root.find("ModelStructure/InitialUnknowns")           # pythonfmu omits these
    assert initial is not None and len(initial) == len(outputs)


def test_value_references_match_pythonfmu_registration(po_fmu, po_spec, tmp_path):
    """The unit as bundled in the FMU, registered by pythonfmu (its own to_xml)."""
    with zipfile.ZipFile(po_fmu) as zf:
        zf.extractall(tmp_path)
    resources = tmp_path / "resources"
    entry = (resources / "slavemodule.txt").read_text(encoding="utf-8")
    spec = importlib.util.spec_from_file_location(entry, resources / f"{entry}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    unit = module.PassivityObserver(instance_name="x", resources=str(resources), logger=None, visible=0)
    assert Path(type(unit).step.__code__.co_filename).is_relative_to(resources)   # the bundled code
    registered = [(v.name, v.value_reference) for v in unit.vars.values()]
    assert registered == [(s.name, s.vr) for s in po_spec.scalars]
    pythonfmu_xml = unit.to_xml()
    ours = ET.fromstring(zipfile.ZipFile(po_fmu).read("modelDescription.xml"))

    def table(root):
        return [(sv.get("name"), sv.get("valueReference"), sv.get("causality"))
                for sv in root.find("ModelVariables").findall("ScalarVariable")]

    assert table(pythonfmu_xml) == table(ours)


def test_deterministic(po_spec, tmp_path):
    a = build_python(po_spec, tmp_path / "a" / "PassivityObserver.fmu", VERSION)
    b = build_python(po_spec, tmp_path / "b" / "PassivityObserver.fmu", VERSION)
    assert a.read_bytes() == b.read_bytes()
    # in a fresh process too (no in-process cache of the compiled front end)
    c = tmp_path / "c" / "PassivityObserver.fmu"
    subprocess.run([sys.executable, "-c",
                    "import sys; from telecosim.fmus.spec import load_spec; from telecosim.fmus.builder.python import build_python;"
                    "build_python(load_spec(sys.argv[1]), sys.argv[2], sys.argv[3])",
                    str(po_spec.source_dir / "unit.yaml"), str(c), VERSION], check=True)
    assert c.read_bytes() == a.read_bytes()
    assert build_python(po_spec, tmp_path / "d.fmu", "0.2.0").read_bytes() != a.read_bytes()
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["PassivityObserver.fmu"]  # no temp left


def test_python_inputs(po_spec, tmp_path):
    pkg = tmp_path / "models"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "robot.urdf").write_text("<robot/>", encoding="utf-8")
    (pkg / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"")
    files = python_inputs(po_spec, [pkg])
    assert files == sorted(files)
    for f in (po_spec.source_dir / "unit.py", po_spec.source_dir / "unit.yaml", FMUS_DIR / "fmi_python" / "pyunit.py",
              FMUS_DIR / "spec.py", FMUS_DIR / "units.yaml", FMUS_DIR / "builder" / "modeldescription.py",
              FMUS_DIR / "builder" / "python.py", FMUS_DIR / "fmi_python" / "export_shim.c",
              pkg / "__init__.py", pkg / "robot.urdf"):
        assert f.resolve() in files
    assert not [f for f in files if "__pycache__" in f.parts]
    root = FMUS_DIR.parent.resolve()   # fmus/builder/__init__.py hashes them relative to the repository
    assert all(f.is_relative_to(root) for f in python_inputs(po_spec, [FMUS_DIR.parent / "models"]))
    external = python_external_inputs()
    assert any(f.name == "libpythonfmu-export.so" for f in external)
    assert any(f.name == "fmi2slave.py" for f in external)


def test_project_package_must_be_regular(po_spec, tmp_path):
    (tmp_path / "nspkg").mkdir()
    with pytest.raises(BuildError, match="no __init__.py"):
        build_python(po_spec, tmp_path / "x.fmu", VERSION, [tmp_path / "nspkg"])


def test_documentation(po_fmu, po_spec):
    text = zipfile.ZipFile(po_fmu).read("documentation/index.html").decode()
    for s in po_spec.scalars:
        assert f"<td>{s.name}</td>" in text


# ------------------------------------------------------- PassivityObserver
def _observer_reference(F, V, dt):
    p = np.einsum("ij,ij->i", F, V)
    E = dt * np.cumsum(p)
    return p, E, np.minimum.accumulate(np.minimum(E, 0.0))


def test_passivity_observer_through_fmu2slave(po_fmu, running):
    r = running(po_fmu)
    r.initialize()
    f_vr, v_vr = r.vrs("force", 4), r.vrs("velocity", 4)
    out = [r.vr["power"], r.vr["energy_observed"], r.vr["min_energy"]]
    # a port that first absorbs energy, then (from sample 150 on) returns more than it absorbed
    rng = np.random.default_rng(1)
    n = 300
    F = rng.normal(size=(n, 4))
    V = np.abs(rng.normal(size=(n, 4))) * np.sign(F)
    V[150:] *= -3.0
    got, passive = [], []
    for k in range(n):
        r.fmu.setReal(f_vr + v_vr, list(F[k]) + list(V[k]))
        r.fmu.doStep(k * DT, DT)
        got.append(r.fmu.getReal(out))
        passive.append(bool(r.fmu.getBoolean([r.vr["passive"]])[0]))
    got = np.array(got)
    p, E, Emin = _observer_reference(F, V, DT)
    np.testing.assert_allclose(got[:, 0], p, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], E, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got[:, 2], Emin, rtol=1e-12, atol=1e-15)
    assert passive == list(E >= -1e-9)
    assert passive[0] and not passive[-1]
    assert r.errors() == []


def test_tolerance_parameter(po_fmu, running):
    r = running(po_fmu)
    r.initialize(tolerance=10.0)
    r.fmu.setReal(r.vrs("force", 4) + r.vrs("velocity", 4), [1.0, 0, 0, 0, -1000.0, 0, 0, 0])
    r.fmu.doStep(0.0, DT)    # E = -1 J
    assert r.fmu.getReal([r.vr["energy_observed"]]) == [pytest.approx(-1.0)]
    assert r.fmu.getBoolean([r.vr["passive"]]) == [True]


def test_invalid_parameter_is_an_error_naming_it(po_fmu, running):
    r = running(po_fmu)
    r.fmu.setupExperiment(startTime=0.0)
    r.fmu.enterInitializationMode()
    r.fmu.setReal([r.vr["tolerance"]], [-1.0])
    with pytest.raises(FMICallException) as e:
        r.fmu.exitInitializationMode()
    assert e.value.status == fmi2Error
    assert any("parameter 'tolerance'" in m and "-1.0" in m for m in r.errors()), r.messages
    with pytest.raises(FMICallException) as e:
        r.fmu.doStep(0.0, DT)
    assert e.value.status == fmi2Error


def test_setting_an_output_is_an_error(po_fmu, running):
    r = running(po_fmu)
    r.initialize()
    with pytest.raises(FMICallException) as e:
        r.fmu.setReal([r.vr["power"]], [1.0])
    assert e.value.status == fmi2Error
    assert any("'power' is an output" in m for m in r.errors())
    r.fmu.doStep(0.0, DT)  # the instance is still usable


def test_simulate_fmu_default_experiment(po_fmu):
    result = simulate_fmu(str(po_fmu))
    assert result["time"][-1] == pytest.approx(10.0)
    assert np.all(result["energy_observed"] == 0.0)
    assert np.all(result["passive"])


def test_two_instances_are_independent(po_fmu, running):
    a, b = running(po_fmu, instance_name="a"), running(po_fmu, instance_name="b")
    a.initialize()
    b.initialize()
    a.fmu.setReal(a.vrs("force", 4) + a.vrs("velocity", 4), [1.0] * 8)
    for k in range(10):
        a.fmu.doStep(k * DT, DT)
        b.fmu.doStep(k * DT, DT)
    assert a.fmu.getReal([a.vr["energy_observed"]]) == [pytest.approx(10 * 4 * DT)]
    assert b.fmu.getReal([b.vr["energy_observed"]]) == [0.0]


def test_passivity_observer_in_process():
    """The same unit class, imported from the repository (no FMU)."""
    from telecosim.fmus.operator_side.PassivityObserver.unit import PassivityObserver, passivity_observer

    assert passivity_observer(np.ones(4), np.full(4, 2.0), 0.5, 1.0, 0.0, 1e-9) == (8.0, 5.0, 0.0, True)
    u = PassivityObserver()
    assert isinstance(u.force, np.ndarray) and u.force.shape == (4,)
    assert isinstance(u.tolerance, float) and u.tolerance == 1e-9
    u.force = [1, 2, 3, 4]                       # copies into the registered array
    assert u.get_real([0, 3]) == [1.0, 4.0]
    with pytest.raises(ValueError, match="force"):
        u.force = np.zeros(3)
    u.exit_initialization_mode()
    assert u.do_step(0.0, DT) is True
    assert u.log_queue == []


# ------------------------------------------------- failures and isolation
EXPLODER_YAML = """\
    name: Exploder
    kind: python
    description: test unit whose step raises
    default_step: 0.001
    default_stop: 0.01
    variables:
      - name: u
        type: Real
        causality: input
        start: 0.0
        unit: "1"
        description: input
      - name: y
        type: Real
        causality: output
        unit: "1"
        description: output
      - name: count
        type: Integer
        causality: output
        description: steps done
"""
EXPLODER_PY = """\
    from telecosim.fmus.fmi_python.pyunit import PyUnit

    def explode(t):
        raise RuntimeError(f"boom at t={t:.3f}: 100% broken")

    class Exploder(PyUnit):
        def step(self, t, h):
            if self.count == 3:
                explode(t)
            self.count += 1
            self.y = 2.0 * self.u
"""


@pytest.fixture(scope="module")
def exploder_fmu(tmp_path_factory):
    root = tmp_path_factory.mktemp("units")
    spec = load_spec(write_unit(root, "Exploder", EXPLODER_YAML, EXPLODER_PY))
    return build_python(spec, root / "Exploder.fmu", VERSION)


def test_exception_in_step_is_fmi2error_not_a_crash(exploder_fmu, running):
    assert validate_fmu(str(exploder_fmu)) == []
    r = running(exploder_fmu)   # loggingOn=False: errors must reach the logger anyway
    r.initialize()
    r.fmu.setReal([r.vr["u"]], [1.5])
    for k in range(3):
        r.fmu.doStep(k * DT, DT)
    assert r.fmu.getReal([r.vr["y"]]) == [3.0]
    with pytest.raises(FMICallException) as e:
        r.fmu.doStep(3 * DT, DT)
    assert e.value.status == fmi2Error
    errors = r.errors()
    assert len(errors) == 1
    assert "Exploder instance 'inst': step(t=0.003" in errors[0]
    assert "RuntimeError: boom at t=0.003: 100% broken" in errors[0]   # '%' survives the printf logger
    assert "in explode" in errors[0]                                    # with the traceback
    # the instance stays usable for inspection, refuses further steps, terminates and frees
    assert r.fmu.getInteger([r.vr["count"]]) == [3]
    with pytest.raises(FMICallException) as e:
        r.fmu.doStep(4 * DT, DT)
    assert e.value.status == fmi2Error
    assert "error state" in r.errors()[-1]
    r.fmu.reset()
    r.initialize()
    r.fmu.doStep(0.0, DT)
    assert r.fmu.getInteger([r.vr["count"]]) == [1]
    r.close()


def test_fatal_escape_does_not_crash_the_host(tmp_path, running):
    """A BaseException is not caught by PyUnit: pythonfmu reports fmi2Fatal and corrupts its
    instance; the front end then never calls it again (terminate/free must not crash)."""
    spec = load_spec(write_unit(tmp_path, "Exploder", EXPLODER_YAML,
                                EXPLODER_PY.replace("raise RuntimeError", "raise SystemExit")))
    r = running(build_python(spec, tmp_path / "Exploder.fmu", VERSION))
    r.initialize()
    for k in range(3):
        r.fmu.doStep(k * DT, DT)
    with pytest.raises(FMICallException) as e:
        r.fmu.doStep(3 * DT, DT)
    assert e.value.status == 4
    with pytest.raises(FMICallException):
        r.fmu.getReal([r.vr["y"]])
    r.close()   # terminate (refused) + freeInstance: no crash


def test_two_different_units_in_one_process(po_fmu, exploder_fmu, running):
    a, b = running(po_fmu), running(exploder_fmu)
    a.initialize()
    b.initialize()
    b.fmu.setReal([b.vr["u"]], [1.0])
    a.fmu.setReal(a.vrs("force", 4) + a.vrs("velocity", 4), [1.0] * 8)
    for k in range(3):
        a.fmu.doStep(k * DT, DT)
        b.fmu.doStep(k * DT, DT)
    assert a.fmu.getReal([a.vr["energy_observed"]]) == [pytest.approx(3 * 4 * DT)]
    assert b.fmu.getReal([b.vr["y"]]) == [2.0]


def test_simulate_fmu_reports_the_failure(exploder_fmu):
    messages = []
    with pytest.raises(FMICallException) as e:
        simulate_fmu(str(exploder_fmu), logger=lambda *a: messages.append(a))
    assert e.value.status == fmi2Error
    assert any(b"boom" in m[-1] for m in messages)


def test_wrong_guid_fails_cleanly(po_fmu, running):
    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        running(po_fmu, messages=messages, guid="{not-the-guid}")
    assert any(status == fmi2Error and "GUID mismatch" in m for status, _, m in messages)


def test_modified_resources_are_detected(po_fmu, running):
    def tamper(directory):
        unit_py = directory / "resources" / "telecosim" / "fmus" / "operator_side" / "PassivityObserver" / "unit.py"
        unit_py.write_text(unit_py.read_text(encoding="utf-8") + "\n# edited after extraction\n", encoding="utf-8")

    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        running(po_fmu, messages=messages, prepare=tamper)
    assert any("resources/telecosim/fmus/operator_side/PassivityObserver/unit.py differs from the FMU's manifest" in m
               for _, _, m in messages), messages


ISOLATED_YAML = """\
    name: Isolated
    kind: python
    description: reports a constant of a project package and where its code came from
    default_step: 0.001
    default_stop: 0.01
    variables:
      - name: value
        type: Real
        causality: output
        unit: "1"
        description: projpkg.VALUE
      - name: bundled
        type: Boolean
        causality: output
        description: telecosim.fmus.fmi_python.pyunit and projpkg were imported from the FMU's resources
"""
ISOLATED_PY = """\
    from pathlib import Path

    import telecosim.fmus.fmi_python.pyunit
    import projpkg.consts
    from telecosim.fmus.fmi_python.pyunit import PyUnit

    class Isolated(PyUnit):
        def setup(self):
            res = Path(self.resources).resolve()
            self.bundled = all(Path(m.__file__).resolve().is_relative_to(res)
                               for m in (telecosim.fmus.fmi_python.pyunit, projpkg.consts))
            self.value = projpkg.consts.VALUE

        def step(self, t, h):
            pass
"""


def test_fmu_runs_its_bundled_code_not_the_hosts(tmp_path, running, monkeypatch):
    pkg = tmp_path / "src" / "projpkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "consts.py").write_text("VALUE = 1.0\n", encoding="utf-8")
    spec = load_spec(write_unit(tmp_path / "units", "Isolated", ISOLATED_YAML, ISOLATED_PY))
    fmu = build_python(spec, tmp_path / "Isolated.fmu", VERSION, [pkg])
    # the source changes after the build, and the host imports the changed version
    (pkg / "consts.py").write_text("VALUE = 2.0\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    import projpkg.consts
    assert projpkg.consts.VALUE == 2.0
    host_pyunit, path_before = sys.modules["telecosim.fmus.fmi_python.pyunit"], list(sys.path)

    r = running(fmu)
    r.initialize()
    assert r.fmu.getReal([r.vr["value"]]) == [1.0]          # the built code
    assert r.fmu.getBoolean([r.vr["bundled"]]) == [True]
    # and the host is untouched
    assert sys.modules["telecosim.fmus.fmi_python.pyunit"] is host_pyunit is telecosim.fmus.fmi_python.pyunit
    assert sys.modules["projpkg.consts"] is projpkg.consts
    assert sys.path == path_before
    del sys.modules["projpkg"], sys.modules["projpkg.consts"]


# ---------------------------------------------------------------- overhead
def test_per_step_overhead(po_fmu, running, capsys):
    r = running(po_fmu)
    r.initialize()
    vin = r.vrs("force", 4) + r.vrs("velocity", 4)
    vout = [r.vr["power"], r.vr["energy_observed"], r.vr["min_energy"]]
    n = 10_000
    step, cycle = np.empty(n), np.empty(n)
    values = [0.1] * 8
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        r.fmu.doStep(2 * k * DT, DT)
        t1 = clock()
        r.fmu.setReal(vin, values)
        r.fmu.doStep((2 * k + 1) * DT, DT)
        r.fmu.getReal(vout)
        r.fmu.getBoolean([r.vr["passive"]])
        cycle[k] = clock() - t1
        step[k] = t1 - t0
    with capsys.disabled():
        print(f"\nPassivityObserver via FMU2Slave over {n} steps: doStep median {np.median(step) * 1e6:.1f} us "
              f"(p99 {np.percentile(step, 99) * 1e6:.1f} us); setReal(8)+doStep+getReal(3)+getBoolean(1) "
              f"median {np.median(cycle) * 1e6:.1f} us")


def test_outputs_are_valid_while_initializing(po_fmu, running):
    """A master may read outputs between Enter- and ExitInitializationMode (libcosim, OMSimulator do):
    they are computed from the values set so far, not left at 0 (issue 14.2)."""
    r = running(po_fmu)
    r.fmu.setupExperiment(startTime=0.0)
    r.fmu.enterInitializationMode()
    r.fmu.setReal(r.vrs("force", 4), [1.0, 2.0, 0.0, -1.0])
    r.fmu.setReal(r.vrs("velocity", 4), [0.5, 0.25, 3.0, 2.0])
    assert r.fmu.getReal([r.vr["power"]]) == [pytest.approx(1.0 * 0.5 + 2.0 * 0.25 - 2.0)]
    r.fmu.setReal(r.vrs("velocity", 4), [0.0, 0.0, 0.0, 0.0])      # a value set later is seen too
    assert r.fmu.getReal([r.vr["power"]]) == [0.0]
    r.fmu.exitInitializationMode()
    assert r.fmu.getReal([r.vr["power"]]) == [0.0] and not r.errors()
