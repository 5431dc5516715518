"""The claims of Sect. IV with bounds set from measured runs, and the measures of a run that the summary
(``analysis.shared_control``) does not hold: the power balance of eq. (10), the cue zones entered, the timed
moves' amplitudes. The claims' base rules are ``claims``' (one implementation); the functions here add the
quantitative bounds to them, each returning its violations (empty: the claim holds).

The bounds are MARGIN = 1.5 times the worst of N = 3 seeds (7, 8, 9) of each run they bound (WORST, measured
for issue 28: the experiments with rendered-image vision, the claim tests' short runs with projected corners): an upper bound on a quantity is 1.5x its largest value, a quantity with
a target (a decay rate of k, a slope or a correlation of 1, a fraction of 1) is bounded in its deviation
from the target, 1.5x the largest deviation. 1.5 and not more: the seeds spread by 4-15 % (45 % for the
small task angle of experiment 2) and a wrong model that doubles a disturbance must fail. Where the paper's
words bound a quantity more tightly (a cue that opposes the command in > 95 % of the samples), that is kept.
``tests/experiments/test_experiments.py`` asserts them on the experiments and on wrong models; ``claims_table``
prints the docs' tables from a run.
"""
from __future__ import annotations

import numpy as np

from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.core.recorder import column_block
from telecosim.orchestrator.post import claims

MARGIN = 1.5

# The worst of seeds 7, 8, 9 (`telecosim run scenarios/experiment<k>.yaml` with `seed:` 7, 8, 9).
WORST = {
    "experiment1": {
        "decay_rate_deviation": 0.140,        # |rate - k| / k: the image rate 2.279 /s for k_C = 2
        "task_residual_max_deg": 0.1436,
        "image_residual_max": 1.72e-4,
        "task_angle_max_deg": 0.3491,
        "task_angle_p95_deg": 0.2304,
        "image_error_max": 2.43e-4,
        "push_H_max": 0.0580,                 # J, the all-at-once push
        "largest_cue_shortfall": 0.0,         # 1 - the share of samples whose largest cue is the commanded axis'
        "cue_zone_depth_deg": 4.36,           # deepest entry into a 30° cue zone (joint 3 upper)
        "power_slope_deviation": 0.0092,      # |1 - slope of Ḣ on -fᵀλ|
        "power_correlation_shortfall": 0.00118,
        "cue_undelivered": 0.0217,            # 1 - PSPM's share of the cue delivered
    },
    "experiment2": {
        "decay_rate_deviation": 0.140,
        "task_residual_max_deg": 0.1436,
        "image_residual_max": 1.69e-4,
        "task_angle_max_deg": 0.1251,
        "task_angle_p95_deg": 0.0567,
        "image_error_max": 1.69e-4,
        "push_H_max": 0.1199,
        "largest_cue_shortfall": 0.13,        # the λ3 push: f4 the largest in 13 % of its samples
        "cue_zone_depth_deg": 6.27,           # joint 5 upper
        "power_slope_deviation": 0.0068,
        "power_correlation_shortfall": 0.000156,
        "letgo_H_ratio": 1.95e-4,             # H 3 s after a let-go over H at it
        "cue_undelivered": 0.0056,
    },
    # the short right-model runs of tests/experiments/test_experiments.py (experiment 1's cell, projected-corner
    # vision: noisier than the rendered images' tracker, so the primary task moves more): at rest (8 s), the
    # timed approach, the λ3+ push, the scripted let-go
    "counterfactual": {
        "decay_rate_deviation": 0.258,        # the task rate, seed 9
        "task_residual_max_deg": 0.481,
        "image_residual_max": 3.01e-4,
        "task_angle_max_deg": 0.452,
        "task_angle_p95_deg": 0.297,
        "image_error_max": 3.01e-4,
        "push_H_max": 0.0499,
        "largest_cue_shortfall": 0.0,
        "cue_zone_depth_deg": 4.05,
        "power_slope_deviation": 0.103,       # the primary task's corrections of the vision's noise and lag add to Ḣ
        "power_correlation_shortfall": 0.0987,
        "letgo_H_ratio": 5.95e-4,
    },
    # scenarios/variants/experiment1_lower_limit.yaml (projected corners): its push enters the zone for ~1.5 s
    # only, H peaks at 0.02 J, so the primary task's share of Ḣ weighs more
    "experiment1_lower_limit": {
        "push_H_max": 0.0246,
        "largest_cue_shortfall": 0.0,
        "cue_zone_depth_deg": 2.84,
        "power_slope_deviation": 0.250,
        "power_correlation_shortfall": 0.373,
    },
}


