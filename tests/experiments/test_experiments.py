"""The paper's two experiments end to end (every unit a real FMU), their claims as numbers with bounds set from
measured runs, and for every claim a counterfactual run of a wrong model that must violate it.

The experiments run with the Viper S850's own joint limits, both visual tasks starting off their goals
(the gripper 15° off s_d, p(0) off p_d), an Operator whose pushes end on the felt cue (experiment 1's
last push moves all axes at once), and PSPM with a budget E(0) sized to each experiment
(docs/experiments.md). Each is run once per module, with the default rendered-image vision, in memory.
Each claim is a function of the run (orchestrator/post/claim_bounds.py, on the base rules of
orchestrator/post/claims.py) that returns the list of its violations, so the same function is asserted
empty on the right model and non-empty on its counterfactual. The bounds are 1.5x the worst of seeds 7, 8,
9 (claim_bounds.WORST): of each experiment for the experiments, of the short right-model runs for the
counterfactuals.

The counterfactuals are short runs of experiment 1's cell with projected-corner vision (mode 0): each pair
shares everything (duration, script, budgets, seed) but the one parameter that makes the model wrong, and
the test asserts that their trajectories differ:

- convergence (Fig. 7(a)/(b)): rates k_G, k_C, residuals; wrong: k_G = 0 (primary task off);
- while commanding: task angle and image error during experiment 1's timed approach; wrong: the camera law
  as printed (compensate_gripper = false), and vision twice as noisy (the primary task's disturbance doubled);
- pushes (Sect. IV-A): from H = 0, H raised but bounded, the push ends on the cue, the cue on the commanded
  axis opposes the command and is the largest, Ḣ = -fᵀλ, the arm stays inside the cue zone (no hard clamp);
  wrong: cues with the wrong sign (cue_sign = -1): the cue helps the push, the push never ends on it;
- a push toward a LOWER joint limit (variants/experiment1_lower_limit.yaml): the same claims, H raised by
  the lower-limit branch; wrong: the cues computed against the arm's other limits (the default q_min);
- let-go (Sect. IV-B): H falls within 3 s; wrong: no cues (cue_sign = 0);
- passivity (PSPM) with a budget at which PSPM attenuates (E(0) = 0.15 J, a 100 ms, 10 % loss network);
  wrong: PSPM off with the same E(0): the hand's work goes below -E(0).
"""
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.post import claim_bounds as cb
from telecosim.orchestrator.post import claims, claims_table
from telecosim.orchestrator.post.analysis import column_block, summarize
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
EXP1, EXP2, SHORT = cb.bounds("experiment1"), cb.bounds("experiment2"), cb.bounds("counterfactual")
LOWER_LIMIT = cb.bounds("experiment1_lower_limit")


def run(doc_or_name):
    """Run a scenario file, or an in-memory scenario extending experiment1.yaml; returns
    (scenario, columns, data, summary, measures)."""
    if isinstance(doc_or_name, str):
        scenario = load_scenario(SCENARIOS / doc_or_name)
    else:
        scenario = load_scenario(doc_or_name, origin=SCENARIOS / "counterfactual.yaml")
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    columns, data = result.columns, result.data
    return scenario, columns, data, summarize(scenario, columns, data), cb.measures(scenario, columns, data)


def short(duration, script, units=None, channels=None, push_axes=(0, 0, 0, 0), base="experiment1.yaml", seed=7):
    """A short run of `base` with projected-corner vision and a timed operator script."""
    units = dict(units or {})
    operator = units.pop("operator", {})
    doc = {"extends": base, "name": "counterfactual", "duration": duration, "seed": seed,
           "units": {"vision": {"parameters": {"mode": 0, "save_every": 0}},
                     "operator": {"parameters": {"push_axes": list(push_axes), **operator.get("parameters", {})},
                                  "script": script},
                     **units}}
    if channels:
        doc["channels"] = channels
    return doc


def assert_trajectories_differ(right, wrong, signal="cell.q_G"):
    """A counterfactual that moves the arm exactly as the right model does shows nothing."""
    a, b = (column_block(r[1], r[2], signal) for r in (right, wrong))
    assert a.shape == b.shape and not np.array_equal(a, b), f"{signal}: the wrong model's run is the right one's"


@pytest.fixture(scope="module")
def experiment1(project_fmus):
    return run("experiment1.yaml")


@pytest.fixture(scope="module")
def experiment2(project_fmus):
    return run("experiment2.yaml")


# ----------------------------------------------------------------------------------- the right model

