"""fmus/builder/python.py ships byte-code: every bundled source's __pycache__ file, hash-based (PEP 552), used by
the interpreter that loads the FMU (nothing compiled at load), ignored by another one, checked by the manifest."""
from __future__ import annotations

import functools
import importlib.util
import json
import marshal
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from telecosim.fmus.builder.python import PYC_INVALIDATION

HELPERS = Path(__file__).resolve().parents[2] / "helpers"


def bundled_sources(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as zf:
        return {n: zf.read(n) for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py")}


def expected_pyc(source: str) -> str:
    """The interpreter's own rule for where the byte-code of ``source`` lives (importlib.util)."""
    return importlib.util.cache_from_source("/" + source)[1:]


def test_every_bundled_source_carries_its_byte_code(po_fmu):
    assert PYC_INVALIDATION.name == "CHECKED_HASH"
    with zipfile.ZipFile(po_fmu) as zf:
        names = set(zf.namelist())
        sources = bundled_sources(po_fmu)
        assert len(sources) >= 15
        for source, text in sources.items():
            pyc = zf.read(expected_pyc(source))
            assert pyc[:4] == importlib.util.MAGIC_NUMBER, source
            assert int.from_bytes(pyc[4:8], "little") == 0b11, f"{source}: hash-based, checked against its source"
            assert pyc[8:16] == importlib.util.source_hash(text), f"{source}: the hash of the source it ships with"
            code = marshal.loads(pyc[16:])
            assert code == compile(text, source, "exec", dont_inherit=True, optimize=0), source
        pycs = {n for n in names if n.endswith(".pyc")}
    assert pycs == {expected_pyc(s) for s in sources}


# Loads the FMU through fmpy (pythonfmu -> the entry module -> the bundle's own import), records every module
# the import system compiles from source, steps the unit, and prints what it saw. argv: fmu, cache tag or "".
LOAD_SCRIPT = r"""
import importlib.machinery, json, os, sys
from pathlib import Path
sys.dont_write_bytecode = False                       # a compile would leave a new .pyc behind
if sys.argv[2]:
    sys.implementation.cache_tag = sys.argv[2]        # as another Python version: other __pycache__ names
compiled = []
source_to_code = importlib.machinery.SourceFileLoader.source_to_code
def spy(self, data, path, *args, **kwargs):
    compiled.append(str(path))
    return source_to_code(self, data, path, *args, **kwargs)
importlib.machinery.SourceFileLoader.source_to_code = spy
from fmu_driver import FmuDriver
unit = FmuDriver(Path(sys.argv[1]))
root = str(unit.dir)
shipped = sorted(str(p.relative_to(root)) for p in Path(root).rglob("*.pyc"))
unit.initialize()
unit.set({"force": [1.0, -2.0, 0.5, 0.25], "velocity": [0.1, 0.2, -0.3, 0.4]})
unit.step(0.0, 0.001)
outputs = {"power": unit["power"], "energy_observed": unit["energy_observed"]}
pycs = sorted(str(p.relative_to(root)) for p in Path(root).rglob("*.pyc"))
unit.close()
print(json.dumps({"compiled": [p for p in compiled if p.startswith(root)], "shipped": shipped, "after": pycs,
                  "outputs": {k: [float(x) for x in (v if hasattr(v, "__len__") else [v])] for k, v in outputs.items()}}))
"""


def load_in_fresh_process(fmu: Path, cache_tag: str = "") -> dict:
    run = subprocess.run([sys.executable, "-c", LOAD_SCRIPT, str(fmu), cache_tag], capture_output=True, text=True,
                         timeout=120, env={**os.environ, "PYTHONPATH": str(HELPERS)}, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_the_interpreter_imports_the_shipped_byte_code_and_compiles_nothing(po_fmu):
    own = load_in_fresh_process(po_fmu)
    assert own["compiled"] == [], "modules of the FMU compiled from source at load"
    assert own["shipped"] and own["after"] == own["shipped"], "no byte-code written beside the shipped files"
    # an interpreter with another cache tag does not see them: it compiles the sources and computes the same
    other = load_in_fresh_process(po_fmu, "cpython-0")
    assert any(p.endswith("PassivityObserver/unit.py") for p in other["compiled"])
    assert len(other["compiled"]) >= 5
    assert other["outputs"] == own["outputs"]


@functools.lru_cache(maxsize=1)
def another_python() -> str | None:
    """A CPython 3 (pyenv's, or on PATH) whose cache tag is not ours and that runs, newest first."""
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    for minor in range(20, 7, -1):
        installed = sorted(pyenv.glob(f"3.{minor}.*/bin/python3.{minor}"))
        path = str(installed[-1]) if installed else shutil.which(f"python3.{minor}")
        if not path:
            continue
        try:
            tag = subprocess.run([path, "-S", "-c", "import sys; print(sys.implementation.cache_tag)"],
                                 capture_output=True, text=True, timeout=20, encoding="utf-8")
        except (OSError, subprocess.TimeoutExpired):
            continue
        if tag.returncode == 0 and tag.stdout.strip() not in ("", sys.implementation.cache_tag):
            return path
    return None


@pytest.mark.skipif(another_python() is None, reason="no other Python version on PATH")
def test_another_python_version_imports_the_sources(po_fmu, tmp_path):
    with zipfile.ZipFile(po_fmu) as zf:
        zf.extractall(tmp_path)
    run = subprocess.run([another_python(), "-S", "-B", "-c",
                          "import sys; sys.path.insert(0, sys.argv[1]); import telecosim.errors as e; "
                          "print(sys.implementation.cache_tag, e.EXIT_BAD_INPUT, e.__file__)",
                          str(tmp_path / "resources")], capture_output=True, text=True, timeout=60, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    tag, code, path = run.stdout.split()
    assert tag != sys.implementation.cache_tag and code == "2" and path.endswith("telecosim/errors.py")


def test_modified_byte_code_is_refused_by_the_manifest(po_fmu, running):
    pyc = expected_pyc("resources/telecosim/fmus/operator_side/PassivityObserver/unit.py")

    def tamper(directory):
        path = directory / pyc
        data = bytearray(path.read_bytes())
        data[-1] ^= 0xFF
        path.write_bytes(bytes(data))

    messages = []
    with pytest.raises(Exception, match="Failed to instantiate"):
        running(po_fmu, messages=messages, prepare=tamper)
    assert any(f"bundled file {pyc} differs from the FMU's manifest" in m for _, _, m in messages), messages
