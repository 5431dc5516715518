"""docs/experiments.md's Sect. IV claims table and per-push table, written from the runs of experiments 1 and 2
so that they cannot drift from what the runs give: each table lies between two marker lines
(``<!-- claims_table:NAME begin -->`` and ``... end -->``) and is replaced whole; the verdict of a claim is
its check's (``claim_bounds``) on both runs.

    python -m telecosim.orchestrator.post.claims_table RUN1 RUN2 [--write docs/experiments.md]

RUN1 and RUN2 are run folders of scenarios/experiment1.yaml and experiment2.yaml; without --write the tables
are printed. ``tests/experiments/test_experiments.py`` checks the committed tables against its own runs.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


from telecosim import paths
from telecosim.errors import BadInput
from telecosim.orchestrator.core.loading import load_scenario
from telecosim.orchestrator.core.recorder import METADATA_FILE, load_signals
from telecosim.orchestrator.post import claim_bounds as cb
from telecosim.orchestrator.post import claims
from telecosim.orchestrator.post.analysis import summarize

SECTIONS = ("claims", "per_push")
PUSH_NAMES = {(3, 1): "λ3+ (down)", (3, -1): "λ3− (up)", (4, 1): "λ4+ (sideways)", (4, -1): "λ4− (sideways)",
              (1, 1): "λ1+ (approach)", (1, -1): "λ1− (retreat)", (2, 1): "λ2+ (roll)", (2, -1): "λ2− (roll)",
              (0, 0): "all at once"}
CUE_FELT_N = 0.1      # a cue counts as "generated" on an axis when it exceeds this somewhere in the push


def marker(name: str, end: bool) -> str:
    return f"<!-- claims_table:{name} {'end' if end else 'begin'} -->"


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def _minus(x: float) -> str:
    return f"{x:.1f}".replace("-", "−")


def _yes(*violations) -> str:
    return "yes" if not any(violations) else "no"


def _claims_rows(runs: dict) -> list[tuple[str, str, str]]:
    """(the paper says, measured, verdict) per claim of Sect. IV, from the two runs."""
    (s1, m1), (s2, m2) = runs["experiment1"], runs["experiment2"]
    c1, c2 = s1["shared_control"], s2["shared_control"]
    b1, b2 = cb.bounds("experiment1"), cb.bounds("experiment2")
    p1, p2 = c1["phases"], c2["phases"]
    one_axis = [ph for ph in p1 if ph["axis"] > 0]
    multi = [ph for ph in p1 if ph["axis"] == 0]
    rows = [(
        "\"the gripper/camera controllers (4)–(6) are able to regulate s(t) and p(t) towards their desired values\" (IV-A)",
        f"from {c1['task_angle_start_deg']:.0f}° and {c1['image_error_start']:.3f} off their goals, tan(θ/2) decays at "
        f"{c1['task_decay_rate']:.2f} /s (k_G = 2) and \\|p − p_d\\| at {c1['image_decay_rate']:.2f} /s (k_C = 2), first "
        f"order over {c1['task_fit_window_s']:.1f} s down to the noise floor; residual before the first command "
        f"{c1['task_residual_max_deg']:.2f}° / {c1['image_residual_max']:.2g}; while commanding, max "
        f"{c1['task_angle_max_deg']:.2f}° / {c1['image_error_max']:.2g} (exp. 1), {c2['task_angle_max_deg']:.2f}° / "
        f"{c2['image_error_max']:.2g} (exp. 2)",
        _yes(cb.convergence_violations(c1, b1), cb.commanding_violations(c1, b1),
             cb.convergence_violations(c2, b2), cb.commanding_violations(c2, b2)))]
    z1, z2 = m1["zones"], m2["zones"]
    rows.append((
        "\"the force cues f_i were activated only when approaching a joint limit with a corresponding increase of H\"",
        f"H rises from 0 in each of the {len(p1)} pushes (exp. 1); the cue is the power that λ spends on H: "
        f"Ḣ = {m1['power']['slope']:.3f} · (−fᵀλ), correlation {m1['power']['correlation']:.4f} (exp. 1), "
        f"{m2['power']['slope']:.3f} and {m2['power']['correlation']:.4f} (exp. 2); the arm enters the cue zones of "
        f"{', '.join(z1['entered'])} at most {z1['depth_deg']:.1f}° deep and stays {z1['hard_limit_margin_deg']:.0f}° "
        f"off its hard limits (exp. 1; {z2['depth_deg']:.1f}° and {z2['hard_limit_margin_deg']:.0f}° in exp. 2)",
        _yes(cb.power_balance_violations(m1["power"], b1), cb.power_balance_violations(m2["power"], b2),
             cb.cue_zone_violations(z1, b1), cb.cue_zone_violations(z2, b2),
             [ph for ph in p1 + p2 if ph["H_start"] != 0.0])))
    felt = [sum(v > CUE_FELT_N for v in ph["cue_max_N"]) for ph in p1 + p2]
    rows.append((
        "\"force cues along multiple axes were generated when approaching a joint limit\"",
        f"in every push at least {min(felt)} cues exceed {CUE_FELT_N} N (per-push maxima below)",
        "yes" if min(felt) >= 2 else "no"))
    rows.append((
        "\"the direction of the main force cue … was always well correlated with the direction actuated by the "
        "human operator, who thus felt the largest resistant force opposing her/his commands\"",
        "while H > 0 in a push, the cue on the commanded axis opposes the command in "
        f"{', '.join(_pct(ph['cue_opposes_command_fraction']) for ph in one_axis)} of samples and is the largest in "
        f"{', '.join(_pct(ph['cue_largest_on_commanded_axis_fraction']) for ph in one_axis)} (exp. 1, the "
        f"{len(one_axis)} one-axis pushes), "
        f"{', '.join(_pct(ph['cue_opposes_command_fraction']) for ph in p2)} and "
        f"{', '.join(_pct(ph['cue_largest_on_commanded_axis_fraction']) for ph in p2)} (exp. 2); all at once: the cue "
        f"vector opposes the command vector in {', '.join(_pct(ph['cue_opposes_command_fraction']) for ph in multi)}, "
        "the largest cue resists its own axis' command in "
        f"{', '.join(_pct(ph['cue_largest_on_commanded_axis_fraction']) for ph in multi)}",
        _yes(cb.push_violations(c1, b1), cb.push_violations(c2, b2))))
    pushed = sorted({ph["axis"] for ph in one_axis if ph["t_hold_s"] is not None})
    moves = m1["moves"]
    rows.append((
        "\"the user commanded the n individual null-space motions until (intentionally) approaching the joint limits\"",
        f"{', '.join(PUSH_NAMES[(ph['axis'], ph['direction'])].split()[0] for ph in one_axis)} and the all-at-once push "
        f"end on the cue (hold at {_threshold(runs)} N); the other axes cannot reach a real limit in this cell and "
        f"are shown timed: an approach of {100 * moves['approach_m']:.0f} cm and a roll of {moves['roll_deg']:+.0f}° "
        "(table above)",
        "yes" if pushed == [1, 2, 3, 4] else "partly"))
    falls = [ph for ph in p2 if "letgo_H_before" in ph]
    rows.append((
        "\"as the operator stopped commanding … and passively followed the received cues, H(q(t)) could quickly "
        "decrease\" (IV-B)",
        "H 3 s after each let-go: " + " and ".join(f"{ph['letgo_H_before']:.3f} → {ph['letgo_H_after']:.0e}"
                                                   for ph in falls)
        + f" (ratio ≤ {max(ph['letgo_H_ratio'] for ph in falls):.0e})",
        _yes(cb.letgo_violations(c2, b2))))
    paper_pair = all(set(ph["letgo_cues_by_size"][:2]) == {1, 3} for ph in falls)
    rows.append((
        "\"good correspondence between the activated force feedback signals (mainly f1 and f3) and the actuated "
        "motion directions (mainly λ1 and λ3)\" during the let-go",
        ". ".join(f"Let-go {k} (after the {PUSH_NAMES[(ph['axis'], ph['direction'])].split()[0]} push): cues by mean "
                  f"size {', '.join(f'f{i}' for i in ph['letgo_cues_by_size'][:3])}; motions "
                  f"{', '.join(f'λ{i}' for i in ph['letgo_motions_by_size'][:3])}" for k, ph in enumerate(falls, 1))
        + ": the largest cue and the largest motion are on the pushed axis",
        "yes" if paper_pair else "partly (the paper's pair is f1 and f3)"))
    q1, q2 = s1["pspm"], s2["pspm"]
    a1, a2 = s1["passivity"], s2["passivity"]
    rows.append((
        "PSPM keeps the loop passive (Sect. III-C) and attenuates",
        f"margin ≥ {1e3 * a1['min_margin_J']:.2f} mJ (bound {_minus(a1['bound_J'])} J) in exp. 1, "
        f"{a2['min_margin_J']:.2f} J ({_minus(a2['bound_J'])} J) in exp. 2; PSPM attenuated in exp. 1: "
        f"{_pct(q1['attenuated_fraction'])} of the samples ({_pct(q1['attenuated_fraction_with_cue'])} of those with a "
        f"cue), smallest α {q1['min_scale']:.2f}, {100 * q1['cue_delivered_fraction']:.1f} % of the cue delivered; in "
        f"exp. 2: {100 * q2['attenuated_fraction']:.1f} % of the samples ({_pct(q2['attenuated_fraction_with_cue'])} "
        f"of those with a cue), smallest α {q2['min_scale']:.2f}, {100 * q2['cue_delivered_fraction']:.1f} % of the "
        "cue delivered",
        _yes(claims.passivity_violations(s1), claims.passivity_violations(s2),
             cb.attenuation_violations(s1, b1), cb.attenuation_violations(s2, b2))))
    return rows


def _on_axis_1(values: dict, name: str) -> float:
    """A parameter's value on axis 1 (the approach), whether the unit declares it per axis or as one number."""
    return float(values.get(f"{name}[1]", values.get(name)))