def bounds(experiment: str) -> dict:
    """MARGIN times the worst of the seeds, for each bounded quantity of an experiment."""
    return {name: MARGIN * worst for name, worst in WORST[experiment].items()}


# ------------------------------------------------------------------------------------- the measures

def power_balance(columns, data, spec) -> dict:
    """Eq. (10) gives f_i = -(dH/dq)ᵀ J_G⁻¹ n_i, and law (4) moves q by J_G⁻¹ (N λ + the primary task), so
    with the primary task at its goal Ḣ = (dH/dq) q̇ = -fᵀλ. Over the samples with H > 0 and no cue clipped at
    f_max: the least-squares slope through the origin of Ḣ (central differences of the recorded H) on -fᵀλ,
    and their correlation."""
    t = data[:, 0]
    H = column_block(columns, data, spec["H"])[:, 0]
    f, lam = column_block(columns, data, spec["f"]), column_block(columns, data, spec["lambda"])
    H_dot, power = np.gradient(H, t), -np.einsum("ni,ni->n", f, lam)
    rows = (H > 0.0) & np.all(np.abs(f) < float(spec.get("f_max", np.inf)) * (1.0 - 1e-12), axis=1)
    x, y = power[rows], H_dot[rows]
    if rows.sum() < 10 or not np.any(x) or not np.any(y):
        return {"samples": int(rows.sum()), "slope": float("nan"), "correlation": float("nan")}
    return {"samples": int(rows.sum()), "slope": float(x @ y / (x @ x)), "correlation": float(np.corrcoef(x, y)[0, 1])}


def _vector_parameter(unit, name: str, kind: str) -> np.ndarray:
    """A unit's vector parameter as the run had it: the scenario's value per element, else the unit's default."""
    start = project_spec(kind).variable(name).start
    return np.array([unit.values.get(f"{name}[{i}]", v) for i, v in enumerate(start, start=1)], dtype=float)


def cue_zones(scenario, columns, data, spec) -> dict:
    """Where the gripper arm went relative to the cue zones outside [q_min + q_th, q_max - q_th] (the ForceCues
    unit's limits) and to the cell's hard limits: the deepest entry into a zone [deg], the zones entered
    ("joint 3 lower"), the smallest margin to a hard limit [deg], the first time with H > 0 and the first
    time a hard clamp held a joint (None: never)."""
    cues, cell = scenario.units["cues"], scenario.units["cell"]
    q_min, q_max = _vector_parameter(cues, "q_min", "ForceCues"), _vector_parameter(cues, "q_max", "ForceCues")
    q_th = float(cues.values.get("q_th", project_spec("ForceCues").variable("q_th").start[0]))
    q = column_block(columns, data, "cell.q_G")
    below, above = np.maximum(q_min + q_th - q, 0.0), np.maximum(q - (q_max - q_th), 0.0)
    entered = [f"joint {j + 1} {side}" for side, depth in (("lower", below), ("upper", above))
               for j in range(q.shape[1]) if depth[:, j].max() > 0.0]
    t, H = data[:, 0], column_block(columns, data, spec["H"])[:, 0]
    clamped = column_block(columns, data, spec["limit"])[:, 0] > 0.5
    hard_min, hard_max = (_vector_parameter(cell, n, "SlaveCell") for n in ("q_min_G", "q_max_G"))
    return {"depth_deg": float(np.degrees(np.maximum(below, above).max())), "entered": entered,
            "hard_limit_margin_deg": float(np.degrees(np.minimum(q - hard_min, hard_max - q).min())),
            "first_cue_s": float(t[np.argmax(H > 0.0)]) if np.any(H > 0.0) else None,
            "first_clamp_s": float(t[np.argmax(clamped)]) if np.any(clamped) else None}


