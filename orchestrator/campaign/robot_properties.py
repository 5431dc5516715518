"""Property 6's criteria on one robot-cell run, from ground truth: the primary task regulated, both
bodies in view, joint limits respected, the controllers never blind, nothing non-finite."""
from __future__ import annotations

import numpy as np

from telecosim.orchestrator.post.analysis import quat_matrices
from telecosim.orchestrator.campaign.common import ROBOT_BOUNDS, SETTLE_S
from telecosim.orchestrator.campaign.case_runs import Run
from telecosim.orchestrator.post.stability_checks import parameter_vector


def robot_row(run: Run) -> dict:
    """Property 6 on one robot run: task regulated (true angle s, s_d), both bodies seen, joint
    limits respected, controllers never blind, nothing non-finite, passivity at the operator port."""
    sc = run.scenario
    row = {"completed": bool(run.summary["completed"]), "error": run.summary.get("error") or ""}
    if not run.summary["completed"] or len(run.data) < 2:
        row.update(robot_ok=False, finite=False)
        return row
    t = run.data[:, 0]
    after = t >= SETTLE_S
    R = quat_matrices(run.get("cell.q_WG"))
    gP = np.einsum("nji,nj->ni", R, run.get("cell.p_WO") - run.get("cell.p_WG"))
    s = gP / np.linalg.norm(gP, axis=1, keepdims=True)
    s_d = np.array(parameter_vector(sc.units["gripper"], "s_d", 3))
    angle = np.degrees(np.arccos(np.clip(s @ s_d, -1.0, 1.0)))[after]
    cam_G, cam_O = run.get("vision.true_cam_p_G"), run.get("vision.true_cam_p_O")
    p = np.column_stack([cam_O[:, :2] / cam_O[:, 2:3], cam_G[:, :2] / cam_G[:, 2:3]])
    p_d = np.array(parameter_vector(sc.units["camera"], "p_d", 4))
    image = np.linalg.norm(p - p_d, axis=1)[after]
    q = run.get("cell.q_G")
    cell = sc.units["cell"]
    q_min, q_max = np.array(parameter_vector(cell, "q_min_G", 6)), np.array(parameter_vector(cell, "q_max_G", 6))
    over = float(np.max(np.maximum(q - q_max, q_min - q)))
    valid = min(float(run.get1("vision.valid_G").min()), float(run.get1("vision.valid_O").min()))
    blind = max(float(np.max(run.get1(f"{u}.holding"))) for u in ("gripper", "camera"))
    row.update(
        finite=bool(np.all(np.isfinite(run.data))),
        task_angle_max_deg=float(angle.max()), task_angle_p95_deg=float(np.percentile(angle, 95)),
        image_error_max=float(image.max()),
        both_in_view=bool(valid >= 1.0), seen_fraction=float(min(run.get1("vision.valid_G").mean(),
                                                               run.get1("vision.valid_O").mean())),
        joint_limit_excess_rad=over, limits_respected=bool(over <= 1e-9),
        time_at_limit_fraction=float(run.get1("cell.limit_G").mean()),
        never_blind=bool(blind == 0.0), H_max=float(run.get1("cues.H").max()),
        cue_max_N=float(np.max(np.abs(run.get("cues.f")))))
    row["task_regulated"] = bool(row["task_angle_max_deg"] < ROBOT_BOUNDS["task_angle_max_deg"]
                                 and row["task_angle_p95_deg"] < ROBOT_BOUNDS["task_angle_p95_deg"])
    row["robot_ok"] = bool(row["finite"] and row["task_regulated"] and row["both_in_view"]
                           and row["limits_respected"] and row["never_blind"])
    return row
