"""Exported FMUs in a plain C host (tests/export/host.c): no Python in the host process.

Native FMUs must load and run anywhere. Python-backed FMUs load libpython
themselves when their host has none (fmus/fmi_python/python_runtime.c), find the exporting
environment through resources/python_env.txt, and fail cleanly (fmi2Instantiate
returns NULL after a logged error) when the runtime cannot be loaded.
"""
from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

from export_helpers import BARE_ENV, NATIVE_UNITS, extract, host_sets, model_description, run_host

STEPS = 1000


def _fmpy_reference(fmu, unzipdir, steps, step, sets, outputs):
    """The same run as the host's, through fmpy's FMU2Slave (in this Python process)."""
    from fmpy.fmi2 import FMU2Slave
    md = model_description(unzipdir)
    by_name = {v.name: v for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ref")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0, stopTime=steps * step)
    slave.enterInitializationMode()
    for name, value in sets.items():
        v = by_name[name]
        getattr(slave, f"set{v.type}")([v.valueReference], [value])
    slave.exitInitializationMode()
    for k in range(steps):
        slave.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
    out = {}
    for name in outputs:
        v = by_name[name]
        out[name] = float(getattr(slave, f"get{v.type}")([v.valueReference])[0])
    slave.terminate()
    slave.freeInstance()
    return out


def test_host_links_no_python(host_exe):
    readelf = shutil.which("readelf")
    if readelf is None:
        pytest.skip("no readelf")
    dynamic = subprocess.run([readelf, "-d", str(host_exe)], capture_output=True, text=True, check=True, encoding="utf-8").stdout
    needed = [line for line in dynamic.splitlines() if "NEEDED" in line]
    assert needed and not any("python" in line for line in needed), needed


# inputs driving each native unit away from its rest state
NATIVE_SETS = {
    "MasterDevice": {"tau_h[1]": 0.5, "tau_h[2]": -0.2, "y_bar[3]": 0.01},
    "PSPM": {"f[1]": 2.0, "packet_count": 1, "x_M[1]": 0.001},
    "Operator": {"seg_count": 1, "seg_t0[1]": 0.1, "seg_duration[1]": 0.3, "seg_axis[1]": 1,
                 "seg_target[1]": 0.05, "x_M[2]": 0.01},
    "NetworkChannel": {"delay": 0.01, "jitter": 0.004, "loss_model": 2, "p_good_to_bad": 0.05,
                       "p_bad_to_good": 0.3, "loss_bad": 1.0, "seed": 7, "size": 3, "in[1]": 1.5,
                       "in[2]": -2.0, "in[3]": 0.25},
}


@pytest.mark.parametrize("name", NATIVE_UNITS)
def test_native_fmu_runs_in_the_c_host(host_exe, exported, tmp_path, name):
    unzipdir = extract(exported[name], tmp_path / name)
    md = model_description(unzipdir)
    step = float(md.defaultExperiment.stepSize)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    run = run_host(host_exe, unzipdir, STEPS, step, NATIVE_SETS.get(name) or host_sets(name), outputs, every=100,
                   env=BARE_ENV, extra=["--no-python", "--logging"])
    assert run.returncode == 0, run.stderr
    assert len(run.rows) == STEPS // 100
    assert math.isclose(run.last["time"], STEPS * step, rel_tol=1e-12)
    assert all(math.isfinite(x) for x in run.last.values())
    # same numbers as the same binary driven by fmpy
    ref = _fmpy_reference(exported[name], unzipdir, STEPS, step, NATIVE_SETS.get(name) or host_sets(name), outputs)
    for key, value in ref.items():
        assert run.last[key] == value, key
    assert any(run.last[k] != 0 for k in outputs), "every output is 0"


def test_network_channel_in_the_c_host_carries_the_signal(host_exe, exported, tmp_path):
    unzipdir = extract(exported["NetworkChannel"], tmp_path / "nc")
    run = run_host(host_exe, unzipdir, 2000, 0.001, NATIVE_SETS["NetworkChannel"], env=BARE_ENV,
                   extra=["--no-python"])
    assert run.returncode == 0, run.stderr
    last = run.last
    assert (last["out[1]"], last["out[2]"], last["out[3]"], last["out[4]"]) == (1.5, -2.0, 0.25, 0.0)
    assert last["packets_sent"] == 2000
    # Gilbert-Elliott: stationary loss 0.05 / 0.35 = 14 %
    assert 0.07 < last["packets_lost"] / last["packets_sent"] < 0.23
    assert last["packet_count"] + last["packets_lost"] + last["packets_in_flight"] == 2000
    assert 0.006 <= last["age"] <= 0.2


def test_python_fmu_runs_in_a_host_without_python(host_exe, exported, tmp_path):
    """PassivityObserver in the C host: libpython loaded by the FMU (python_env.txt)."""
    unzipdir = extract(exported["PassivityObserver"], tmp_path / "po")
    assert (unzipdir / "resources" / "python_env.txt").is_file()
    sets = {"force[1]": 1.0, "velocity[1]": 0.5, "force[2]": -2.0, "velocity[2]": 0.25}
    run = run_host(host_exe, unzipdir, STEPS, 0.001, sets, ["power", "energy_observed", "passive", "min_energy"],
                   every=250, env=BARE_ENV, extra=["--no-python", "--logging"])
    assert run.returncode == 0, run.stderr
    assert "no Python in the host process: loaded" in run.stderr
    # f.v = 1 * 0.5 - 2 * 0.25 = 0
    assert run.last["power"] == pytest.approx(0.0, abs=1e-15)
    assert run.last["energy_observed"] == pytest.approx(0.0, abs=1e-12)
    assert run.last["passive"] == 1.0
    sets = {"force[1]": 1.0, "velocity[1]": 0.5}
    run = run_host(host_exe, unzipdir, STEPS, 0.001, sets, ["power", "energy_observed", "passive"],
                   env=BARE_ENV, extra=["--no-python"])
    assert run.returncode == 0, run.stderr
    assert run.last["power"] == pytest.approx(0.5)
    assert run.last["energy_observed"] == pytest.approx(0.5, rel=1e-12)   # 1000 steps * 1 ms * 0.5 W


def test_python_fmu_without_a_loadable_libpython_fails_cleanly(host_exe, exported, tmp_path):
    unzipdir = extract(exported["PassivityObserver"], tmp_path / "po")
    env = dict(BARE_ENV, TELECOSIM_LIBPYTHON=str(tmp_path / "nowhere" / "libpython3.11.so.1.0"))
    run = run_host(host_exe, unzipdir, 10, 0.001, {}, [], env=env, extra=["--no-python", "--expect-no-instance"])
    assert run.returncode == 0, run.stdout + run.stderr
    assert "TELECOSIM_LIBPYTHON" in run.stderr and "cannot be loaded" in run.stderr
    assert "Segmentation" not in run.stderr


def test_python_fmu_whose_interpreter_cannot_start_fails_cleanly(host_exe, exported, tmp_path):
    """Python aborts a process it cannot start in (no standard library under PYTHONHOME): the
    FMU tries the start in a child process first, so the host gets an error, not an abort."""
    unzipdir = extract(exported["PassivityObserver"], tmp_path / "po")
    env = dict(BARE_ENV, PYTHONHOME=str(tmp_path / "no-python-here"))
    run = run_host(host_exe, unzipdir, 10, 0.001, {}, [], env=env, extra=["--no-python", "--expect-no-instance"])
    assert run.returncode == 0, run.stdout + run.stderr
    assert "cannot run this unit: Fatal Python error" in run.stderr


def test_python_fmu_with_a_library_that_is_not_python_fails_cleanly(host_exe, exported, tmp_path):
    libm = next((p for p in ("/lib/x86_64-linux-gnu/libm.so.6", "/usr/lib/x86_64-linux-gnu/libm.so.6",
                             "/lib64/libm.so.6") if __import__("os").path.exists(p)), None)
    if libm is None:
        pytest.skip("no libm.so.6 found")
    unzipdir = extract(exported["PassivityObserver"], tmp_path / "po")
    env = dict(BARE_ENV, TELECOSIM_LIBPYTHON=libm)
    run = run_host(host_exe, unzipdir, 10, 0.001, {}, [], env=env, extra=["--no-python", "--expect-no-instance"])
    assert run.returncode == 0, run.stdout + run.stderr
    assert "lacks Py_IsInitialized" in run.stderr


def test_slave_cell_runs_in_a_host_without_python(host_exe, exported, tmp_path):
    """The DART/Pinocchio unit in the C host (numpy, pinocchio, dartpy from the venv)."""
    unzipdir = extract(exported["SlaveCell"], tmp_path / "sc")
    md = model_description(unzipdir)
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    run = run_host(host_exe, unzipdir, 500, 0.002, {"qd_G_cmd[1]": 0.1}, names, env=BARE_ENV,
                   extra=["--no-python"])
    assert run.returncode == 0, run.stderr
    q0 = run_host(host_exe, unzipdir, 1, 0.002, {"qd_G_cmd[1]": 0.1}, names, env=BARE_ENV,
                  extra=["--no-python"]).last
    assert run.last["q_G[1]"] - q0["q_G[1]"] == pytest.approx(0.1 * (1.0 - 0.002), abs=2e-3)
    assert np.all(np.isfinite(list(run.last.values())))