def test_experiment1_convergence_and_claims(experiment1):
    scenario, columns, data, summary, measured = experiment1
    claims_ = summary["shared_control"]
    assert claims_["task_angle_start_deg"] == pytest.approx(15.0, abs=0.5)
    assert claims_["image_error_start"] > 0.03
    assert cb.convergence_violations(claims_, EXP1) == [], claims_
    assert cb.commanding_violations(claims_, EXP1) == [], claims_
    assert cb.power_balance_violations(measured["power"], EXP1) == [], measured["power"]
    assert claims.passivity_violations(summary) == []


def test_experiment1_pushes_end_on_the_cue_from_H_zero(experiment1):
    """The three pushes (λ3+, λ3−, λ4+) and the all-at-once push reach the cue zone of the Viper S850's
    own limits (joint 3 and joint 5 upper, as the kinematics predicts) from H = 0, end on the cue, the
    largest cue resisting the command, and never reach a hard limit; the approach and the roll (timed)
    stay at H = 0."""
    scenario, columns, data, summary, measured = experiment1
    claims_ = summary["shared_control"]
    assert [(ph["axis"], ph["direction"]) for ph in claims_["phases"]] == [(3, 1), (3, -1), (4, 1), (0, 0)]
    assert claims_["phases"][3]["directions"] == [1, -1, 1, 1], "all axes at once: approach, roll, down, sideways"
    assert cb.push_violations(claims_, EXP1) == [], claims_["phases"]
    assert all(ph["t_end_s"] < data[-1, 0] for ph in claims_["phases"]), "every push is over before the end"
    t, H = data[:, 0], column_block(columns, data, "cues.H")[:, 0]
    first_push = claims_["phases"][0]["t_start_s"]
    assert H[t < first_push].max() == 0.0, "no cue at rest, during the approach or the roll"
    assert measured["zones"]["entered"] == ["joint 3 upper", "joint 5 upper"], measured["zones"]
    assert cb.cue_zone_violations(measured["zones"], EXP1) == [], measured["zones"]


def test_experiment1_robot_stays_sane(experiment1):
    scenario, columns, data, _, _ = experiment1
    assert np.all(np.isfinite(data))
    assert np.all(column_block(columns, data, "vision.valid_G") == 1), "the gripper stays in view"
    assert np.all(column_block(columns, data, "vision.valid_O") == 1), "the object stays in view"
    assert not np.any(column_block(columns, data, "gripper.holding")), "the controllers never lost sight"


def test_experiment2_letgo_lowers_H(experiment2):
    scenario, columns, data, summary, measured = experiment2
    claims_ = summary["shared_control"]
    assert cb.letgo_violations(claims_, EXP2) == [], claims_["phases"]
    assert cb.push_violations(claims_, EXP2) == [], claims_["phases"]
    assert cb.convergence_violations(claims_, EXP2) == [], claims_
    assert cb.commanding_violations(claims_, EXP2) == [], claims_
    assert cb.power_balance_violations(measured["power"], EXP2) == [], measured["power"]
    assert cb.cue_zone_violations(measured["zones"], EXP2) == [], measured["zones"]
    assert claims.passivity_violations(summary) == []
    assert not np.any(column_block(columns, data, "gripper.holding"))


def test_pspm_attenuates_in_both_experiments(experiment1, experiment2):
    """The cues draw the reservoir down to empty at the pushes' peaks, where PSPM then scales them
    (while every push still ends on the cue, asserted above)."""
    for (_, _, _, summary, _), limits in ((experiment1, EXP1), (experiment2, EXP2)):
        p = summary["pspm"]
        assert cb.attenuation_violations(summary, limits) == [], p
        assert p["reservoir_min_J"] < 1e-9 and 0.0 <= p["min_scale"] < 1.0, p
        assert p["cue_delivered_fraction"] <= 1.0 + 1e-12, p


def test_the_docs_claims_tables_are_these_runs(experiment1, experiment2):
    """docs/experiments.md's claims and per-push tables are what claims_table writes from these two runs
    (`python -m telecosim.orchestrator.post.claims_table RUN1 RUN2 --write docs/experiments.md`)."""
    runs = [(r[0], r[1], r[2], r[3]) for r in (experiment1, experiment2)]
    expected = claims_table.sections(*runs)
    committed = claims_table.read_sections(ROOT / "docs" / "experiments.md")
    for name, text in expected.items():
        assert committed[name] == text, f"docs/experiments.md section {name!r} is not the run's: regenerate it"


def test_experiment_runs_are_deterministic(experiment2, project_fmus):
    """Same scenario, same seed: the same numbers (pixel noise and network draws are seeded)."""
    _, columns, data, _, _ = experiment2
    short_run = run_in_memory(load_scenario({"extends": "experiment2.yaml", "duration": 4.0},
                                            origin=SCENARIOS / "short.yaml"))
    assert short_run.summary["completed"]
    assert short_run.columns == columns
    assert np.array_equal(short_run.data, data[: len(short_run.data)]), "a shorter run is a bit-exact prefix"


