"""The off-axis guidance (Sect. IV: the cues appear on several axes, and steer the operator away from the limit
while she keeps commanding): with a hand that yields to the cues on the axes it does not push (the Operator's
off_axis_scale), the cues move the device there, the arm follows them away from the limit, and H peaks lower
than with the stiff hand of the experiments, for the same push (scenarios/variants/experiment1_guidance.yaml:
3 cm on λ3, or on λ4, for 15 s whatever the cue, so the commanded motion on the push axis is the same).
Counterfactual: the cues off (cue_sign 0; ForceCues has no per-axis switch): the yielding hand then drives the
arm as the stiff one does, and the claim fails (the stiff hand against itself would fail it too, by definition).
Short runs, projected-corner vision (about 3 s each)."""
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.post.analysis import column_block, summarize
from telecosim.orchestrator.post.claims import guidance_violations

GUIDANCE = Path(__file__).resolve().parents[2] / "scenarios" / "variants" / "experiment1_guidance.yaml"
STIFF = {"parameters": {"off_axis_scale": 1.0}}
NO_CUES = {"cues": {"parameters": {"cue_sign": 0}}}
PUSHES = {3: {}, 4: {"script": [{"t": 3.0, "axis": 4, "move": 0.03, "duration": 1.0}]}}   # λ3: the scenario's
OFF_AXIS = {3: 3, 4: 2}          # the 0-based column of the largest off-axis cue: f4 in the λ3 push, f3 in the λ4


def guidance_run(push_axis, operator=None, **units):
    """The guidance scenario pushing `push_axis`, with operator and unit overrides: (shared_control claims,
    time, x_M, push_stage, H, f)."""
    operator = {**PUSHES[push_axis], **(operator or {})}
    scenario = load_scenario({"extends": GUIDANCE.name, "units": {"operator": operator, **units}},
                             origin=GUIDANCE.with_name("guidance_run.yaml"))
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    claims = summarize(scenario, result.columns, result.data)["shared_control"]
    block = lambda name: column_block(result.columns, result.data, name)
    return (claims, result.data[:, 0], block("master.x_M"), block("operator.push_stage")[:, 0], block("cues.H")[:, 0],
            block("cues.f"), block("gripper.holding")[:, 0])


@pytest.fixture(scope="module", params=sorted(PUSHES), ids=lambda axis: f"lambda{axis}")
def hands(request, project_fmus):
    """(push axis, the yielding hand's run, the stiff hand's run)."""
    return request.param, guidance_run(request.param), guidance_run(request.param, STIFF)


def test_the_two_hands_run_the_same_push(hands):
    """The same push, at the same time (it ends on its timeout), with the controllers never holding."""
    axis, yielding, stiff = hands
    for claims, *_, holding in (yielding, stiff):
        assert [(ph["axis"], ph["direction"]) for ph in claims["phases"]] == [(axis, 1)]
        assert claims["phases"][0]["t_hold_s"] is None, "a timed push: no hold on the cue"
        assert not holding.any(), "the gripper stays in view: H is lowered by the motion, not by a stop"
    assert np.array_equal(yielding[3], stiff[3]), "the same push stages at the same samples"


def test_yielding_to_the_off_axis_cues_lowers_H(hands):
    axis, yielding, stiff = hands
    assert guidance_violations(yielding[0], stiff[0]) == [], (yielding[0]["phases"], stiff[0]["phases"])


def test_the_device_follows_the_off_axis_cue(hands):
    """The largest off-axis cue moves the yielding hand's device along it (x_M there has the cue's sign
    wherever the cue exceeds 0.5 N), a quarter farther at least than the stiff hand's (1.6 and 1.4 times),
    although the yielding hand's arm, which escapes the limit, draws a smaller cue."""
    axis, yielding, stiff = hands
    column = OFF_AXIS[axis]

    def along_the_cue(run):
        claims, t, x_M, stage, _, f, _ = run
        cue = np.isin(stage, (1, 2)) & (np.abs(f[:, column]) > 0.5)
        return x_M[cue, column], f[cue, column]
    (soft, soft_cue), (hard, hard_cue) = along_the_cue(yielding), along_the_cue(stiff)
    assert len(soft) > 100 and np.mean(np.sign(soft) == np.sign(soft_cue)) > 0.95
    assert np.abs(soft).max() > 1.25 * np.abs(hard).max() > 0.0, (np.abs(soft).max(), np.abs(hard).max())
    assert np.abs(soft_cue).max() < np.abs(hard_cue).max()


def test_counterfactual_without_cues_the_yielding_hand_does_not_lower_H(project_fmus):
    """With no cues there is nothing to yield to: both hands drive the arm the same way (bit for bit), so the
    lower H with the cues is the cues' doing."""
    no_cue_yielding, no_cue_stiff = guidance_run(3, **NO_CUES), guidance_run(3, STIFF, **NO_CUES)
    assert np.array_equal(no_cue_yielding[4], no_cue_stiff[4])
    bad = guidance_violations(no_cue_yielding[0], no_cue_stiff[0])
    assert len(bad) == 1 and "not < 0.8" in bad[0], bad
