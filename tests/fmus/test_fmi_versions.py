"""One build and one loader for both FMI versions: the commands of docs/export.md ("FMI 3.0") run as
written, and the version is a strategy of the build (native.Layer, modeldescription writers) and of the
loader (fmu_loader.FmiVersion), not a second module."""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from telecosim.errors import BuildError
from telecosim.fmus.builder import build_all, project_version
from telecosim.fmus.builder.native import FMI2, FMI3, build_native, native_specs
from telecosim.orchestrator.fmi import fmu_loader

ROOT = Path(__file__).resolve().parents[2]
SPECS = {s.name: s for s in native_specs()}


def _doc_commands() -> list[str]:
    text = (ROOT / "docs" / "export.md").read_text(encoding="utf-8")
    section = text[text.index("## FMI 3.0"):]
    block = re.search(r"```sh\n(.*?)```", section, re.S).group(1)
    return [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]


def test_the_documented_fmi3_build_commands(tmp_path):
    """Both commands as docs/export.md gives them (build dir redirected to tmp): FMI 3.0 FMUs, the same
    bytes as build_native's; the second run of the forced one rebuilds, to the same bytes."""
    commands = _doc_commands()
    assert len(commands) == 2 and all("--fmi 3.0" in c for c in commands)
    env = dict(os.environ, TELECOSIM_BUILD_DIR=str(tmp_path / "build"))
    out = tmp_path / "OUT"
    for command in commands:
        argv = [sys.executable if a == "python" else str(out) if a == "OUT" else a for a in shlex.split(command)]
        run = subprocess.run(argv, env=env, capture_output=True, text=True, encoding="utf-8", cwd=tmp_path)
        assert run.returncode == 0, run.stderr
    every = sorted((tmp_path / "build" / "fmus3").glob("*.fmu"))
    assert [p.stem for p in every] == sorted(SPECS)
    reference = build_native(SPECS["PSPM"], tmp_path / "ref.fmu", project_version(), "3.0")
    assert (out / "PSPM.fmu").read_bytes() == (tmp_path / "build" / "fmus3" / "PSPM.fmu").read_bytes() \
        == reference.read_bytes()
    with zipfile.ZipFile(reference) as zf:
        assert "binaries/x86_64-linux/PSPM.so" in zf.namelist() and "sources/fmu3.c" in zf.namelist()


def test_the_two_builds_differ_only_where_the_layer_says(tmp_path):
    fmu2 = build_native(SPECS["Operator"], tmp_path / "2.fmu")
    fmu3 = build_native(SPECS["Operator"], tmp_path / "3.fmu", fmi_version="3.0")
    with zipfile.ZipFile(fmu2) as z2, zipfile.ZipFile(fmu3) as z3:
        names2, names3 = set(z2.namelist()), set(z3.namelist())
        assert names2 - names3 == {"binaries/linux64/Operator.so", "sources/fmu.c"}
        assert names3 - names2 == {"binaries/x86_64-linux/Operator.so", "sources/fmu3.c",
                                   "sources/buildDescription.xml"}
        for name in ("sources/model.c", "sources/fmu.h", "sources/fmu_core.c", "sources/fmu_core.h"):
            assert z2.read(name) == z3.read(name)
        assert b'fmiVersion="2.0"' in z2.read("modelDescription.xml")
        assert b'fmiVersion="3.0"' in z3.read("modelDescription.xml")
    assert (FMI2.layer, FMI3.layer) == ("fmu.c", "fmu3.c")


def test_fmi3_covers_the_native_units_only(tmp_path):
    with pytest.raises(KeyError, match="for FMI 3.0: Vision"):
        build_all(tmp_path, ["Vision"], log=None, fmi_version="3.0")
    with pytest.raises(BuildError, match="'4.0'"):
        build_native(SPECS["PSPM"], tmp_path, fmi_version="4.0")


def test_one_loader_class_for_both_versions():
    """No per-version copy of the loader: its version-specific parts are FmiVersion's."""
    assert not hasattr(fmu_loader, "LoadedUnit3") and not hasattr(fmu_loader, "Block3")
    assert {v.version for v in fmu_loader.VERSIONS.values()} == {"2.0", "3.0"}
    assert fmu_loader.FMI2.setters() == ("Real", "Integer", "Boolean", "String")
    assert fmu_loader.FMI3.setters() == ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                                         "Int64", "UInt64", "Boolean", "String", "Binary")   # every type (issue 29)
    with pytest.raises(fmu_loader.BadFmu, match="fmiVersion '1.0'"):
        fmu_loader.fmi_version("x.fmu", type("MD", (), {"fmiVersion": "1.0"})())
