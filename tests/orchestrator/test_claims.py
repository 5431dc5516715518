"""orchestrator/post/claims.py on synthetic summaries: the guidance claim, the push count, the sensitivity map."""
import math

from telecosim.orchestrator.post.claims import (CLAIM_NAMES, every_push_violations, guidance_violations,
                                                sensitivity_map)


def push(k=1, axis=3, direction=1, H_max=0.05, hold=10.0):
    return {"push": k, "axis": axis, "direction": direction, "H_start": 0.0, "H_max": H_max, "t_hold_s": hold,
            "cue_opposes_command_fraction": 1.0}


def test_guidance_holds_below_the_ratio_and_fails_at_or_above_it():
    stiff = {"phases": [push(H_max=0.10), push(2, axis=4, H_max=0.02)]}
    assert guidance_violations({"phases": [push(H_max=0.079), push(2, axis=4, H_max=0.01)]}, stiff) == []
    bad = guidance_violations({"phases": [push(H_max=0.081), push(2, axis=4, H_max=0.01)]}, stiff)
    assert len(bad) == 1 and "push 1" in bad[0] and "ratio 0.81" in bad[0]


def test_guidance_needs_the_same_pushes_and_some_H_to_lower():
    stiff = {"phases": [push(H_max=0.1)]}
    assert "not the same pushes" in guidance_violations({"phases": []}, stiff)[0]
    assert "not the same push" in guidance_violations({"phases": [push(axis=4, H_max=0.01)]}, stiff)[0]
    assert "ratio nan" in guidance_violations({"phases": [push(H_max=0.0)]}, {"phases": [push(H_max=0.0)]})[0]


def test_every_push_counts_the_pushes_that_ran():
    assert every_push_violations({"phases": [push(), push(2)]}, 2) == []
    assert every_push_violations({"phases": [push()]}, 2) == ["1 pushes, expected 2"]
    assert any("never felt the cue" in b for b in every_push_violations({"phases": [push(hold=None)]}, 1))


def summary(image_error=0.001, attenuated=0.1, passive=True):
    return {"shared_control": {"phases": [push(k) for k in range(1, 5)], "image_error_max": image_error},
            "pspm": {"attenuated_fraction": attenuated, "min_scale": 0.5 if attenuated else 1.0,
                     "cue_delivered_fraction": 0.98},
            "passivity": {"holds": passive, "min_margin_J": 0.1 if passive else -0.2, "min_margin_time_s": 3.0}}


def row(summary_, q_th=0.5236, E=0.5, K=300.0, completed=True):
    return {"units.cues.parameters.q_th": q_th, "units.pspm.parameters.E_init": E,
            "units.operator.parameters.K_h": [K] * 4, "completed": completed, "summary": summary_}


def test_the_sensitivity_map_converts_the_axes_and_marks_each_claim():
    points = sensitivity_map([row(summary()), row(summary(image_error=0.02, attenuated=0.0), q_th=math.radians(40)),
                              row({}, E=2.0, K=150.0, completed=False)])
    assert [(p["q_th_deg"], p["E_init_J"], p["K_h_N_per_m"]) for p in points] == [(30.0, 0.5, 300.0),
                                                                                  (40.0, 0.5, 300.0),
                                                                                  (30.0, 2.0, 150.0)]
    assert [[p[name] for name in CLAIM_NAMES] for p in points] == [[1, 1, 1, 1], [1, 0, 0, 1], [0, 0, 0, 0]]
