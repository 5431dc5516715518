"""Beyond the paper (issue 18, part A): the cue cost's manipulability and collision terms in the loop.

Each scenario of scenarios/beyond/ runs end to end (every unit a real FMU, projected-corner vision), its
claims are functions of the run summary that return their violations, asserted empty on the scenario and
non-empty on its counterfactual, the same run with the term's weight 0:

- singular push (``singular_push.yaml``, a lambda_4 push toward the stretched elbow, q_th = 20 deg): the push
  ends on the cue, which opposes the command; the manipulability term is what raised it; H stays bounded;
  the smallest singular value of J_G stays above SIGMA_BOUND. Counterfactual ``w_manipulability: 0``:
  sigma_min falls below the bound before joint 5's cue stops the push.
- table push (``table_push.yaml``, an approach, then lambda_3+ down): the same push claims with the collision
  term; the gripper arm stays TABLE_BOUND above the table. Counterfactual ``w_collision: 0``: the fingers go
  into the table (negative distance) before any cue.

The four runs take 3-4 min together: marked slow (``pytest --full``). The default suite checks the
ForceCues unit itself through its C interface (H split by term, the cue of a term, bad parameters).
"""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmu_driver import FmuDriver

from telecosim.models.cell import CellConfig, initial_state
from telecosim.orchestrator.post.analysis import summarize
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SIGMA_BOUND = 0.08          # 2/3 of sigma_th = 0.12
TABLE_BOUND = 0.05          # m, half of d_safe = 0.10
H_BOUND = 0.1               # J
OPPOSES_FRACTION = 0.95


def run(name, cues=None):
    """Run scenarios/beyond/<name> (with ForceCues parameters `cues` changed); returns its summary."""
    doc = {"extends": f"beyond/{name}", "name": f"{Path(name).stem}_test"}
    if cues:
        doc["units"] = {"cues": {"parameters": dict(cues)}}
    scenario = load_scenario(doc, origin=SCENARIOS / "counterfactual.yaml")
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    return summarize(scenario, result.columns, result.data)


# ----------------------------------------------------------------------------------------- the claims

def push_violations(summary, term) -> list[str]:
    """One push from H = 0 that ends on the cue, the cue opposing the command, raised by `term`, H bounded."""
    phases, terms = summary["shared_control"]["phases"], summary["cue_terms"]
    bad = []
    if len(phases) != 1:
        return [f"{len(phases)} pushes, expected 1"]
    push = phases[0]
    if push["H_start"] != 0.0:
        bad.append(f"the push starts at H = {push['H_start']}")
    if push["t_hold_s"] is None:
        bad.append("the push never felt the cue (no hold)")
    if not push.get("cue_opposes_command_fraction", 0.0) >= OPPOSES_FRACTION:
        bad.append(f"the cue opposes the command in {push.get('cue_opposes_command_fraction', 0.0):.0%} of samples")
    if not terms["H_term_max"][term] > 0.0:
        bad.append(f"the {term} term never raised H")
    if not push["H_max"] <= H_BOUND:
        bad.append(f"H reached {push['H_max']:.3g} J (bound {H_BOUND} J)")
    return bad


def singular_violations(summary) -> list[str]:
    sigma = summary["cue_terms"]["sigma_min"]
    bad = push_violations(summary, "manipulability")
    if not sigma >= SIGMA_BOUND:
        bad.append(f"sigma_min(J_G) fell to {sigma:.3g} (bound {SIGMA_BOUND})")
    return bad


def table_violations(summary) -> list[str]:
    gap = summary["cue_terms"]["distance_min_table_m"]
    bad = push_violations(summary, "collision")
    if not gap >= TABLE_BOUND:
        bad.append(f"the gripper arm came {gap:.3g} m from the table (bound {TABLE_BOUND} m)")
    return bad


@pytest.mark.slow
def test_singular_push_is_resisted_by_the_manipulability_cue(project_fmus):
    summary = run("singular_push.yaml")
    assert singular_violations(summary) == []
    assert summary["cue_terms"]["H_term_max"]["collision"] == 0.0      # weight 0: off


@pytest.mark.slow
def test_without_the_manipulability_term_the_push_reaches_the_singularity(project_fmus):
    bad = singular_violations(run("singular_push.yaml", {"w_manipulability": 0.0}))
    assert any("sigma_min" in b for b in bad), bad


