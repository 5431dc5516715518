"""Every exported Python-backed FMU runs from its own bundle (issue 14.1).

The host here is a fresh virtual environment whose interpreter sees the third-party packages
(numpy, fmpy, Pinocchio, DART, OpenCV, PyYAML, pythonfmu) but NOT this project: what any other
machine with those packages looks like. A unit that imported the project's code lazily (after the
FMU's bundle was loaded) would fail there with "No module named 'models'".
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


from telecosim.fmus.spec import all_specs

HERE = Path(__file__).resolve().parent
PYTHON_UNITS = [s.name for s in all_specs() if s.kind == "python"]


def test_every_python_fmu_runs_without_the_project(third_party_only, exported, tmp_path):
    fmus = [str(exported[name]) for name in PYTHON_UNITS]
    run = subprocess.run([str(third_party_only), str(HERE / "isolated_driver.py"), *fmus], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600, encoding="utf-8")
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    failed = {Path(k).stem: v["error"] for k, v in report["results"].items() if not v["ok"]}
    assert not failed, failed
    assert sorted(Path(k).stem for k in report["results"]) == sorted(PYTHON_UNITS)
    assert sys.executable != str(third_party_only)
