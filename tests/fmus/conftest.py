"""Fixtures for the native FMU tests: the units are built once per session with build_native."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
for _p in (ROOT, HERE):  # the repository (fmus package) and native_harness
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from telecosim.fmus.builder.native import build_native, native_specs  # noqa: E402

from native_harness import NATIVE_UNITS, Unit  # noqa: E402




@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict[str, Path]:
    """name -> built .fmu, in a session-scoped temporary directory."""
    out = tmp_path_factory.mktemp("native_fmus")
    specs = {s.name: s for s in native_specs()}
    assert set(NATIVE_UNITS) <= set(specs), sorted(specs)
    return {name: build_native(specs[name], out) for name in NATIVE_UNITS}


@pytest.fixture(scope="session")
def unzipped(native_fmus, tmp_path_factory) -> dict[str, Path]:
    """name -> directory of the extracted .fmu (fmpy.extract), shared by the tests."""
    from native_harness import unpack
    base = tmp_path_factory.mktemp("unzipped")
    return {name: unpack(path, base / name) for name, path in native_fmus.items()}


@pytest.fixture
def make_unit(native_fmus, unzipped):
    """make_unit('MasterDevice', 'name') -> a fresh instantiated Unit; freed after the test."""
    units: list[Unit] = []

    def make(name: str, instance_name: str | None = None) -> Unit:
        unit = Unit(native_fmus[name], unzipped[name], instance_name or f"{name.lower()}1")
        units.append(unit)
        return unit

    yield make
    for unit in units:
        unit.close()