def _threshold(runs) -> str:
    return f"{runs['cue_threshold']:g}"


def _push_rows(name: str, summary: dict) -> list[str]:
    exp = name[-1]
    out = []
    for ph in summary["shared_control"]["phases"]:
        hold = f"{ph['t_hold_s']:.1f}" if ph["t_hold_s"] is not None else "—"
        letgo = (f"{ph['letgo_H_before']:.3f} → {ph['letgo_H_after']:.0e}; "
                 f"{', '.join(f'f{i}' for i in ph['letgo_cues_by_size'][:3])}; "
                 f"{', '.join(f'λ{i}' for i in ph['letgo_motions_by_size'][:3])}") if "letgo_H_before" in ph else "—"
        out.append(f"| {exp} | {ph['push']} | {PUSH_NAMES[(ph['axis'], ph['direction'])]} | {ph['t_start_s']:.1f} → "
                   f"{hold} → {ph['t_end_s']:.1f} | {ph['H_start']:.3g} / {ph['H_max']:.3f} | "
                   f"{_pct(ph['cue_largest_on_commanded_axis_fraction'])} | {_pct(ph['cue_opposes_command_fraction'])} | "
                   f"{', '.join(f'{v:.1f}' for v in ph['cue_max_N'])} | {letgo} |")
    return out


