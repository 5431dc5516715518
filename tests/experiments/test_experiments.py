"""The paper's two experiments end to end (every unit a real FMU), their claims as numbers, and for
every claim a counterfactual run of a wrong model that must violate it.

The experiments run with the Viper S850's own joint limits, both visual tasks starting off their goals
(the gripper 15° off s_d, p(0) off p_d), an Operator whose pushes end on the felt cue (experiment 1's
last push moves all axes at once), and PSPM with a budget E(0) sized to each experiment
(docs/experiments.md). Each is run once per module, with the default rendered-image vision,
in memory. Each claim is a function of the run summary that returns the list of its violations, so the
same function is asserted empty on the right model and non-empty on its counterfactual:

- convergence (Fig. 7(a)/(b)): tan(θ/2) of the true angle between s and s_d, and the true image error
  |p − p_d|, decay at first order with the rates k_G and k_C (fitted from 0.1 s until they reach the
  noise floor, 0.01 rad and 0.002; within 25 %: the 33 ms vision latency and the hold between frames
  slow the loop a little), and stay small afterwards (≤ 1° and ≤ 0.01 until the first command);
  counterfactual: k_G = 0 (primary task off);
- image error while the gripper moves: the corrected camera law keeps |p − p_d| ≤ 0.01 after the start
  transient; counterfactual: the law as printed (compensate_gripper = false), with a 6 cm/s approach;
- pushes (Sect. IV-A): every push starts at H = 0, raises H, ends on the cue (the hold is reached),
  and while H > 0 the cue on the commanded axis opposes the command (> 95 % of samples);
  counterfactual: cues with the wrong sign (cue_sign = −1);
- let-go (Sect. IV-B): after each let-go H falls by more than 10× within 3 s; counterfactual: no cues
  (cue_sign = 0), with the same scripted push and let-go;
- passivity (PSPM): the operator port's work stays above −(initial energy + E(0)); counterfactual:
  PSPM off over a 100 ms, 10 % loss network;
- PSPM at work: in both experiments PSPM attenuates the cue at the pushes' peaks (α < 1 in some
  samples) and still delivers most of it; counterfactual: PSPM off (α = 1 throughout).
The counterfactuals are short runs with projected-corner vision (mode 0).
"""
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.post.analysis import column_block, summarize
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
K_G = K_C = 2.0
RATE_TOLERANCE = 0.25


def run(doc_or_name, **over):
    """Run a scenario file, or an in-memory scenario extending experiment1.yaml; returns (columns, data, summary)."""
    if isinstance(doc_or_name, str):
        scenario = load_scenario(SCENARIOS / doc_or_name)
    else:
        scenario = load_scenario(doc_or_name, origin=SCENARIOS / "counterfactual.yaml")
    result = run_in_memory(scenario)
    assert result.summary["completed"], result.summary["error"]
    return scenario, result.columns, result.data, summarize(scenario, result.columns, result.data)


def short(duration, script, units=None, channels=None, push_axes=(0, 0, 0, 0), base="experiment1.yaml"):
    """A short run of `base` with projected-corner vision and a timed operator script."""
    units = dict(units or {})
    operator = units.pop("operator", {})
    doc = {"extends": base, "name": "counterfactual", "duration": duration,
           "units": {"vision": {"parameters": {"mode": 0, "save_every": 0}},
                     "operator": {"parameters": {"push_axes": list(push_axes), **operator.get("parameters", {})},
                                  "script": script},
                     **units}}
    if channels:
        doc["channels"] = channels
    return doc


@pytest.fixture(scope="module")
def experiment1(project_fmus):
    return run("experiment1.yaml")


@pytest.fixture(scope="module")
def experiment2(project_fmus):
    return run("experiment2.yaml")


# ----------------------------------------------------------------------------------------- the claims