def timed_moves(columns, data, spec) -> dict:
    """The amplitudes of the timed approach (axis 1) and roll (axis 2) outside the pushes, measured, not read
    from the script: the approach as d at its start minus the smallest d [m], the roll as joint 6's largest
    turn [deg] (the roll moves joint 6 alone), and the device's peak |x_M| against the hand's target |x_d|."""
    t = data[:, 0]
    x_d, x_M = column_block(columns, data, spec["x_d"]), column_block(columns, data, "master.x_M")
    stage = column_block(columns, data, spec["push_stage"])[:, 0]
    d, q6 = column_block(columns, data, "gripper.d")[:, 0], column_block(columns, data, "cell.q_G")[:, 5]
    out = {}
    for axis, name in ((0, "approach"), (1, "roll")):
        rows = np.flatnonzero((np.abs(x_d[:, axis]) > 1e-3) & (stage == 0))
        if not rows.size:
            continue
        i0, i1 = rows[0], rows[-1] + 1
        out[f"{name}_t_s"] = [float(t[i0]), float(t[i1 - 1])]
        out[f"{name}_x_M_peak_m"] = float(np.abs(x_M[i0:i1, axis]).max())
        out[f"{name}_x_d_peak_m"] = float(np.abs(x_d[i0:i1, axis]).max())
        if axis == 0:
            out["approach_m"] = float(d[i0] - d[i0:i1].min())
        else:
            turn = np.degrees(q6[i0:i1] - q6[i0])
            out["roll_deg"] = float(turn[np.argmax(np.abs(turn))])
    return out


def measures(scenario, columns, data) -> dict:
    """The three measures above for a run of a scenario with a shared_control summary."""
    spec = scenario.summary["shared_control"]
    return {"power": power_balance(columns, data, spec), "zones": cue_zones(scenario, columns, data, spec),
            "moves": timed_moves(columns, data, spec)}


# ----------------------------------------------------------------------------------------- the claims

def _upper_bounds(values: dict, limits: dict, names) -> list[str]:
    return [f"{n} = {values.get(n, float('nan')):.3g} > {limits[n]:.3g}" for n in names
            if not values.get(n, np.inf) <= limits[n]]         # missing (nan) fails too


def convergence_violations(summary_claims: dict, limits: dict, k_G: float = 2.0, k_C: float = 2.0) -> list[str]:
    """Fig. 7(a)/(b): both tasks decay at first order with the rates k_G, k_C, and stay small until the
    first command."""
    bad = []
    for name, rate, k in (("task", summary_claims["task_decay_rate"], k_G),
                          ("image", summary_claims["image_decay_rate"], k_C)):
        if not abs(rate - k) <= limits["decay_rate_deviation"] * k:       # nan (no decay) fails too
            bad.append(f"{name} decay rate {rate:.3g} /s, expected {k} /s within {limits['decay_rate_deviation']:.0%}")
    return bad + _upper_bounds(summary_claims, limits, ("task_residual_max_deg", "image_residual_max"))


def commanding_violations(summary_claims: dict, limits: dict) -> list[str]:
    """While the operator commands: the primary task and the image error stay near their goals."""
    return _upper_bounds(summary_claims, limits, ("task_angle_max_deg", "task_angle_p95_deg", "image_error_max"))


