"""The exported haptic loop runs in libcosim (issue 14): the same SSP, the same numbers as telecosim
in the same (Jacobi) exchange order; Gauss–Seidel, telecosim's default, differs as it should.

libcosim runs in an interpreter without this project (libcosimpy from the package registry, with the
third-party packages only), so only libcosim loads the FMUs.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.fmi.export import export
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.fmi.ssp_read import scenario_yaml_from_ssp

pytest.importorskip("libcosimpy")
HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parents[1] / "scenarios"
SIGNALS = ["master.x_M", "master.v_M", "pspm.y_bar", "operator.tau_h", "master.work_human"]
DURATION, STEP = 5.0, 0.001


@pytest.fixture(scope="module")
def haptic_ssp(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("haptic_export")
    return export([], out, SCENARIOS / "haptic_loop.yaml", network_fmus=True, log=None).ssp.path


@pytest.fixture(scope="module")
def in_libcosim(haptic_ssp, third_party_only, tmp_path_factory) -> dict:
    labels = [f"{s}[{k}]" for s in SIGNALS if s != "master.work_human" for k in range(1, 5)] + ["master.work_human"]
    run = subprocess.run([str(third_party_only), str(HERE / "libcosim_driver.py"), str(haptic_ssp), str(DURATION),
                          str(STEP), *labels], cwd=tmp_path_factory.mktemp("libcosim"), capture_output=True,
                         text=True, timeout=600, encoding="utf-8")
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["completed"]
    return result["series"]


def telecosim_run(ssp: Path, work: Path, exchange: str):
    """The SSP's system as telecosim reads it back, in the given exchange order."""
    doc = yaml.safe_load(scenario_yaml_from_ssp(ssp, work, duration=DURATION).read_text(encoding="utf-8"))
    doc.update(exchange=exchange, record={"every": STEP, "signals": SIGNALS})
    result = run_in_memory(load_scenario(doc, build=False, origin=work / "scenario.yaml"))
    assert result.summary["completed"], result.summary["error"]
    return result


def largest_difference(series: dict, run) -> tuple[float, str, int]:
    worst, where, compared = 0.0, "", 0
    times = run.data[:, 0]
    for label, s in series.items():
        t, values = np.array(s["t"]), np.array(s["values"])
        rows = np.searchsorted(times, t - 1e-12)
        same = (rows < len(times)) & (np.abs(times[np.minimum(rows, len(times) - 1)] - t) < 1e-9)
        ours = run.data[rows[same], run.columns.index(label)]
        d = float(np.max(np.abs(ours - values[same])))
        compared += int(same.sum())
        if d >= worst:
            worst, where = d, label
    return worst, where, compared


def test_the_haptic_loop_in_libcosim_matches_telecosim_in_jacobi_order(haptic_ssp, in_libcosim, tmp_path):
    worst, where, compared = largest_difference(in_libcosim, telecosim_run(haptic_ssp, tmp_path / "j", "jacobi"))
    assert compared >= len(in_libcosim) * (DURATION / STEP - 1)
    assert worst <= 1e-9, (where, worst)


def test_gauss_seidel_is_a_different_exchange(haptic_ssp, in_libcosim, tmp_path):
    worst, where, _ = largest_difference(in_libcosim, telecosim_run(haptic_ssp, tmp_path / "gs", "gauss-seidel"))
    assert worst > 1e-6, "the exchange order matters: the comparison above is not vacuous"


E1_SIGNALS = ["cell.q_G[1]", "cell.q_C[1]", "gripper.s[1]", "camera.p[1]", "vision.cam_p_O[1]", "cues.H",
              "master.x_M[1]"]
E1_DURATION = 0.2


def test_experiment1_runs_whole_in_libcosim_as_in_telecosim(third_party_only, tmp_path):
    """The whole system (native and Python-backed units, the network as NetworkChannel FMUs) starts and runs in
    libcosim, which propagates outputs during initialization, and gives telecosim's numbers when telecosim
    steps it the same way (every component at libcosim's one step, Jacobi order)."""
    ssp = export([], tmp_path / "e1", SCENARIOS / "experiment1.yaml", network_fmus=True, log=None).ssp.path
    run = subprocess.run([str(third_party_only), str(HERE / "libcosim_driver.py"), str(ssp), str(E1_DURATION),
                          str(STEP), *E1_SIGNALS], cwd=tmp_path, capture_output=True, text=True, timeout=600, encoding="utf-8")
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["completed"]
    doc = yaml.safe_load(scenario_yaml_from_ssp(ssp, tmp_path / "w", duration=E1_DURATION, step=STEP).read_text(encoding="utf-8"))
    doc.update(exchange="jacobi", record={"every": STEP, "signals": sorted({s.split("[")[0] for s in E1_SIGNALS})})
    ours = run_in_memory(load_scenario(doc, build=False, origin=tmp_path / "w" / "scenario.yaml"))
    assert ours.summary["completed"], ours.summary["error"]
    worst, where, compared = largest_difference(result["series"], ours)
    assert compared >= len(E1_SIGNALS) * (E1_DURATION / STEP - 1)
    assert worst <= 1e-9, (where, worst)
    moving = np.ptp(result["series"]["cell.q_G[1]"]["values"])
    assert moving > 1e-3, "the arm moved (the comparison is not of constants)"
