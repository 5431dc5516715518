"""Beyond the paper (issue 18, part B): the visual-quality cue and the camera objective of footnote 4 in the loop.

Each run is the whole system (every unit a real FMU, projected-corner vision); its claims are functions of the
recording that return their violations, asserted empty on the scenario and non-empty on its counterfactual:

- visual orbit, short (``scenarios/beyond/visual_orbit_short.yaml``, a lambda_3- push over the object): the
  visual-quality term raises H, its cue on the pushed axis opposes the command, the push ends on the cue and
  two gripper markers stay seen throughout. Counterfactual ``w_visual_quality: 0``: one marker only for most of
  the push (the -X marker edge-on).
- visual orbit (``visual_orbit.yaml``): the gripper is never lost with the cue; without it (weight 0) it is lost
  (valid_G false, both controllers hold) once the arm nears the stretched elbow.
- the camera objective (``CameraController.null_objective`` 1) on the counterfactual orbit: the gripper stays
  seen and the visual-quality index (of the true poses) stays far lower than with joint centring (0), while the
  image error stays as with joint centring.

Each run takes 1-4 min on a loaded 2-core machine: marked slow (``pytest --full``). The default suite has the
model's own tests (tests/models/test_models_visual_quality.py) and, here, the ForceCues unit's visual term
through its C interface (its H_terms entry is the model's H, its cue nonzero, weight 0 turns it off).
"""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fmu_driver import FmuDriver

from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import CellKinematics
from telecosim.models.visual_quality import VisualQualityTerm
from telecosim.orchestrator.post.analysis import summarize
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
OPPOSES_FRACTION = 0.95
VISUAL_TERM = 3                 # index of visual_quality in ForceCues.H_terms (telecosim.models.cost_terms.TERMS order)
LOST_S = 1.0                    # the gripper counts as lost when valid_G is false this long


class Run:
    """A finished run: columns by name (``run[name]``, a (n,) or (n, k) array), its summary, its period."""

    def __init__(self, name, units=None):
        doc = {"extends": f"beyond/{name}", "name": f"{Path(name).stem}_test"}
        if units:
            doc["units"] = {unit: {"parameters": dict(p)} for unit, p in units.items()}
        scenario = load_scenario(doc, origin=SCENARIOS / "counterfactual.yaml")
        result = run_in_memory(scenario)
        assert result.summary["completed"], result.summary["error"]
        self.columns, self.data = list(result.columns), np.asarray(result.data)
        self.summary = summarize(scenario, result.columns, result.data)
        self.dt = float(self.data[1, 0] - self.data[0, 0])

    def __getitem__(self, name):
        if name in self.columns:
            return self.data[:, self.columns.index(name)]
        cols = [i for i, c in enumerate(self.columns) if c.startswith(name + "[")]
        if not cols:
            raise KeyError(name)
        return self.data[:, cols]

    def lost_time(self) -> float:
        return float((self["vision.valid_G"] < 0.5).sum() * self.dt)

    def visual_index(self) -> np.ndarray:
        """The visual-quality index of the true poses (models/visual_quality.py defaults), every 0.1 s."""
        kin, term = CellKinematics(), VisualQualityTerm()
        q_G, q_C = self["cell.q_G"], self["cell.q_C"]
        step = max(1, int(round(0.1 / self.dt)))
        return np.array([term.evaluate(kin.configuration(q_G[i], q_C[i]))[0].H for i in range(0, len(q_G), step)])


# ----------------------------------------------------------------------------------------- the claims

def push_violations(run) -> list[str]:
    """One push from H = 0 that ends on the cue, the visual term having raised H, the cue opposing the command
    during the push (the shared_control analysis' per-push fraction)."""
    phases = run.summary["shared_control"]["phases"]
    if len(phases) != 1:
        return [f"{len(phases)} pushes, expected 1"]
    push, bad = phases[0], []
    if push["H_start"] != 0.0:
        bad.append(f"the push starts at H = {push['H_start']}")
    if push["t_hold_s"] is None:
        bad.append("the push never felt the cue (no hold)")
    if not run["cues.H_terms"][:, VISUAL_TERM].max() > 0.0:
        bad.append("the visual-quality term never raised H")
    opposes = push.get("cue_opposes_command_fraction", 0.0)
    if not opposes >= OPPOSES_FRACTION:
        bad.append(f"the cue opposes the command in {opposes:.0%} of the push's samples with a cue")
    return bad


def two_markers_violations(run) -> list[str]:
    """The push claims, and two gripper markers seen at every sample, the gripper never lost."""
    bad = push_violations(run)
    two = float(np.mean(run["vision.markers_G"] >= 2))
    if two < 1.0:
        bad.append(f"two gripper markers seen in only {two:.0%} of the samples")
    if run.lost_time() > 0.0:
        bad.append(f"the gripper was lost for {run.lost_time():.2f} s")
    return bad


def never_lost_violations(run) -> list[str]:
    lost = run.lost_time()
    return [f"the gripper was lost for {lost:.2f} s"] if lost >= LOST_S else []


# ----------------------------------------------------------------------------------------- the runs

@pytest.mark.slow
def test_the_visual_cue_keeps_two_markers_seen_and_without_it_one_is_lost(project_fmus):
    good = Run("visual_orbit_short.yaml")
    assert two_markers_violations(good) == []
    wrong = Run("visual_orbit_short.yaml", {"cues": {"w_visual_quality": 0.0}})
    bad = two_markers_violations(wrong)
    assert any("two gripper markers" in b for b in bad), bad
    assert np.mean(wrong["vision.markers_G"] >= 2) < 0.5


