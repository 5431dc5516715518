"""Fixtures for the Python-backed FMU chain: build units into tmp dirs, run them via fmpy."""
from __future__ import annotations

import ctypes
import shutil
import textwrap
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy

from fmus.python_build import build_python
from fmus.spec import FMUS_DIR, load_spec

VERSION = "0.1.0-test"
PO_YAML = FMUS_DIR / "python" / "PassivityObserver" / "unit.yaml"


class Running:
    """An extracted, instantiated FMU (FMU2Slave) recording its log messages."""

    def __init__(self, fmu_path: Path, instance_name: str = "inst", logging_on: bool = False,
                 prepare=None, guid: str | None = None):
        self.dir = Path(extract(str(fmu_path)))
        if prepare is not None:
            prepare(self.dir)    # e.g. tamper with the extracted files
        self.md = read_model_description(str(self.dir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        if not hasattr(self, "messages"):
            self.messages: list[tuple[int, str, str]] = []

        def logger(env, name, status, category, message):
            self.messages.append((status, (category or b"").decode(), message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))  # formats the printf-style message, as fmpy.simulate_fmu does
        self._callbacks = cb
        self.fmu = FMU2Slave(guid=guid or self.md.guid, unzipDirectory=str(self.dir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.freed = True
        try:
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        except Exception:
            self.fmu.freeLibrary()
            shutil.rmtree(self.dir, ignore_errors=True)
            raise
        self.freed = False

    def initialize(self, **reals):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in reals.items():
            self.fmu.setReal([self.vr[name]], [value])
        self.fmu.exitInitializationMode()

    def vrs(self, base: str, n: int) -> list[int]:
        return [self.vr[f"{base}[{k}]"] for k in range(1, n + 1)]

    def errors(self) -> list[str]:
        return [m for status, _, m in self.messages if status >= 3]

    def close(self):
        if not self.freed:
            self.freed = True
            try:
                self.fmu.terminate()
            except Exception:  # noqa: BLE001 - a failed unit may refuse; free anyway
                pass
            self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def running():
    opened: list[Running] = []

    def open_(fmu_path, messages: list | None = None, **kwargs) -> Running:
        """``messages``: a list that receives the log messages even if instantiation fails."""
        r = Running.__new__(Running)
        r.messages = messages if messages is not None else []
        Running.__init__(r, fmu_path, **kwargs)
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
    (folder / "unit.yaml").write_text(textwrap.dedent(yaml_text))
    (folder / "unit.py").write_text(textwrap.dedent(py_text))
    return folder / "unit.yaml"
