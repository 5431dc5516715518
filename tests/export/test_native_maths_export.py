"""The controllers' native maths travel inside their exported FMUs (models/native, issue 30).

The library is bundled beside its binding in resources/telecosim/models/native/ and served by the host Python's
pinocchio; in the C host with an empty environment (the FMU starts its own interpreter) the controllers run it:
no "native_maths" warning (the fallback's), outputs that differ from ``native_maths = false`` (the Python path,
which rounds otherwise) within the declared tolerance.
"""
from __future__ import annotations

import pytest

from export_helpers import extract, model_description, run_host
from telecosim.models import native

CONTROLLERS = {"GripperController": "qd_G", "CameraController": "qd_C"}
STEPS = 5
#: inputs that make the controllers move: joints off the wrist's singularity, the operator's lambda, v_G
MOVING = {"q_G": [0.1, -0.6, 0.4, 0.2, 0.9, -0.3], "q_C": [0.2, -0.4, 0.5, -0.1, 0.7, 0.3],
          "lambda": [0.02, 0.1, -0.03, 0.04], "v_G": [0.05, -0.02, 0.03]}


@pytest.mark.parametrize("name", CONTROLLERS)
def test_an_exported_controller_runs_its_native_maths_in_a_bare_environment(host_exe, exported, tmp_path, name):
    unzipdir = extract(exported[name], tmp_path / name)
    assert (unzipdir / "resources" / "telecosim" / "models" / "native" / native.LIBRARY).is_file()
    names = {v.name for v in model_description(unzipdir).modelVariables if v.causality == "input"}
    moving = {f"{base}[{i + 1}]": x for base, values in MOVING.items() for i, x in enumerate(values)
              if f"{base}[{i + 1}]" in names}
    assert moving
    runs = {on: run_host(host_exe, unzipdir, STEPS, env={}, sets={**moving, "native_maths": on}, extra=["--logging"])
            for on in (True, False)}
    for run in runs.values():
        assert run.returncode == 0, run.stderr
        assert "native_maths" not in run.stderr, run.stderr
    outputs = [n for n in runs[True].last if n.split("[")[0] == CONTROLLERS[name]]
    assert len(outputs) == 6 and any(runs[True].last[n] for n in outputs)
    differences = [abs(runs[True].last[n] - runs[False].last[n]) for n in outputs]
    assert 0.0 < max(differences) <= native.TOLERANCE, differences