# ----------------------------------------------------------------------------------- the counterfactuals

def test_counterfactual_primary_task_off_breaks_convergence(project_fmus):
    right = run(short(8.0, []))
    wrong = run(short(8.0, [], units={"gripper": {"parameters": {"k_G": 0.0}}}))
    assert_trajectories_differ(right, wrong)
    assert cb.convergence_violations(right[3]["shared_control"], SHORT) == [], right[3]["shared_control"]
    bad = cb.convergence_violations(wrong[3]["shared_control"], SHORT)
    assert any(b.startswith("task decay rate") for b in bad), bad


# experiment 1's timed approach (2 cm on the device, 4 s each way), from 6 s
APPROACH = [{"t": 6.0, "axis": 1, "move": 0.02, "duration": 1.0}, {"t": 10.0, "axis": 1, "move": -0.02, "duration": 1.0},
            {"t": 14.0, "axis": 1, "move": 0.0, "duration": 1.0}]


@pytest.fixture(scope="module")
def approach(project_fmus):
    return run(short(16.0, APPROACH))


def test_counterfactual_printed_camera_law_breaks_the_image_error_claim(approach):
    """The gripper approaches and returns: the corrected law (6) keeps p at p_d up to the loop's lag; the
    printed one translates the camera with the gripper and drags the object point off."""
    wrong = run(short(16.0, APPROACH, units={"camera": {"parameters": {"compensate_gripper": False}}}))
    assert_trajectories_differ(approach, wrong, "cell.q_C")
    assert cb.commanding_violations(approach[3]["shared_control"], SHORT) == [], approach[3]["shared_control"]
    bad = cb.commanding_violations(wrong[3]["shared_control"], SHORT)
    assert any(b.startswith("image_error_max") for b in bad), bad


def test_counterfactual_noisier_vision_breaks_the_task_angle_bounds(approach):
    """Twice the pixel noise doubles what disturbs the primary task: the bounds on its angle must see it."""
    wrong = run(short(16.0, APPROACH, units={"vision": {"parameters": {"mode": 0, "save_every": 0, "noise_px": 0.6}}}))
    assert_trajectories_differ(approach, wrong)
    bad = cb.commanding_violations(wrong[3]["shared_control"], SHORT)
    assert any(b.startswith("task_angle") for b in bad), bad


PUSH = [{"t": 6.0, "axis": 3, "move": 0.03, "duration": 1.0}]
PUSH_UNITS = {"operator": {"parameters": {"push_timeout": 8.0}}}


def push_run(**cues):
    units = {**PUSH_UNITS, **({"cues": {"parameters": cues}} if cues else {})}
    return run(short(24.0, PUSH, units=units, push_axes=(0, 0, 1, 0)))


def test_counterfactual_wrong_cue_sign_breaks_the_push_claims(project_fmus):
    """With the cues' sign flipped the cue helps the push: it never opposes it, the push never ends on the
    cue, H runs away, Ḣ = +fᵀλ, and the arm reaches its hard limits."""
    right, wrong = push_run(), push_run(cue_sign=-1)
    assert_trajectories_differ(right, wrong)
    claims_, measured = right[3]["shared_control"], right[4]
    assert cb.push_violations(claims_, SHORT) == [], claims_["phases"]
    assert cb.power_balance_violations(measured["power"], SHORT) == [], measured["power"]
    assert cb.cue_zone_violations(measured["zones"], SHORT) == [], measured["zones"]
    bad = cb.push_violations(wrong[3]["shared_control"], SHORT)
    assert any("opposes the command in 0%" in b for b in bad), bad
    assert any("never felt the cue" in b for b in bad), bad
    assert any("H max" in b for b in bad), bad
    assert cb.power_balance_violations(wrong[4]["power"], SHORT) != [], wrong[4]["power"]
    assert any("hard joint clamp" in b for b in cb.cue_zone_violations(wrong[4]["zones"], SHORT)), wrong[4]["zones"]


LOWER = "variants/experiment1_lower_limit.yaml"


