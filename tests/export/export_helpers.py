"""Helpers of the export tests (imported by conftest.py and the test modules)."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sysconfig
import venv
from pathlib import Path

HERE = Path(__file__).resolve().parent
HOST_SOURCE = HERE / "host.c"


def compile_host(out: Path, cc: str = "cc") -> Path:
    """tests/export/host.c compiled into ``out`` as a C99 program linked with libdl only, against the FMI
    headers of the FMUs' own front ends (fmpy's copy)."""
    from telecosim.fmus.builder.native import fmi_include_dir
    cmd = [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-I", str(fmi_include_dir()),
           str(HOST_SOURCE), "-o", str(out), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8")
    assert proc.returncode == 0, proc.stderr
    return out


def _native_specs() -> dict:
    from telecosim.fmus.builder.native import native_specs
    return {s.name: s for s in native_specs()}


#: every native unit declared under fmus/<role>/ (a new unit is exported and run by the host tests unlisted)
NATIVE_UNITS = tuple(_native_specs())


def host_sets(name: str) -> dict:
    """Start values for a run of the native unit ``name`` in the C host, from its unit.yaml: every Real input
    0.5, so that an output that follows an input moves (the tests' own values, where they have them, win)."""
    return {s.name: 0.5 for s in _native_specs()[name].scalars if s.causality == "input" and s.type == "Real"}
#: a process environment without any Python variable: what a C host on the target has
BARE_ENV = {"PATH": "/usr/bin:/bin", "LANG": "C"}


def extract(fmu: Path, directory: Path) -> Path:
    from telecosim.orchestrator.fmi.fmu_loader import safe_extract
    return safe_extract(fmu, directory)


def model_description(path):
    from fmpy import read_model_description
    return read_model_description(str(path), validate=False)


class HostRun:
    """The result of one run of the C host: return code, outputs by name, log."""

    def __init__(self, proc, names):
        self.returncode = proc.returncode
        self.stdout, self.stderr = proc.stdout, proc.stderr
        self.rows = []
        for line in proc.stdout.splitlines():
            if not line.startswith("t="):
                continue
            parts = line.split()
            row = {"time": float(parts[0][2:])}
            for part in parts[1:]:
                key, value = part.split("=")
                row[names[key]] = float(value)
            self.rows.append(row)

    @property
    def last(self) -> dict:
        return self.rows[-1]


def run_host(host: Path, unzipdir: Path, steps: int, step: float | None = None, sets: dict | None = None,
             outputs=None, every: int = 0, env=None, extra=(), timeout=300) -> HostRun:
    """Run the C host on an extracted FMU. ``sets``: FMI name -> value (initialization
    mode); ``outputs``: FMI names read after the steps (default: every output)."""
    md = model_description(unzipdir)
    by_name = {v.name: v for v in md.modelVariables}
    step = step if step is not None else float(md.defaultExperiment.stepSize)
    args = [str(host), str(unzipdir), md.coSimulation.modelIdentifier, md.guid, repr(step), str(steps)]
    if every:
        args += ["--every", str(every)]
    args += list(extra)
    names = {}
    for name, value in (sets or {}).items():
        v = by_name[name]
        args.append(f"{v.type[0]}:{v.valueReference}={float(value) if v.type == 'Real' else int(value)}")
    for name in outputs if outputs is not None else [v.name for v in md.modelVariables if v.causality == "output"]:
        v = by_name[name]
        key = f"{v.type[0]}:{v.valueReference}"
        names[key] = name
        args.append(key)
    proc = subprocess.run(args, capture_output=True, text=True, env=env if env is not None else dict(os.environ),
                          timeout=timeout, encoding="utf-8")
    return HostRun(proc, names)


def third_party_python(root: Path) -> Path:
    """A venv under ``root`` whose site-packages points at ours without processing our .pth files: the
    third-party packages, not this project (what a foreign tool's interpreter has). Returns its python."""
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