def convergence_violations(claims, k_G=K_G, k_C=K_C):
    bad = []
    for name, rate, k in (("task", claims["task_decay_rate"], k_G), ("image", claims["image_decay_rate"], k_C)):
        if not abs(rate - k) <= RATE_TOLERANCE * k:      # nan (no decay) fails too
            bad.append(f"{name} decay rate {rate:.3g} /s, expected {k} /s within {RATE_TOLERANCE:.0%}")
    if not claims.get("task_residual_max_deg", np.inf) <= 1.0:
        bad.append(f"task residual {claims.get('task_residual_max_deg')}° > 1°")
    if not claims.get("image_residual_max", np.inf) <= 0.01:
        bad.append(f"image residual {claims.get('image_residual_max')} > 0.01")
    return bad


def image_error_violations(claims, bound=0.01):
    return [] if claims["image_error_max"] <= bound else [f"image error {claims['image_error_max']:.4f} > {bound}"]


def push_violations(claims):
    bad = []
    if not claims.get("phases"):
        return ["no push"]
    for ph in claims["phases"]:
        k = ph["push"]
        if ph["H_start"] != 0.0:
            bad.append(f"push {k} starts at H = {ph['H_start']:.3g}")
        if not ph["H_max"] > 0.0:
            bad.append(f"push {k} (axis {ph['axis']}) never raised H")
        if ph["t_hold_s"] is None:
            bad.append(f"push {k} (axis {ph['axis']}) never felt the cue it waited for")
        opposes = ph.get("cue_opposes_command_fraction", 0.0)
        if not opposes > 0.95:
            bad.append(f"push {k} (axis {ph['axis']}): the cue opposes the command in {opposes:.0%} of the samples")
    return bad


def letgo_violations(claims, expected=2):
    falls = [ph for ph in claims.get("phases", []) if "letgo_H_before" in ph] or \
        [{"letgo_H_before": claims[f"letgo{k}_H_before"], "letgo_H_ratio": claims[f"letgo{k}_H_ratio"], "push": k}
         for k in range(1, 10) if f"letgo{k}_H_before" in claims]
    bad = [] if len(falls) == expected else [f"{len(falls)} let-go phases, expected {expected}"]
    for ph in falls:
        if not ph["letgo_H_before"] > 0.03:
            bad.append(f"let-go {ph['push']}: H = {ph['letgo_H_before']:.3g} when let go (no cue zone)")
        if not ph["letgo_H_ratio"] < 0.1:
            bad.append(f"let-go {ph['push']}: H(+3 s) / H = {ph['letgo_H_ratio']:.3g}, not < 0.1")
    return bad


def attenuation_violations(summary, delivered_at_least=0.9):
    """PSPM limits the cue somewhere (the reservoir, not the initial credit, bounds it), yet most of the
    cue reaches the operator."""
    p, bad = summary["pspm"], []
    if not p["attenuated_fraction"] > 0.0 or not p["min_scale"] < 1.0:
        bad.append(f"PSPM never attenuated (fraction {p['attenuated_fraction']:.3g}, smallest alpha {p['min_scale']:.3g})")
    if not p["cue_delivered_fraction"] >= delivered_at_least:
        bad.append(f"only {p['cue_delivered_fraction']:.1%} of the cue delivered, expected >= {delivered_at_least:.0%}")
    return bad


def passivity_violations(summary):
    p = summary["passivity"]
    return [] if p["holds"] else [f"passivity margin {p['min_margin_J']:.3g} J at {p['min_margin_time_s']:.1f} s"]


def limits_respected(scenario, columns, data):
    params = scenario.units["cell"].values
    q_min = np.array([params.get(f"q_min_G[{i}]", v) for i, v in enumerate(np.deg2rad(
        [-170.0, -190.0, -29.0, -190.0, -120.0, -360.0]), start=1)])
    q_max = np.array([params.get(f"q_max_G[{i}]", v) for i, v in enumerate(np.deg2rad(
        [170.0, 45.0, 256.0, 190.0, 120.0, 360.0]), start=1)])
    q = column_block(columns, data, "cell.q_G")
    return bool(np.all(q >= q_min - 1e-3) and np.all(q <= q_max + 1e-3))


# ----------------------------------------------------------------------------------- the right model