def push_violations(summary_claims: dict, limits: dict) -> list[str]:
    """Sect. IV-A (``claims.push_violations``: from H = 0, raises H, ends on the cue, the cue opposes the
    command), and H stays below its bound, and the largest cue is the commanded axis' ("felt the largest
    resistant force opposing her/his commands")."""
    bad = claims.push_violations(summary_claims)
    for ph in summary_claims.get("phases", []):
        k = f"push {ph['push']} (axis {ph['axis']})"
        if not ph["H_max"] <= limits["push_H_max"]:
            bad.append(f"{k}: H max {ph['H_max']:.3g} > {limits['push_H_max']:.3g}")
        largest = ph.get("cue_largest_on_commanded_axis_fraction", 0.0)
        if not 1.0 - largest <= limits["largest_cue_shortfall"] + 1e-12:
            bad.append(f"{k}: the largest cue is the commanded axis' in {largest:.0%} of the samples")
    return bad


def letgo_violations(summary_claims: dict, limits: dict, expected: int = 2) -> list[str]:
    """Sect. IV-B: after each let-go (an Operator push's, or a scripted one named in the summary spec) H,
    > 0.03 when let go, falls below the bound's share of itself within 3 s."""
    falls = [ph for ph in summary_claims.get("phases", []) if "letgo_H_before" in ph] or \
        [{"push": k, "letgo_H_before": summary_claims[f"letgo{k}_H_before"],
          "letgo_H_ratio": summary_claims[f"letgo{k}_H_ratio"]} for k in range(1, 10) if f"letgo{k}_H_before" in summary_claims]
    bad = [] if len(falls) == expected else [f"{len(falls)} let-go phases, expected {expected}"]
    for ph in falls:
        if not ph["letgo_H_before"] > 0.03:
            bad.append(f"let-go {ph['push']}: H = {ph['letgo_H_before']:.3g} when let go (no cue zone)")
        if not ph["letgo_H_ratio"] <= limits["letgo_H_ratio"]:
            bad.append(f"let-go {ph['push']}: H(+3 s) / H = {ph['letgo_H_ratio']:.3g} > {limits['letgo_H_ratio']:.3g}")
    return bad


def power_balance_violations(power: dict, limits: dict) -> list[str]:
    """What eq. (10) is for: the cue is the rate at which the operator's λ raises H, Ḣ = -fᵀλ."""
    bad = []
    if not abs(power["slope"] - 1.0) <= limits["power_slope_deviation"]:
        bad.append(f"Ḣ = {power['slope']:.4g} (-fᵀλ): slope not within {limits['power_slope_deviation']:.3g} of 1")
    if not 1.0 - power["correlation"] <= limits["power_correlation_shortfall"]:
        bad.append(f"corr(Ḣ, -fᵀλ) = {power['correlation']:.5g} < 1 - {limits['power_correlation_shortfall']:.3g}")
    return bad


def cue_zone_violations(zones: dict, limits: dict) -> list[str]:
    """The cues stop the arm inside their zones, no deeper than the bound, and no hard clamp ever engages."""
    bad = []
    if not zones["depth_deg"] <= limits["cue_zone_depth_deg"]:
        bad.append(f"{zones['depth_deg']:.1f}° into a cue zone > {limits['cue_zone_depth_deg']:.3g}°")
    clamp, cue = zones["first_clamp_s"], zones["first_cue_s"]
    if clamp is not None:
        when = "before the first cue" if cue is None or cue > clamp else "after the first cue"
        bad.append(f"a hard joint clamp engaged at {clamp:.2f} s, {when} ({'none' if cue is None else f'{cue:.2f} s'})")
    return bad


def attenuation_violations(summary: dict, limits: dict) -> list[str]:
    """PSPM attenuates somewhere (``claims.attenuation_violations``) and delivers the cue but for the bound's share."""
    return claims.attenuation_violations(summary, delivered_at_least=1.0 - limits["cue_undelivered"])
