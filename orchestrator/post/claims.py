"""The paper's claims as functions of a run summary (``analysis.summarize``), each returning its violations:
an empty list when the claim holds. The claim tests (tests/experiments/) assert them empty on the right model and
non-empty on a counterfactual; the sensitivity sweep (scenarios/sweeps/sensitivity.yaml) evaluates them in every
run. docs/experiments.md gives the numbers behind each bound."""
from __future__ import annotations

import math


def image_error_violations(claims: dict, bound: float = 0.01) -> list[str]:
    """The corrected camera law (6) keeps |p - p_d| <= bound after the start transient."""
    return [] if claims["image_error_max"] <= bound else [f"image error {claims['image_error_max']:.4f} > {bound}"]


def push_violations(claims: dict) -> list[str]:
    """Every push starts at H = 0, raises H, ends on the cue (its hold is reached), and while H > 0 the cue on
    the commanded axis opposes the command (> 95 % of the samples)."""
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


def attenuation_violations(summary: dict, delivered_at_least: float = 0.9) -> list[str]:
    """PSPM limits the cue somewhere (the reservoir, not the initial credit, bounds it), yet most of the
    cue reaches the operator."""
    p, bad = summary["pspm"], []
    if not p["attenuated_fraction"] > 0.0 or not p["min_scale"] < 1.0:
        bad.append(f"PSPM never attenuated (fraction {p['attenuated_fraction']:.3g}, smallest alpha {p['min_scale']:.3g})")
    if not p["cue_delivered_fraction"] >= delivered_at_least:
        bad.append(f"only {p['cue_delivered_fraction']:.1%} of the cue delivered, expected >= {delivered_at_least:.0%}")
    return bad


def passivity_violations(summary: dict) -> list[str]:
    """The operator port's work stays above -(initial energy + E(0))."""
    p = summary["passivity"]
    return [] if p["holds"] else [f"passivity margin {p['min_margin_J']:.3g} J at {p['min_margin_time_s']:.1f} s"]


def guidance_violations(yielding: dict, stiff: dict, at_most: float = 0.8) -> list[str]:
    """The off-axis cues steer the arm away from the limit: for the same push (the same commanded motion on
    the push axis), the hand that yields on the other axes lets H peak lower than the hand that holds them,
    by more than 1 - at_most (H_max(yielding) < at_most * H_max(stiff)), push by push. Both are run summaries'
    ``shared_control``."""
    pushes = list(zip(yielding.get("phases", []), stiff.get("phases", [])))
    if not pushes or len(yielding["phases"]) != len(stiff["phases"]):
        return [f"{len(yielding.get('phases', []))} pushes against {len(stiff.get('phases', []))}: not the same pushes"]
    bad = []
    for mine, theirs in pushes:
        if (mine["axis"], mine["direction"]) != (theirs["axis"], theirs["direction"]):
            bad.append(f"push {mine['push']}: axis {mine['axis']} against axis {theirs['axis']}: not the same push")
            continue
        ratio = mine["H_max"] / theirs["H_max"] if theirs["H_max"] > 0.0 else math.nan
        if not ratio < at_most:                           # nan (no H to lower) fails too
            bad.append(f"push {mine['push']} (axis {mine['axis']}): H peaks at {mine['H_max']:.4g} against "
                       f"{theirs['H_max']:.4g} with the stiff hand (ratio {ratio:.3g}, not < {at_most})")
    return bad


def every_push_violations(claims: dict, expected: int) -> list[str]:
    """The `expected` pushes all ran, and each meets push_violations (a push that starved a later one out of
    the run counts against it)."""
    count = len(claims.get("phases") or [])
    return ([] if count == expected else [f"{count} pushes, expected {expected}"]) + push_violations(claims)


CLAIM_NAMES = ("pushes end on the cue", "image error <= 0.01", "PSPM attenuates", "passive")


def experiment1_claims(summary: dict) -> dict[str, list[str]]:
    """Experiment 1's claims that its tuned values (q_th, E(0), the hand) bear on, CLAIM_NAMES -> violations: its
    four pushes end on the cue, the image error stays small, PSPM attenuates yet delivers, the port stays
    passive."""
    claims = summary["shared_control"]
    return dict(zip(CLAIM_NAMES, (every_push_violations(claims, 4), image_error_violations(claims),
                                  attenuation_violations(summary), passivity_violations(summary))))


SENSITIVITY_AXES = {"q_th_deg": ("units.cues.parameters.q_th", lambda q: round(math.degrees(q), 1)),
                    "E_init_J": ("units.pspm.parameters.E_init", float),
                    "K_h_N_per_m": ("units.operator.parameters.K_h", lambda k: float(k[0]))}


def sensitivity_map(rows: list[dict]) -> list[dict]:
    """The claims in each run of scenarios/sweeps/sensitivity.yaml: per run (the rows of ``telecosim.sweep``, each
    with its summary), its three swept values (q_th in degrees, E(0), the hand's stiffness) and, per claim of
    experiment1_claims, 1 if it holds and 0 if not (a run that failed holds none)."""
    out = []
    for row in rows:
        point = {name: convert(row[field]) for name, (field, convert) in SENSITIVITY_AXES.items()}
        if row.get("completed") and row.get("summary"):
            point.update({name: int(not bad) for name, bad in experiment1_claims(row["summary"]).items()})
        else:
            point.update({name: 0 for name in CLAIM_NAMES})
        out.append(point)
    return out