def test_experiment1_convergence_and_claims(experiment1):
    scenario, columns, data, summary = experiment1
    claims = summary["shared_control"]
    assert claims["task_angle_start_deg"] == pytest.approx(15.0, abs=0.5)
    assert claims["image_error_start"] > 0.03
    assert convergence_violations(claims) == [], claims
    assert image_error_violations(claims) == [], claims
    assert claims["task_angle_max_deg"] < 8.0 and claims["task_angle_p95_deg"] < 2.0, claims
    assert claims["samples_H_zero"] > 1000 and claims["cue_max_where_H_zero_N"] == 0.0, claims
    assert passivity_violations(summary) == []


def test_experiment1_pushes_end_on_the_cue_from_H_zero(experiment1):
    """The three pushes (λ3+, λ3−, λ4+) and the all-at-once push reach the cue zone of the Viper S850's
    own limits from H = 0 and end on the cue; the approach and the roll (timed) stay at H = 0, as the
    kinematics predicts."""
    scenario, columns, data, summary = experiment1
    claims = summary["shared_control"]
    assert [(ph["axis"], ph["direction"]) for ph in claims["phases"]] == [(3, 1), (3, -1), (4, 1), (0, 0)]
    assert claims["phases"][3]["directions"] == [1, -1, 1, 1], "all axes at once: approach, roll, down, sideways"
    assert push_violations(claims) == [], claims["phases"]
    assert all(ph["t_end_s"] < data[-1, 0] for ph in claims["phases"]), "every push is over before the end"
    t, H = data[:, 0], column_block(columns, data, "cues.H")[:, 0]
    first_push = claims["phases"][0]["t_start_s"]
    assert H[t < first_push].max() == 0.0, "no cue at rest, during the approach or the roll"
    assert claims["joint_clamp_time_s"] == 0.0, "the cues keep the arm off its hard limits"


def test_experiment1_robot_stays_sane(experiment1):
    scenario, columns, data, _ = experiment1
    assert np.all(np.isfinite(data))
    assert limits_respected(scenario, columns, data), "joint limits are never crossed"
    assert np.all(column_block(columns, data, "vision.valid_G") == 1), "the gripper stays in view"
    assert np.all(column_block(columns, data, "vision.valid_O") == 1), "the object stays in view"
    assert not np.any(column_block(columns, data, "gripper.holding")), "the controllers never lost sight"


def test_experiment2_letgo_lowers_H(experiment2):
    scenario, columns, data, summary = experiment2
    claims = summary["shared_control"]
    assert letgo_violations(claims) == [], claims["phases"]
    assert push_violations(claims) == [], claims["phases"]
    assert convergence_violations(claims) == [], claims
    assert image_error_violations(claims) == [], claims
    assert passivity_violations(summary) == []
    assert limits_respected(scenario, columns, data)
    assert not np.any(column_block(columns, data, "gripper.holding"))


def test_pspm_attenuates_in_both_experiments(experiment1, experiment2):
    """The cues draw the reservoir down to empty at the pushes' peaks, where PSPM then scales them
    (while every push still ends on the cue, asserted above)."""
    for _, _, _, summary in (experiment1, experiment2):
        p = summary["pspm"]
        assert attenuation_violations(summary) == [], p
        assert p["reservoir_min_J"] < 1e-9 and 0.0 <= p["min_scale"] < 1.0, p
        assert p["cue_delivered_fraction"] <= 1.0 + 1e-12, p


def test_experiment_runs_are_deterministic(experiment2, project_fmus):
    """Same scenario, same seed: the same numbers (pixel noise and network draws are seeded)."""
    _, columns, data, _ = experiment2
    short_run = run_in_memory(load_scenario({"extends": "experiment2.yaml", "duration": 4.0},
                                            origin=SCENARIOS / "short.yaml"))
    assert short_run.summary["completed"]
    assert short_run.columns == columns
    assert np.array_equal(short_run.data, data[: len(short_run.data)]), "a shorter run is a bit-exact prefix"


# ----------------------------------------------------------------------------------- the counterfactuals

def test_counterfactual_primary_task_off_breaks_convergence(project_fmus):
    _, _, _, summary = run(short(4.0, [], units={"gripper": {"parameters": {"k_G": 0.0}}}))
    bad = convergence_violations(summary["shared_control"])
    assert any(b.startswith("task decay rate") for b in bad), bad


