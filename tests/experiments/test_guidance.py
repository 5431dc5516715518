"""The off-axis guidance (Sect. IV: the cues appear on several axes, and steer the operator away from the limit
while she keeps commanding): with a hand that yields to the cues on the axes it does not push (the Operator's
off_axis_scale), the cues move the device there, the arm follows them away from the limit, and H peaks lower
than with the stiff hand of the experiments, for the same push (scenarios/variants/experiment1_guidance.yaml:
λ3 then λ4, 3 cm each for 15 s whatever the cue, so the commanded motion on the push axis is the same).
Counterfactual: the cues off (cue_sign 0; ForceCues has no per-axis switch): the yielding hand then drives the
arm as the stiff one does, and the claim fails (the stiff hand against itself would fail it too, by definition). Short runs, projected-corner vision (about 5 s each)."""
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.post.analysis import column_block, summarize
from telecosim.orchestrator.post.claims import guidance_violations

GUIDANCE = Path(__file__).resolve().parents[2] / "scenarios" / "variants" / "experiment1_guidance.yaml"
STIFF = {"operator": {"parameters": {"off_axis_scale": 1.0}}}
NO_CUES = {"cues": {"parameters": {"cue_sign": 0}}}


def guidance_run(**units):
    """The guidance scenario with unit overrides: (shared_control claims, time, x_M, push_stage, H, f)."""
    scenario = load_scenario({"extends": GUIDANCE.name, "units": units}, origin=GUIDANCE.with_name("guidance_run.yaml"))
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    claims = summarize(scenario, result.columns, result.data)["shared_control"]
    block = lambda name: column_block(result.columns, result.data, name)
    return (claims, result.data[:, 0], block("master.x_M"), block("operator.push_stage")[:, 0], block("cues.H")[:, 0],
            block("cues.f"))


@pytest.fixture(scope="module")
def yielding(project_fmus):
    return guidance_run()


@pytest.fixture(scope="module")
def stiff(project_fmus):
    return guidance_run(**STIFF)


def test_the_two_hands_run_the_same_pushes(yielding, stiff):
    """Same pushes, same times (each ends on its timeout), same commanded motion on the push axis."""
    for claims, *_ in (yielding, stiff):
        assert [(ph["axis"], ph["direction"]) for ph in claims["phases"]] == [(3, 1), (4, 1)]
        assert all(ph["t_hold_s"] is None for ph in claims["phases"]), "timed pushes: no hold on the cue"
    assert [ph["t_start_s"] for ph in yielding[0]["phases"]] == [ph["t_start_s"] for ph in stiff[0]["phases"]]
    assert np.array_equal(yielding[3], stiff[3]), "the same push stages at the same samples"


def test_yielding_to_the_off_axis_cues_lowers_H(yielding, stiff):
    assert guidance_violations(yielding[0], stiff[0]) == [], (yielding[0]["phases"], stiff[0]["phases"])


def test_the_device_follows_the_off_axis_cue(yielding, stiff):
    """In the λ3 push the λ4 cue moves the yielding hand's device along it (x_M4 has the cue's sign wherever
    the cue exceeds 0.5 N), half as far again as the stiff hand's, although the yielding hand's arm, which
    escapes the limit, draws a smaller cue."""
    def along_the_cue(run):
        claims, t, x_M, stage, _, f = run
        first = claims["phases"][0]
        cue = (t >= first["t_start_s"]) & (t <= first["t_end_s"]) & np.isin(stage, (1, 2)) & (np.abs(f[:, 3]) > 0.5)
        return x_M[cue, 3], f[cue, 3]
    (soft, soft_cue), (hard, hard_cue) = along_the_cue(yielding), along_the_cue(stiff)
    assert len(soft) > 100 and np.mean(np.sign(soft) == np.sign(soft_cue)) > 0.95
    assert np.abs(soft).max() > 1.5 * np.abs(hard).max() > 0.0, (np.abs(soft).max(), np.abs(hard).max())
    assert np.abs(soft_cue).max() < np.abs(hard_cue).max()


def test_counterfactual_without_cues_the_yielding_hand_does_not_lower_H(project_fmus):
    """With no cues there is nothing to yield to: both hands drive the arm the same way (bit for bit), so the
    lower H with the cues is the cues' doing."""
    no_cue_yielding, no_cue_stiff = guidance_run(**NO_CUES), guidance_run(**NO_CUES, **STIFF)
    assert np.array_equal(no_cue_yielding[4], no_cue_stiff[4])
    bad = guidance_violations(no_cue_yielding[0], no_cue_stiff[0])
    assert len(bad) == 2 and all("not < 0.8" in b for b in bad), bad