@pytest.mark.slow
def test_table_push_is_resisted_by_the_collision_cue(project_fmus):
    summary = run("table_push.yaml")
    assert table_violations(summary) == []
    assert summary["cue_terms"]["H_term_max"]["joint_limits"] == 0.0   # the collision cue came first


@pytest.mark.slow
def test_without_the_collision_term_the_fingers_go_into_the_table(project_fmus):
    summary = run("table_push.yaml", {"w_collision": 0.0})
    bad = table_violations(summary)
    assert any("from the table" in b for b in bad), bad
    assert summary["cue_terms"]["distance_min_table_m"] < 0.0


# ---------------------------------------------------------------------------- the unit (default suite)

START = initial_state(CellConfig())
Q_NEAR_TABLE = np.deg2rad([0.0, -75.0, 200.0, 0.0, 20.0, 0.0])     # the fingers 8.3 mm above the table
Q_NEAR_ELBOW = np.deg2rad([0.0, -55.0, 115.0, 5.0, 95.0, 3.0])    # sigma_min 0.033


def cues_unit(project_fmus, tmp_path, **parameters) -> FmuDriver:
    unit = FmuDriver(project_fmus["ForceCues"], tmp_path / "cues", instance_name="cues")
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(parameters)
    unit.set({"q_G": START.q_G, "q_C": START.q_C, "d": 0.4, "s": [0.0, 0.0, 1.0]})
    unit.fmu.exitInitializationMode()
    return unit


def step_at(unit, q, t=0.0):
    unit.set({"q_G": q})
    unit.fmu.doStep(t, 0.002)
    return unit.get("H")[0], unit.get("H_terms"), unit.get("f"), unit.get("grad_H")


def test_the_unit_splits_H_by_term(project_fmus, tmp_path):
    unit = cues_unit(project_fmus, tmp_path, w_manipulability=2.0, w_collision=1.0, d_safe=0.05,
                     k_collision=100.0, sigma_th=0.12, k_sigma=300.0, q_th=0.3491)
    try:
        H, terms, f, _ = step_at(unit, START.q_G)
        assert H == 0.0 and not terms.any() and not f.any()
        H, terms, f, _ = step_at(unit, Q_NEAR_TABLE, 0.002)
        assert terms[2] == pytest.approx(100.0 * (0.05 - 0.0083) ** 2, rel=0.05) and terms[0] == terms[1] == 0.0
        assert H == pytest.approx(terms.sum()) and np.abs(f).max() > 0.0
        H, terms, f, _ = step_at(unit, Q_NEAR_ELBOW, 0.004)
        assert terms[1] == pytest.approx(2.0 * 300.0 * (0.12 - 0.0330) ** 2, rel=0.05)
        assert H == pytest.approx(terms.sum())
    finally:
        unit.close()


def test_defaults_are_the_papers_joint_limit_cost_alone(project_fmus, tmp_path):
    unit = cues_unit(project_fmus, tmp_path, q_th=0.5236)
    try:
        for i, q in enumerate((Q_NEAR_TABLE, Q_NEAR_ELBOW, np.deg2rad([0.0, -100.0, 240.0, 0.0, 100.0, 0.0]))):
            H, terms, _, _ = step_at(unit, q, 0.002 * i)
            assert terms[1] == terms[2] == 0.0 and H == terms[0]
        assert H > 0.0
    finally:
        unit.close()


BAD_PARAMETER_SCRIPT = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path, tmp, name, value = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tmp), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="cues")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setReal([vr[name]], [value])
try:
    fmu.exitInitializationMode()
except Exception as e:
    print("REJECTED", e)
fmu.freeInstance()
"""


@pytest.mark.parametrize("name, value, message", [("d_safe", -0.1, "d_safe must be > 0 m"),
                                                  ("w_collision", -1.0, "must be >= 0 (0: the term is off)")])
def test_bad_term_parameters_are_rejected_naming_them(project_fmus, tmp_path, name, value, message):
    # in a process of its own, like tests/fmus/python/test_robot_units.py (pythonfmu and failed instances)
    run = subprocess.run([sys.executable, "-c", BAD_PARAMETER_SCRIPT, str(project_fmus["ForceCues"]),
                          str(tmp_path / "x"), name, str(value)], capture_output=True, text=True, timeout=120, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    assert "REJECTED" in run.stdout
    assert f"parameter '{name}'" in run.stdout + run.stderr and message in run.stdout + run.stderr