APPROACH = [{"t": 6.0, "axis": 1, "move": 0.03, "duration": 0.5}, {"t": 8.0, "axis": 1, "move": -0.03, "duration": 0.5},
            {"t": 10.0, "axis": 1, "move": 0.0, "duration": 0.5}]


def test_counterfactual_printed_camera_law_breaks_the_image_error_claim(project_fmus):
    """The gripper approaches 12 cm at 6 cm/s and returns: the corrected law (6) keeps p at p_d up to the
    loop's lag; the printed one translates the camera with the gripper and drags the object point off."""
    right = run(short(11.0, APPROACH))[3]
    wrong = run(short(11.0, APPROACH, units={"camera": {"parameters": {"compensate_gripper": False}}}))[3]
    assert image_error_violations(right["shared_control"]) == [], right["shared_control"]["image_error_max"]
    assert image_error_violations(wrong["shared_control"]) != [], wrong["shared_control"]["image_error_max"]


def test_counterfactual_wrong_cue_sign_breaks_opposes_the_command(project_fmus):
    push = [{"t": 3.0, "axis": 3, "move": 0.03, "duration": 1.0}]
    wrong = run(short(16.0, push, push_axes=(0, 0, 1, 0),
                      units={"cues": {"parameters": {"cue_sign": -1}},
                             "operator": {"parameters": {"push_timeout": 8.0}}}))[3]
    bad = push_violations(wrong["shared_control"])
    assert any("opposes the command in 0%" in b for b in bad), bad


LETGO = [{"t": 3.0, "axis": 3, "move": 0.04, "duration": 1.0}, {"t": 10.0, "axis": "all", "letgo": True}]


def test_counterfactual_no_cues_break_the_letgo_claim(project_fmus):
    summary_spec = {"shared_control": {"letgo": [10.0], "letgo_window": 3.0}}
    right = run({**short(14.0, LETGO), "summary": summary_spec})[3]
    wrong = run({**short(14.0, LETGO, units={"cues": {"parameters": {"cue_sign": 0}}}), "summary": summary_spec})[3]
    assert letgo_violations(right["shared_control"], expected=1) == [], right["shared_control"]
    bad = letgo_violations(wrong["shared_control"], expected=1)
    assert any("not < 0.1" in b for b in bad), bad


BAD_NETWORK = {"uplink": {"delay": 0.100, "jitter": 0.010, "order": "fifo", "loss": {"model": "bernoulli", "p": 0.1}},
               "downlink": {"delay": 0.100, "jitter": 0.010, "order": "fifo", "loss": {"model": "bernoulli", "p": 0.1}}}


def test_counterfactual_pspm_off_over_a_bad_network_breaks_passivity(project_fmus):
    script = LETGO[:1]
    right = run(short(16.0, script, channels=BAD_NETWORK))[3]
    # without PSPM there is no reservoir: the bound is the device's own initial energy (E(0) = 0)
    wrong = run(short(16.0, script, channels=BAD_NETWORK,
                      units={"pspm": {"parameters": {"enabled": False, "E_init": 0.0}}}))[3]
    assert passivity_violations(right) == [], right["passivity"]
    assert passivity_violations(wrong) != [], wrong["passivity"]
    # PSPM off never attenuates: the claim "PSPM attenuates" fails for it
    assert any("never attenuated" in b for b in attenuation_violations(wrong)), wrong["pspm"]


@pytest.mark.slow
def test_delayed_lossy_network_every_push_ends_on_the_cue(project_fmus):
    """Experiment 1 over 100 ms ± 10 ms delay and 10 % loss on both links, with its own PSPM budget
    (docs/experiments.md): every push, the all-at-once one too, still starts at H = 0 and ends on the
    cue, and the loop stays passive."""
    scenario, columns, data, summary = run("experiment1_delay100ms_loss10.yaml")
    claims = summary["shared_control"]
    assert [(ph["axis"], ph["direction"]) for ph in claims["phases"]] == [(3, 1), (3, -1), (4, 1), (0, 0)]
    assert push_violations(claims) == [], claims["phases"]
    assert passivity_violations(summary) == []
    assert attenuation_violations(summary) == [], summary["pspm"]