def _per_push(runs: dict) -> str:
    header = ["| exp. | push | commanded | t start → hold → end [s] | H start / max [J] | commanded cue largest | opposes "
              "| cue maxima \\|f1..f4\\| [N] | let-go: H before → +3 s; cues by size; motions by size |",
              "|---|---|---|---|---|---|---|---|---|"]
    rows = _push_rows("experiment1", runs["experiment1"][0]) + _push_rows("experiment2", runs["experiment2"][0])
    k_h, k_M = runs["K_h"], runs["K_M"]
    (s1, m1), (s2, _) = runs["experiment1"], runs["experiment2"]
    mv, c1, c2 = m1["moves"], s1["shared_control"], s2["shared_control"]
    d0 = f"{mv['approach_t_s'][0]:.0f}–{mv['approach_t_s'][1]:.0f} s"
    r0 = f"{mv['roll_t_s'][0]:.0f}–{mv['roll_t_s'][1]:.0f} s"
    text = (f"\nThe timed moves of experiment 1, measured: the approach ({d0}) brings the gripper "
            f"{100 * mv['approach_m']:.1f} cm closer to the object and back, the device peaking at "
            f"{100 * mv['approach_x_M_peak_m']:.1f} cm for the hand's {100 * mv['approach_x_d_peak_m']:.0f} cm (x_M ≈ "
            f"{mv['approach_x_M_peak_m'] / mv['approach_x_d_peak_m']:.1f} x_d: the stiff scripted hand, K_h = {k_h:g} N/m, "
            f"against the device's spring K_M = {k_M:g} N/m, K_h / (K_h + K_M) = {k_h / (k_h + k_M):.1f}); the roll ({r0}) turns joint 6 by {mv['roll_deg']:+.0f}° and back "
            f"(x_M {100 * mv['roll_x_M_peak_m']:.1f} cm for {100 * mv['roll_x_d_peak_m']:.0f} cm); both keep H = 0. "
            f"The device's 15 N force limit (`f_max`) was active {c1['cue_clip_time_s']:.2g} s in experiment 1 and "
            f"{c2['cue_clip_time_s']:.2g} s in experiment 2; the cell's hard joint clamps "
            f"{c1['joint_clamp_time_s']:.2g} s and {c2['joint_clamp_time_s']:.2g} s.")
    return "\n".join(header + rows) + "\n" + text