@pytest.fixture(scope="module")
def orbit_without_cue(project_fmus):
    return Run("visual_orbit.yaml", {"cues": {"w_visual_quality": 0.0}})


@pytest.mark.slow
def test_with_the_visual_cue_the_gripper_is_never_lost_and_without_it_it_is(project_fmus, orbit_without_cue):
    good = Run("visual_orbit.yaml")
    assert push_violations(good) == [] and never_lost_violations(good) == []
    assert never_lost_violations(orbit_without_cue) != []


@pytest.mark.slow
def test_the_camera_objective_keeps_the_gripper_seen_where_joint_centring_loses_it(orbit_without_cue):
    """Footnote 4's objective on the counterfactual orbit (no visual cue): never lost, the index lower by far
    over the run, and the image error no larger than with joint centring (the primary task as before)."""
    centring = orbit_without_cue
    quality = Run("visual_orbit.yaml", {"cues": {"w_visual_quality": 0.0}, "camera": {"null_objective": 1}})
    assert never_lost_violations(centring) != []
    assert never_lost_violations(quality) == []
    H_c, H_q = centring.visual_index(), quality.visual_index()
    assert H_q.mean() < 0.1 * H_c.mean(), (H_q.mean(), H_c.mean())
    settled = centring["time"] > 5.0
    assert quality["camera.image_error"][settled].max() <= 1.1 * centring["camera.image_error"][settled].max()


# ---------------------------------------------------------------------------- the unit (default suite)

START = initial_state(dataclasses.replace(CellConfig(), gripper_start_tilt=15.0))   # the experiments' start
Q_MARKERS_AWAY = START.q_G + np.deg2rad([-5.0, 20.0, -30.0, 10.0, 20.0, -15.0])   # the index active (H > 0)


def cues_at(project_fmus, tmp_path, q_G, **parameters):
    unit = FmuDriver(project_fmus["ForceCues"], tmp_path / "cues", instance_name="cues")
    try:
        unit.fmu.setupExperiment(startTime=0.0)
        unit.fmu.enterInitializationMode()
        unit.set(parameters)
        unit.set({"q_G": q_G, "q_C": START.q_C, "d": 0.4, "s": [0.0, 0.0, 1.0]})
        unit.fmu.exitInitializationMode()
        unit.fmu.doStep(0.0, 0.002)
        return unit.get("H")[0], unit.get("H_terms"), unit.get("f")
    finally:
        unit.close()


def test_the_cue_unit_adds_the_visual_term_as_the_model_computes_it(project_fmus, tmp_path):
    kin = CellKinematics()
    expected = VisualQualityTerm().value_and_gradient(kin.configuration(Q_MARKERS_AWAY, START.q_C))[0]
    assert expected > 0.0
    H, terms, f = cues_at(project_fmus, tmp_path / "on", Q_MARKERS_AWAY, w_visual_quality=2.0, w_joint_limits=0.0)
    assert terms[VISUAL_TERM] == pytest.approx(2.0 * expected, rel=1e-12) and H == terms[VISUAL_TERM]
    assert np.abs(f).max() > 0.0
    H, terms, f = cues_at(project_fmus, tmp_path / "off", Q_MARKERS_AWAY, w_joint_limits=0.0)
    assert terms[VISUAL_TERM] == 0.0 and H == 0.0 and not np.abs(f).any()


def camera_twist_at(project_fmus, tmp_path, q_G, **parameters):
    """One step of the CameraController FMU at the true poses of (q_G, START.q_C); returns its commanded
    camera twist [v_C; w_C], its image point p, the depths and its quality_H."""
    T_cam_G, T_cam_O = VisualQualityTerm().poses(CellKinematics().configuration(q_G, START.q_C))
    from telecosim.models.poses import quat_from_matrix
    unit = FmuDriver(project_fmus["CameraController"], tmp_path / "camera", instance_name="camera")
    try:
        unit.fmu.setupExperiment(startTime=0.0)
        unit.fmu.enterInitializationMode()
        unit.set({"k_rest": 0.0, "p_d": [-0.1152, 0.1088, 0.1161, -0.1086], **parameters})
        unit.set({"cam_p_G": T_cam_G[:3, 3], "cam_q_G": quat_from_matrix(T_cam_G[:3, :3]),
                  "cam_p_O": T_cam_O[:3, 3], "cam_q_O": quat_from_matrix(T_cam_O[:3, :3]), "q_C": START.q_C})
        unit.fmu.exitInitializationMode()
        unit.fmu.doStep(0.0, 0.002)
        twist = np.concatenate([unit.get("v_C"), unit.get("w_C")])
        return twist, unit.get("p"), (T_cam_O[2, 3], T_cam_G[2, 3]), unit.get("quality_H")[0]
    finally:
        unit.close()


def test_the_camera_objective_adds_a_motion_that_leaves_the_image_features_still(project_fmus, tmp_path):
    """null_objective 1 against 0 (k_rest 0: the paper's law alone) at a view where the index is active: the
    commands differ, and by a twist that the image task's interaction matrix maps to zero."""
    from telecosim.models.shared_control import camera_interaction_matrix
    quality, p, (Z_O, Z_G), H = camera_twist_at(project_fmus, tmp_path / "on", Q_MARKERS_AWAY, null_objective=1)
    plain, _, _, H0 = camera_twist_at(project_fmus, tmp_path / "off", Q_MARKERS_AWAY, null_objective=0)
    assert H > 0.0 and H0 == 0.0          # quality_H is computed with the objective only
    added = quality - plain
    L = camera_interaction_matrix(p, Z_O, Z_G)
    assert np.linalg.norm(added) > 1e-4
    assert np.abs(L @ added).max() < 1e-9 * max(1.0, np.linalg.norm(added))
