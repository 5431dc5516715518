"""Fixtures of the export tests: the exported FMUs, the C host, and an interpreter without this project."""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:   # export_helpers, for the test modules
    sys.path.insert(0, str(HERE))

from export_helpers import compile_host, third_party_python  # noqa: E402


@pytest.fixture(scope="session")
def host_exe(tmp_path_factory) -> Path:
    """tests/export/host.c compiled as a C99 program linked with libdl only."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip(f"no C compiler '{cc}'")
    return compile_host(tmp_path_factory.mktemp("host") / "host", cc)


@pytest.fixture(scope="session")
def exported(tmp_path_factory) -> dict:
    """Every unit exported once: name -> .fmu in the export folder (plus 'dir' and 'result')."""
    from telecosim.orchestrator.fmi.export import export
    out = tmp_path_factory.mktemp("export") / "fmus"
    result = export([], out, log=None)
    fmus = {f.name: f.path for f in result.fmus}
    return {"dir": out, "result": result, **fmus}


@pytest.fixture(scope="session")
def third_party_only(tmp_path_factory) -> Path:
    """A venv whose site-packages points at ours, without processing our .pth files (no project)."""
    return third_party_python(tmp_path_factory.mktemp("isolated"))
