"""The ``cue_terms`` analysis (issue 18): what each term of the cue cost did, and how close the gripper arm came
to what the terms guard against, recomputed from the recorded joints with the models the terms use.

Scenario form::

    summary:
      cue_terms: {q_G: cell.q_G, q_C: cell.q_C, H_terms: cues.H_terms}

Numbers: per term (``telecosim.models.cost_terms.TERMS`` order) the largest w_i H_i and the time it was nonzero; over the
run the smallest singular value of J_G (``telecosim.models.manipulability``) and the smallest distance of the gripper arm
to the table, the object and the camera arm (``telecosim.models.collision``, every pair, no pruning), with their times.
"""
from __future__ import annotations

import numpy as np

from telecosim.orchestrator.core.recorder import column_block

OBSTACLES = ("table", "object", "camera_arm")


def cue_terms(columns, data, spec) -> dict:
    # lazy: Pinocchio and the collision model load only for a scenario whose summary asks for cue_terms
    from telecosim.models.collision import CellGeometry, minimum_distance
    from telecosim.models.cost_terms import TERMS, CellKinematics
    from telecosim.models.manipulability import smallest_singular_value

    t = data[:, columns.index("time")]
    q_G, q_C = column_block(columns, data, spec["q_G"]), column_block(columns, data, spec["q_C"])
    H_terms = column_block(columns, data, spec["H_terms"])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    kinematics = CellKinematics()
    geometry = CellGeometry(kinematics)
    sigma = np.empty(len(t))
    distances = np.empty((len(t), len(OBSTACLES)))
    for i in range(len(t)):
        cfg = kinematics.configuration(q_G[i], q_C[i])
        sigma[i] = smallest_singular_value(cfg.gripper_jacobian())[0]
        distances[i] = [minimum_distance(cfg, geometry, other) for other in OBSTACLES]
    names = list(TERMS)[:H_terms.shape[1]]
    out = {"terms": names,
           "H_term_max": {n: float(H_terms[:, k].max()) for k, n in enumerate(names)},
           "H_term_active_s": {n: float(np.count_nonzero(H_terms[:, k] > 0.0) * dt) for k, n in enumerate(names)},
           "sigma_min": float(sigma.min()), "sigma_min_time_s": float(t[int(np.argmin(sigma))])}
    for k, other in enumerate(OBSTACLES):
        out[f"distance_min_{other}_m"] = float(distances[:, k].min())
        out[f"distance_min_{other}_time_s"] = float(t[int(np.argmin(distances[:, k]))])
    return out
