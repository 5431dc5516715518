"""Fixtures for the Python-backed FMU chain: build units into tmp dirs, run them via fmpy."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from fmu_driver import FmuDriver
from telecosim.fmus.builder.python import build_python
from telecosim.fmus.spec import FMUS_DIR, load_spec

VERSION = "0.1.0-test"
PO_YAML = FMUS_DIR / "operator_side" / "PassivityObserver" / "unit.yaml"


Running = FmuDriver   # an extracted, instantiated FMU recording its log (tests/helpers/fmu_driver.py)


@pytest.fixture
def running():
    opened: list[Running] = []

    def open_(fmu_path, messages: list | None = None, **kwargs) -> Running:
        """``messages``: a list that receives the log messages even if instantiation fails."""
        kwargs.setdefault("instance_name", "inst")
        r = Running(fmu_path, messages=messages, **kwargs)
        opened.append(r)
        return r

    yield open_
    for r in opened:
        r.close()


@pytest.fixture(scope="session")
def po_spec():
    return load_spec(PO_YAML)


@pytest.fixture(scope="session")
def po_fmu(tmp_path_factory, po_spec) -> Path:
    return build_python(po_spec, tmp_path_factory.mktemp("po") / "PassivityObserver.fmu", VERSION)


def write_unit(root: Path, name: str, yaml_text: str, py_text: str) -> Path:
    """A test-only unit folder ``root/name`` with unit.yaml and unit.py; returns the yaml path."""
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "unit.yaml").write_text(textwrap.dedent(yaml_text), encoding="utf-8")
    (folder / "unit.py").write_text(textwrap.dedent(py_text), encoding="utf-8")
    return folder / "unit.yaml"