def test_push_toward_a_lower_joint_limit_ends_on_its_cue(project_fmus):
    """A push up over the object turns joint 3 down into its LOWER cue zone (the variant stops joint 3 at
    130°): H's lower-limit branch raises H and the cue, the push ends on it, the same claims as the others.
    Wrong model: the cues computed against the Viper's own q_min (-29° for joint 3) while the arm stops at
    130°: no cue at the stop, the push runs into it (the clamp before any cue), and on, until joint 2 and 5
    upper cues appear with H far past the bound."""
    right = run(LOWER)
    wrong = run({"extends": LOWER, "units": {"cues": {"parameters": {"q_min": [-2.9671, -3.3161, -0.5061, -3.3161,
                                                                                -2.0944, -6.2832]}}}})
    assert_trajectories_differ(right, wrong)
    claims_, measured = right[3]["shared_control"], right[4]
    assert [(ph["axis"], ph["direction"]) for ph in claims_["phases"]] == [(3, -1)]
    assert measured["zones"]["entered"] == ["joint 3 lower"], measured["zones"]
    assert cb.push_violations(claims_, LOWER_LIMIT) == [], claims_["phases"]
    assert cb.power_balance_violations(measured["power"], LOWER_LIMIT) == [], measured["power"]
    assert cb.cue_zone_violations(measured["zones"], LOWER_LIMIT) == [], measured["zones"]
    bad = cb.push_violations(wrong[3]["shared_control"], LOWER_LIMIT)
    assert any("H max" in b for b in bad), bad
    zone_bad = cb.cue_zone_violations(wrong[4]["zones"], LOWER_LIMIT)
    assert any("before the first cue" in b for b in zone_bad), zone_bad


LETGO = [{"t": 6.0, "axis": 3, "move": 0.04, "duration": 1.0}, {"t": 13.0, "axis": "all", "letgo": True}]
LETGO_SUMMARY = {"shared_control": {"letgo": [13.0], "letgo_window": 3.0}}


def test_counterfactual_no_cues_break_the_letgo_claim(project_fmus):
    right = run({**short(17.0, LETGO), "summary": LETGO_SUMMARY})
    wrong = run({**short(17.0, LETGO, units={"cues": {"parameters": {"cue_sign": 0}}}), "summary": LETGO_SUMMARY})
    assert_trajectories_differ(right, wrong)
    assert cb.letgo_violations(right[3]["shared_control"], SHORT, expected=1) == [], right[3]["shared_control"]
    bad = cb.letgo_violations(wrong[3]["shared_control"], SHORT, expected=1)
    assert any("H(+3 s) / H" in b for b in bad), bad


BAD_NETWORK = {"uplink": {"delay": 0.100, "jitter": 0.010, "order": "fifo", "loss": {"model": "bernoulli", "p": 0.1}},
               "downlink": {"delay": 0.100, "jitter": 0.010, "order": "fifo", "loss": {"model": "bernoulli", "p": 0.1}}}
SMALL_BUDGET = 0.15   # J: the push costs more, so PSPM on attenuates (at 0.2 J it never does, and off = on)


def test_counterfactual_pspm_off_breaks_passivity(project_fmus):
    """The same push over a 100 ms, 10 % loss network with the same E(0) = 0.15 J: PSPM on scales the cue
    where the reservoir runs dry and the hand's work stays above -E(0); off, the loop hands the operator
    more than E(0)."""
    def pspm_run(enabled):
        units = {**PUSH_UNITS, "pspm": {"parameters": {"E_init": SMALL_BUDGET, "enabled": enabled}}}
        return run(short(24.0, PUSH, units=units, channels=BAD_NETWORK, push_axes=(0, 0, 1, 0)))
    right, wrong = pspm_run(True), pspm_run(False)
    assert_trajectories_differ(right, wrong, "master.x_M")
    assert right[3]["pspm"]["attenuated_fraction"] > 0.0, right[3]["pspm"]
    assert claims.passivity_violations(right[3]) == [], right[3]["passivity"]
    assert right[3]["shared_control"]["phases"][0]["t_hold_s"] is not None, "the push still ends on the cue"
    assert claims.passivity_violations(wrong[3]) != [], wrong[3]["passivity"]
    assert any("never attenuated" in b for b in claims.attenuation_violations(wrong[3])), wrong[3]["pspm"]


@pytest.mark.slow
def test_delayed_lossy_network_every_push_ends_on_the_cue(project_fmus):
    """Experiment 1 over 100 ms ± 10 ms delay and 10 % loss on both links, with its own PSPM budget
    (docs/experiments.md): every push, the all-at-once one too, still starts at H = 0 and ends on the
    cue, within experiment 1's bounds, and the loop stays passive."""
    scenario, columns, data, summary, measured = run("experiment1_delay100ms_loss10.yaml")
    claims_ = summary["shared_control"]
    assert [(ph["axis"], ph["direction"]) for ph in claims_["phases"]] == [(3, 1), (3, -1), (4, 1), (0, 0)]
    assert cb.push_violations(claims_, EXP1) == [], claims_["phases"]
    assert cb.power_balance_violations(measured["power"], EXP1) == [], measured["power"]
    assert cb.cue_zone_violations(measured["zones"], EXP1) == [], measured["zones"]
    assert claims.passivity_violations(summary) == []
    assert cb.attenuation_violations(summary, EXP1) == [], summary["pspm"]
