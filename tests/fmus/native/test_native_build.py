"""fmus/builder/native.py: packaging, validation, determinism, generated header and sources."""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from telecosim.fmus.builder.modeldescription import guid
from telecosim.fmus.builder.native import (CFLAGS, DEFAULT_VERSION, build_native, fmi_include_dir, generate_header,
                                           native_inputs, native_specs)
from telecosim.fmus.spec import FMUS_DIR

from native_harness import NATIVE_UNITS

SPECS = {s.name: s for s in native_specs()}


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_validate_fmu_no_problems(native_fmus, name):
    assert validate_fmu(str(native_fmus[name])) == []


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_archive_layout(native_fmus, name):
    with zipfile.ZipFile(native_fmus[name]) as zf:
        names = zf.namelist()
        assert names == sorted(names)
        assert set(names) == {
            "modelDescription.xml", f"binaries/linux64/{name}.so", "documentation/index.html",
            "sources/fmu.c", "sources/fmu.h", "sources/fmu_core.c", "sources/fmu_core.h",
            "sources/model.c", "sources/unit_variables.h"} | \
            ({"sources/passivity_layer.h"} if "passivity_layer" in SPECS[name].implements else set())
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in zf.infolist())
        doc = zf.read("documentation/index.html").decode()
        for var in SPECS[name].variables:
            assert f"<code>{var.name}" in doc
        header = zf.read("sources/unit_variables.h").decode()
        assert guid(SPECS[name], DEFAULT_VERSION) in header
    md = read_model_description(str(native_fmus[name]))
    assert md.guid == guid(SPECS[name], DEFAULT_VERSION)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


def test_build_is_deterministic(tmp_path):
    """Same inputs -> identical .fmu bytes (different build directories and output paths)."""
    for name in NATIVE_UNITS:
        a = build_native(SPECS[name], tmp_path / "a")
        b = build_native(SPECS[name], tmp_path / "b" / f"{name}.fmu")
        assert a.name == b.name == f"{name}.fmu"
        assert a.read_bytes() == b.read_bytes(), name
    # no temporary files are left next to the outputs
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(f"{n}.fmu" for n in NATIVE_UNITS)


def test_version_changes_guid(tmp_path):
    spec = SPECS["PSPM"]
    a = build_native(spec, tmp_path / "a", version="1.0.0")
    b = build_native(spec, tmp_path / "b", version="1.0.1")
    assert read_model_description(str(a)).guid != read_model_description(str(b)).guid


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_only_fmi2_symbols_exported(unzipped, name):
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm not available")
    so = unzipped[name] / "binaries" / "linux64" / f"{name}.so"
    out = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True,
                         check=True, encoding="utf-8").stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.strip()}
    assert symbols and all(s.startswith("fmi2") for s in symbols), sorted(symbols)
    for required in ("fmi2Instantiate", "fmi2DoStep", "fmi2GetFMUstate", "fmi2GetRealStatus",
                     "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives"):
        assert required in symbols


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_header_table_matches_declaration(name):
    """vr -> (type, causality, name) rows of the generated header follow UnitSpec.scalars."""
    spec = SPECS[name]
    text = generate_header(spec)
    rows = re.findall(r'\{(VAR_\w+), (CAUS_\w+), offsetof\(Variables, (\w+)\)[^"]*"([^"]+)"\}, '
                      r'/\* vr (\d+) \*/', text)
    assert len(rows) == len(spec.scalars)
    for (vtype, caus, base, fmi_name, vr), s in zip(rows, spec.scalars):
        assert (int(vr), fmi_name, base) == (s.vr, s.name, s.base)
        assert vtype == "VAR_" + s.type.upper() and caus == "CAUS_" + s.causality.upper()
    assert f"#define N_VARIABLES {len(spec.scalars)}" in text
    for var in spec.variables:
        assert re.search(rf"\b(double|int) {var.name}(\[{var.size}\])?;", text)


def test_sources_rebuild(tmp_path, unzipped):
    """The sources/ of an FMU compile as they are (what a user would do to rebuild)."""
    src = unzipped["PSPM"] / "sources"
    out = tmp_path / "PSPM.so"
    subprocess.run(["cc", *CFLAGS, "-I", str(src), "-I", str(fmi_include_dir()),
                    str(src / "fmu.c"), str(src / "fmu_core.c"), str(src / "model.c"), "-o", str(out),
                    "-lm"], check=True)
    assert out.stat().st_size > 0


def test_native_inputs():
    spec = SPECS["MasterDevice"]
    inputs = native_inputs(spec)
    assert inputs == sorted(set(inputs))
    for p in (FMUS_DIR / "fmi_c" / "fmu.c", FMUS_DIR / "fmi_c" / "fmu.h",
              FMUS_DIR / "fmi_c" / "fmu_core.c", FMUS_DIR / "fmi_c" / "fmu_core.h",
              spec.source_dir / "model.c", spec.source_dir / "unit.yaml",
              FMUS_DIR / "builder" / "native.py", FMUS_DIR / "builder" / "modeldescription.py"):
        assert p.resolve() in inputs
    assert all(p.is_file() for p in inputs)


def test_compile_error_is_reported(tmp_path, monkeypatch):
    from telecosim.fmus.builder.native import BuildError
    monkeypatch.setenv("CC", "cc -DFORCE_ERROR=1 -include /nonexistent/header.h")
    with pytest.raises(BuildError, match="compilation failed"):
        build_native(SPECS["Operator"], tmp_path)
    assert not list(tmp_path.iterdir())