def sections(experiment1, experiment2) -> dict[str, str]:
    """The two tables from the runs, each (scenario, columns, data, summary)."""
    runs = {}
    for name, (scenario, columns, data, summary) in (("experiment1", experiment1), ("experiment2", experiment2)):
        runs[name] = (summary, cb.measures(scenario, columns, data))
    units = experiment1[0].units
    runs["cue_threshold"] = float(units["operator"].values["cue_threshold"])
    runs["K_h"], runs["K_M"] = (_on_axis_1(units[u].values, name) for u, name in (("operator", "K_h"), ("master", "K_M")))
    claims_rows = ["| the paper says | measured | |", "|---|---|---|"]
    claims_rows += [f"| {said} | {measured} | {verdict} |" for said, measured, verdict in _claims_rows(runs)]
    return {"claims": "\n".join(claims_rows), "per_push": _per_push(runs)}


def read_sections(doc: Path) -> dict[str, str]:
    """The text between each pair of markers in ``doc``; a missing or unpaired marker is an error naming it."""
    text = Path(doc).read_text(encoding="utf-8")
    out = {}
    for name in SECTIONS:
        begin, end = marker(name, False), marker(name, True)
        if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
            raise ValueError(f"{doc}: expected one '{begin}' line followed by one '{end}' line")
        out[name] = text[text.index(begin) + len(begin):text.index(end)].strip("\n")
    return out


def write_sections(doc: Path, new: dict[str, str]) -> None:
    """Replace the text between each pair of markers in ``doc`` by ``new``'s."""
    read_sections(doc)                                   # checks the markers first
    text = Path(doc).read_text(encoding="utf-8")
    for name, body in new.items():
        begin, end = marker(name, False), marker(name, True)
        head, rest = text.split(begin)
        text = head + begin + "\n" + body + "\n" + end + rest.split(end, 1)[1]
    Path(doc).write_text(text, encoding="utf-8")


def load_run(folder: Path):
    """(scenario, columns, data, summary) of a run folder; the scenario from the path its metadata names."""
    meta_path = Path(folder) / METADATA_FILE
    if not meta_path.is_file():
        raise FileNotFoundError(f"{folder}: not a run folder (no {METADATA_FILE})")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    path = Path(meta["scenario"])
    if not path.is_absolute() and not path.exists() and paths.checkout_root() is not None:
        path = paths.checkout_root() / path
    scenario = load_scenario(path, build=False)
    columns, data = load_signals(folder)
    return scenario, columns, data, summarize(scenario, columns, data)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m telecosim.orchestrator.post.claims_table", description=__doc__.split("\n\n")[0])
    parser.add_argument("experiment1", type=Path, help="run folder of scenarios/experiment1.yaml")
    parser.add_argument("experiment2", type=Path, help="run folder of scenarios/experiment2.yaml")
    parser.add_argument("--write", type=Path, help="the markdown file whose marked tables are replaced")
    args = parser.parse_args(argv)
    try:
        new = sections(load_run(args.experiment1), load_run(args.experiment2))
        if args.write:
            write_sections(args.write, new)
    except (FileNotFoundError, ValueError, BadInput) as e:   # a folder that is no run, a doc without markers
        print(f"claims_table: {e}", file=sys.stderr)
        return 2
    else:
        sys.stdout.write("\n\n".join(new[name] for name in SECTIONS) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
