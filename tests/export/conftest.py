"""Fixtures of the export tests: the exported FMUs, the C host, and an interpreter without this project."""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:   # export_helpers, for the test modules
    sys.path.insert(0, str(HERE))

from export_helpers import HOST_SOURCE  # noqa: E402

# The FMI 2.0 headers of the FMUs' own front ends: the host is compiled against the same set.
from telecosim.fmus.builder.native import fmi_include_dir  # noqa: E402


@pytest.fixture(scope="session")
def host_exe(tmp_path_factory) -> Path:
    """tests/export/host.c compiled as a C99 program linked with libdl only."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip(f"no C compiler '{cc}'")
    out = tmp_path_factory.mktemp("host") / "host"
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-I", str(fmi_include_dir()),
           str(HOST_SOURCE), "-o", str(out), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8")
    assert proc.returncode == 0, proc.stderr
    return out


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
    root = tmp_path_factory.mktemp("isolated")
    venv.EnvBuilder(with_pip=False).create(root / "env")
    site = next((root / "env" / "lib").glob("python*/site-packages"))
    lines = [sysconfig.get_paths()["purelib"]]
    if importlib.util.find_spec("cmeel_pth") is not None:   # Pinocchio's wheels find their libraries through it
        lines.append("import cmeel_pth")
    (site / "third_party.pth").write_text("\n".join(lines) + "\n", encoding="utf-8")
    python = root / "env" / "bin" / "python"
    probe = subprocess.run([str(python), "-c", "import importlib.util as u, numpy, fmpy, cv2, yaml; "
                            "print(u.find_spec('models') is None and u.find_spec('orchestrator') is None)"],
                           cwd=root, capture_output=True, text=True, encoding="utf-8")
    assert probe.stdout.strip() == "True", (probe.stdout, probe.stderr)
    return python
