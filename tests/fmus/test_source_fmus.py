"""The native FMUs are source FMUs (issue 14.5): <SourceFiles> lists what sources/ must compile, they build
with either FMI 2.0 header set, and `fmpy compile` gives a binary that computes the same results."""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from telecosim.fmus.builder.native import CFLAGS, fmi_include_dir, native_specs
from telecosim.fmus.builder.python import SHIM_C_SOURCES

ROOT = Path(__file__).resolve().parents[2]
NATIVE = [spec.name for spec in native_specs()]
WARNINGS = ["-Wall", "-Wextra", "-Werror"]


@pytest.fixture(scope="module")
def header_sets(tmp_path_factory) -> dict[str, Path]:
    """fmpy's headers (FMI 2.0.1+) and the same with the 2.0 release's const callback fields (#216); the FMI 3.0
    headers (the C host drives FMI 3.0 FMUs too) in both."""
    new = fmi_include_dir()
    old = tmp_path_factory.mktemp("fmi2.0")
    for header in [*new.glob("fmi2*.h"), *new.glob("fmi3*.h")]:
        shutil.copy(header, old / header.name)
    types = (old / "fmi2FunctionTypes.h").read_text(encoding="utf-8")
    struct = re.search(r"typedef struct \{(.*?)\} fmi2CallbackFunctions;", types, re.S)
    consted = re.sub(r"^(\s+)(fmi2\w+\s+\w+;)", r"\1const \2", struct.group(1), flags=re.M)
    assert consted.count("const ") == 5
    (old / "fmi2FunctionTypes.h").write_text(types.replace(struct.group(1), consted), encoding="utf-8")
    return {"2.0.1+": new, "2.0": old}


def unpack(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


@pytest.mark.parametrize("name", NATIVE)
def test_sources_are_declared_and_compile_with_either_header_set(project_fmus, header_sets, tmp_path, name):
    md = read_model_description(str(project_fmus[name]))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles      # fmpy's reading of <SourceFiles>
    assert files == ["fmu.c", "fmu_core.c", "model.c"]
    src = unpack(project_fmus[name], tmp_path / "fmu") / "sources"
    for label, include in header_sets.items():
        out = tmp_path / f"{label}.so"
        run = subprocess.run(["cc", *CFLAGS, "-I", str(src), "-I", str(include), *(str(src / f) for f in files),
                              "-o", str(out), "-lm"], capture_output=True, text=True, encoding="utf-8")
        assert run.returncode == 0, (label, run.stderr)


@pytest.mark.parametrize("what", ["python front end", "C host"])
def test_the_other_c_front_ends_compile_with_either_header_set(header_sets, tmp_path, what):
    sources = [str(s) for s in SHIM_C_SOURCES] if what == "python front end" else [str(ROOT / "tests/export/host.c")]
    defines = ['-DTELECOSIM_GUID="{x}"', '-DTELECOSIM_MODEL="X"'] if what == "python front end" else []
    for label, include in header_sets.items():
        run = subprocess.run(["cc", "-std=gnu11", *WARNINGS, "-c", *defines, "-I", str(include), *sources],
                             cwd=tmp_path, capture_output=True, text=True, encoding="utf-8")
        assert run.returncode == 0, (label, run.stderr)


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compile needs cmake")
@pytest.mark.parametrize("name", NATIVE)
def test_fmpy_compile_rebuilds_a_binary_with_the_same_results(project_fmus, tmp_path, name):
    from fmpy.build import build_platform_binary
    unzipped = unpack(project_fmus[name], tmp_path / "source_fmu")
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "cmake")
    assert (unzipped / "binaries" / "linux64" / f"{name}.so").is_file()
    ours = simulate_fmu(str(project_fmus[name]))
    rebuilt = simulate_fmu(str(unzipped))
    assert ours.dtype.names == rebuilt.dtype.names and len(ours) == len(rebuilt) > 10
    for field in ours.dtype.names:
        assert np.allclose(ours[field], rebuilt[field], rtol=1e-12, atol=1e-12), field
