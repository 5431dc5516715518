"""What ``telecosim run`` prints at its end (orchestrator/post/report_text.py): short aligned tables, no reprs.

A 24 s experiment-2 variant with two pushes (the first held against the cue and let go, the second still on
its way when the run ends) runs once through the CLI; its printout is checked against its metadata.json,
which keeps the full records. A split run prints through the same printer; the rest of the rules (nested
mappings, lists of records, errors, a push of all axes) on a made-up run.
"""
from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.post.report_text import PUSH_HEADERS, WIDTH, summary_lines

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SHORT_PUSHES = """extends: {base}
name: short_pushes
duration: 24.0
units:
  vision: {{parameters: {{mode: 0, save_every: 0}}}}     # projected corners: fast
  operator:
    parameters: {{push_letgo: 2.0}}
    script:
      - {{t: 2.0, axis: 3, move: 0.04, duration: 1.0}}    # toward +X_G until the cue, hold, let go
      - {{t: 2.0, axis: 3, move: -0.04, duration: 1.0}}   # toward -X_G: not at the cue yet at 24 s
"""
REPRS = re.compile(r"\[\{|\{'|\['|\{\"")


def run_cli(argv) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(argv)
    return code, out.getvalue()


@pytest.fixture(scope="module")
def short_pushes(tmp_path_factory, project_fmus):
    folder = tmp_path_factory.mktemp("summary_report")
    scenario = folder / "short_pushes.yaml"
    scenario.write_text(SHORT_PUSHES.format(base=SCENARIOS / "experiment2.yaml"), encoding="utf-8")
    code, text = run_cli(["run", str(scenario), "--out", str(folder / "run"), "--quiet", "--no-plots", "--no-video"])
    assert code == 0, text
    meta = json.loads((folder / "run" / "metadata.json").read_text(encoding="utf-8"))
    return text.splitlines(), meta


def block(lines: list[str], title: str) -> list[str]:
    """The lines of one section: from its title (two spaces in) to the next title."""
    start = next(i for i, line in enumerate(lines) if line.startswith(f"  {title}"))
    end = next((i for i in range(start + 1, len(lines)) if not lines[i].startswith("    ")), len(lines))
    return lines[start + 1:end]


def test_the_printout_is_short_tables_without_reprs(short_pushes):
    lines, meta = short_pushes
    assert re.fullmatch(r"short_pushes: completed — 24\.000 s simulated in [\d.]+ s wall "
                        r"\(real-time factor [\d.]+\)", lines[0]), lines[0]
    assert max(map(len, lines)) <= WIDTH, max(lines, key=len)
    assert not [line for line in lines if REPRS.search(line)]
    assert len(lines) < 40, "\n".join(lines)
    assert [line.split()[0] for line in lines if line.startswith("  ") and not line.startswith("   ")] == [
        "links", "pushes", "pspm", "passivity", "shared_control", "results:"]


def test_links_table(short_pushes):
    lines, meta = short_pushes
    head, *rows = block(lines, "links")
    assert head.split() == ["link", "sent", "delivered", "lost", "reordered", "max", "age", "ms"]
    assert [row.split() for row in rows] == [
        [name, str(st["sent"]), str(st["delivered"]), str(st["lost"]), str(st["reordered"]),
         f"{st['max_age_s'] * 1e3:.1f}"] for name, st in meta["channels"].items()]


def test_one_row_per_push_from_the_records(short_pushes):
    lines, meta = short_pushes
    phases = meta["summary"]["shared_control"]["phases"]
    head, *rows = block(lines, "pushes")
    assert re.split(r"\s{2,}", head.strip()) == PUSH_HEADERS
    cells = [row.split() for row in rows]
    assert len(cells) == len(phases) == 2
    first, second = phases
    cue = first["cue_max_N"]
    assert cells[0] == ["1", "3", "+1", "2.00", f"{first['t_end_s']:.2f}", f"{first['H_end']:.4g}",
                        f"{max(cue):.4g}", str(cue.index(max(cue)) + 1),
                        f"{100 * first['cue_opposes_command_fraction']:.1f}%", f"{first['letgo_t_s']:.2f}",
                        f"{first['letgo_H_ratio']:.4g}"]
    assert cells[0][7] == "3" and cells[0][8] == "100.0%", "the largest cue is on the pushed axis and opposes it"
    assert cells[1][:5] == ["2", "3", "-1", f"{second['t_start_s']:.2f}", "24.00"]
    assert cells[1][6:] == ["-"] * 5, "no cue felt yet, no let-go"


def test_pspm_and_passivity_tables(short_pushes):
    lines, meta = short_pushes
    pspm, passivity = meta["summary"]["pspm"], meta["summary"]["passivity"]
    head, row = block(lines, "pspm")
    assert re.split(r"\s{2,}", head.strip()) == ["attenuated", "with cue", "min scale", "cue delivered",
                                                 "max |y - y_bar|", "reservoir min J", "reservoir final J"]
    share = lambda key: f"{100 * pspm[key]:.1f}%"
    digits = lambda key: f"{pspm[key]:.4g}"
    assert row.split() == [share("attenuated_fraction"), share("attenuated_fraction_with_cue"), digits("min_scale"),
                           share("cue_delivered_fraction"), digits("max_abs_y_minus_y_bar"),
                           digits("reservoir_min_J"), digits("reservoir_final_J")]
    head, row = block(lines, "passivity")
    assert re.split(r"\s{2,}", head.strip()) == ["bound J", "min margin J", "at s", "final work J",
                                                 "final E_L J", "holds"]
    assert row.split()[:2] == [f"{passivity['bound_J']:.4g}", f"{passivity['min_margin_J']:.4g}"]
    assert row.split()[-1] == "yes" and passivity["holds"] is True


