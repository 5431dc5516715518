"""The cue_terms analysis (orchestrator/post/cue_terms_analysis.py) on a recording made by hand: its numbers are
those of the models at the recorded joints."""
import numpy as np
import pytest

from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.collision import CellGeometry, minimum_distance
from telecosim.models.cost_terms import TERMS, CellKinematics
from telecosim.models.manipulability import smallest_singular_value
from telecosim.orchestrator.post.analysis import ANALYSES, SIGNATURES

START = initial_state(CellConfig())
PATH = [START.q_G, np.deg2rad([0.0, -75.0, 200.0, 0.0, 20.0, 0.0]), np.deg2rad([0.0, -55.0, 115.0, 5.0, 95.0, 3.0])]


def recording(H_terms):
    columns = (["time"] + [f"cell.q_G[{i}]" for i in range(1, 7)] + [f"cell.q_C[{i}]" for i in range(1, 7)]
               + [f"cues.H_terms[{i}]" for i in range(1, len(TERMS) + 1)])
    rows = [[0.01 * k, *q, *START.q_C, *h] for k, (q, h) in enumerate(zip(PATH, H_terms))]
    return columns, np.array(rows)


def test_numbers_are_the_models_at_the_recorded_joints():
    H_terms = np.zeros((3, len(TERMS)))
    H_terms[1, 2], H_terms[2, 1] = 0.5, 0.25
    columns, data = recording(H_terms)
    out = ANALYSES["cue_terms"](columns, data, {"q_G": "cell.q_G", "q_C": "cell.q_C", "H_terms": "cues.H_terms"})
    kin = CellKinematics()
    geometry = CellGeometry(kin)
    sigmas = [smallest_singular_value(kin.configuration(q, START.q_C).gripper_jacobian())[0] for q in PATH]
    tables = [minimum_distance(kin.configuration(q, START.q_C), geometry, "table") for q in PATH]
    assert out["sigma_min"] == pytest.approx(min(sigmas)) and out["sigma_min_time_s"] == pytest.approx(0.02)
    assert out["distance_min_table_m"] == pytest.approx(min(tables)) and out["distance_min_table_time_s"] == pytest.approx(0.01)
    assert out["H_term_max"] == {"joint_limits": 0.0, "manipulability": 0.25, "collision": 0.5,
                                 **{n: 0.0 for n in list(TERMS)[3:]}}
    assert out["H_term_active_s"]["collision"] == pytest.approx(0.01)
    assert SIGNATURES["cue_terms"] == {"q_G", "q_C", "H_terms"}
