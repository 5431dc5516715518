"""Every exported FMU starts in a bare environment (issue 24).

A foreign tool started by a service manager, a container or a batch system has an empty
environment (``env -i``): the C locale, whose encoding is ASCII. The Python-backed FMUs
must not depend on it: their embedded interpreter runs in UTF-8 mode (python_runtime.c),
and every file the units read names its encoding (tests/test_text_encoding.py), so they
also run in a Python host whose default encoding is ASCII. CameraController's unit.yaml
holds a '§': before, it failed to instantiate in both with UnicodeDecodeError('ascii').

Every unit of the export, FMI 2.0 and FMI 3.0, is instantiated and
stepped in the C host (host.c) with an empty environment; and checked as an FMU checker
does (fmpy's validation, then a simulation: bare_checker.py), in one Python process with
no environment but PYTHONUTF8=0 (UTF-8 mode off, so ASCII as Python's default encoding).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from export_helpers import HERE, extract, model_description, run_host
from telecosim.fmus.spec import all_specs

#: what `env -i` leaves a program: nothing (so the C locale)
EMPTY_ENV: dict = {}
#: a Python host in the C locale without the UTF-8 mode Python would otherwise choose there
ASCII_PYTHON_ENV = {"PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
STEPS = 10
SPECS = {s.name: s for s in all_specs()}
FMUS = [(name, version) for version in ("2.0", "3.0") for name in SPECS]   # every unit in both versions


def _fmu(exported, name, version):
    if version == "2.0":
        return exported[name]
    return next(path for path, _ in exported["result"].fmi3 if path.stem == name)


@pytest.mark.parametrize("name,version", FMUS, ids=[f"{n}-fmi{v}" for n, v in FMUS])
def test_every_fmu_steps_in_the_c_host_with_an_empty_environment(host_exe, exported, tmp_path, name, version):
    unzipdir = extract(_fmu(exported, name, version), tmp_path / name)
    run = run_host(host_exe, unzipdir, STEPS, env=EMPTY_ENV,
                   extra=["--no-python", "--logging"] + (["--fmi3"] if version == "3.0" else []))
    assert "UnicodeDecodeError" not in run.stderr, run.stderr
    assert run.returncode == 0, run.stderr
    step = float(model_description(unzipdir).defaultExperiment.stepSize)
    assert math.isclose(run.last["time"], STEPS * step, rel_tol=1e-12)
    assert run.last and all(math.isfinite(x) for x in run.last.values()), run.last
    if SPECS[name].kind == "python":   # the FMU started the interpreter itself, in UTF-8 mode
        assert "no Python in the host process" in run.stderr and "UTF-8 mode" in run.stderr, run.stderr


def test_the_embedded_interpreter_stays_in_utf8_mode_when_the_host_says_otherwise(host_exe, exported, tmp_path):
    """PYTHONUTF8=0 in the host's environment is for the host's own Python, if any: the unit's
    interpreter still runs in UTF-8 mode (else the front end's check would refuse the start)."""
    unzipdir = extract(exported["CameraController"], tmp_path / "cc")
    run = run_host(host_exe, unzipdir, STEPS, env={"PYTHONUTF8": "0"}, extra=["--no-python", "--logging"])
    assert run.returncode == 0, run.stderr
    assert "(Python 3.11" in run.stderr and ", UTF-8 mode)" in run.stderr, run.stderr


def test_every_fmu_passes_a_checker_in_a_python_host_whose_encoding_is_ascii(exported):
    paths = [str(_fmu(exported, name, version)) for name, version in FMUS]
    proc = subprocess.run([sys.executable, str(HERE / "bare_checker.py"), str(STEPS), *paths],
                          capture_output=True, text=True, encoding="utf-8", env=ASCII_PYTHON_ENV, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line.partition(" ")[2]) for line in proc.stdout.splitlines() if line.startswith("CHECK ")]
    host, results = lines[0], lines[1:]
    # the host really reads text as ASCII (else this test proves nothing)
    assert host == {"preferred_encoding": "ANSI_X3.4-1968", "utf8_mode": 0}, host
    assert [r["fmu"] for r in results] == paths
    for r in results:
        log = [line for line in proc.stdout.splitlines() if "Fatal" in line or "Error" in line]  # fmpy prints it
        assert "error" not in r, f"{r['fmu']}: {r['error']}\n" + "\n".join(log[-3:])
        assert r["problems"] == [], r
        assert r["rows"] == STEPS + 1 and math.isclose(r["stop"], STEPS * r["step"], rel_tol=1e-12), r
        assert r["finite"] and r["outputs"] > 0, r