def test_other_numbers_are_name_value_cells_of_four_digits(short_pushes):
    lines, meta = short_pushes
    claims = meta["summary"]["shared_control"]
    cells = dict(re.findall(r"(\w+) += (\S+)", "\n".join(block(lines, "shared_control"))))
    assert set(cells) == set(claims) - {"phases"}
    assert cells["task_angle_max_deg"] == f"{claims['task_angle_max_deg']:.4g}"
    assert cells["pushes"] == "2" and cells["samples_H_zero"] == str(claims["samples_H_zero"])


def test_metadata_keeps_the_full_records(short_pushes):
    lines, meta = short_pushes
    first = meta["summary"]["shared_control"]["phases"][0]
    assert {"H_start", "H_max", "t_hold_s", "samples_with_cue", "cue_max_N", "letgo_mean_abs_cue_N",
            "letgo_cues_by_size", "letgo_mean_abs_lambda", "letgo_motions_by_size"} <= set(first)
    assert len(first["cue_max_N"]) == 4 and isinstance(first["cue_max_N"][0], float), "the floats, unrounded"


def test_a_split_run_prints_through_the_same_printer(tmp_path, project_fmus):
    short = tmp_path / "short.yaml"
    short.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.5\n", encoding="utf-8")
    from telecosim.orchestrator.split.__main__ import main as split_main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert split_main(["run", str(short), "--out", str(tmp_path / "run"), "--quiet", "--no-plots"]) == 0
    lines = out.getvalue().splitlines()
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text(encoding="utf-8"))
    assert lines[0].startswith("haptic_loop (split): completed")
    assert lines[1:3] == ["  side operator: master, pspm, operator", "  side robot: (scripted inputs only)"]
    head, *rows = block(lines, "transport (UDP)")
    assert head.split() == ["link", "lost", "reordered", "late", "latency", "p99", "ms"]
    assert [row.split()[0] for row in rows] == list(meta["split"]["network"])
    assert lines == summary_lines("haptic_loop", tmp_path / "run", meta)


MADE_UP = {
    "completed": False, "error": "unit 'cell' failed at t = 3.2 s: " + "a long reason " * 12,
    "simulated_time_s": 3.2, "wall_time_s": 1.5, "real_time_factor": 2.13,
    "native_loop": {"used": False, "reason": "link 'uplink': loss model 'periodic' is not in group_loop.c"},
    "channels": {"uplink": {"sent": 10, "delivered": 9, "lost": 1, "reordered": 0, "max_age_s": 0.0021}},
    "summary": {
        "shared_control": {"task_angle_max_deg": 0.1234567, "phases": [
            {"push": 4, "axis": 0, "direction": 0, "directions": [1, -1, 1, 1], "t_start_s": 139.56,
             "t_end_s": 156.67, "H_end": 1.5e-7, "cue_max_N": [1.0, 2.0, 7.25, 3.0],
             "cue_opposes_command_fraction": 0.875}]},
        "passivity": {"error": "missing signal master.work_human"},
        "cue_terms": {"terms": ["joint_limits", "singularity"],
                      "H_term_max": {"joint_limits": 0.5, "singularity": 2e-5},
                      "sigma_min": 0.031234},
        "sweepish": {"cases": [{f"column_{k}": k * 1.23456 for k in range(14)}, {"column_0": None, "column_3": True}]},
    },
}


def test_the_rules_on_a_made_up_run():
    lines = summary_lines("made_up", "runs/made_up", MADE_UP)
    text = "\n".join(lines)
    assert max(map(len, lines)) <= WIDTH and not REPRS.search(text), text
    assert lines[0].startswith("made_up: INCOMPLETE — 3.200 s simulated")
    assert "  native loop not used: link 'uplink': loss model 'periodic' is not in group_loop.c" in lines
    assert lines[2].startswith("    ") and "a long reason" in lines[2], "a long error wraps, indented"
    push = block(lines, "pushes")[1].split()
    assert push == ["4", "all", "+-++", "139.56", "156.67", "1.5e-07", "7.25", "3", "87.5%", "-", "-"]
    assert "  passivity: not computed: missing signal master.work_human" in lines
    assert "    terms = joint_limits singularity    sigma_min = 0.03123" in lines
    nested = lines[lines.index("    H_term_max:") + 1]
    assert nested.split() == ["joint_limits", "=", "0.5", "singularity", "=", "2e-05"]
    cases = block(lines, "sweepish")
    assert cases[0] == "    cases:" and cases[1].split()[:2] == ["column_0", "column_1"]
    second_part = [line for line in cases[1:] if line.split()[0] == "column_0"]
    assert len(second_part) == 2, "a table too wide for a line goes on in a second, the first column repeated"
    assert "column_13" in second_part[1] and cases[-1].split()[:2] == ["-", "-"]
