"""A sweep's metrics are checked before any run against what the base scenario's analyses report: a misspelled
one (whose bound would "hold in all completed runs") is bad input naming the sweep file, the field and the known
metrics (exit 2, nothing written). The declared metric names are held against what the analyses return."""
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.post.analysis import ANALYSES
from telecosim.orchestrator.front.sweep import main
from telecosim.orchestrator.post.sweep_report import analysis_metrics

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def sweep_file(tmp_path, metrics: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(textwrap.dedent(f"""\
        scenario: {SCENARIOS / 'haptic_loop.yaml'}
        duration: 0.05
        axes:
          seed: [1]
        metrics:
        """) + textwrap.indent(textwrap.dedent(metrics), "  "), encoding="utf-8")
    return path


@pytest.mark.parametrize("metrics, line, field", [
    ('- {name: passivity.min_margn_J, bound: ">= 0"}\n', 6, "metrics[0].name"),
    ("- passivity.min_margin_J\n- pspm.min_scale\n", 7, "metrics[1]"),        # pspm: not an analysis of the base
])
def test_an_unknown_metric_is_bad_input_before_any_run(tmp_path, project_fmus, capsys, metrics, line, field):
    path = sweep_file(tmp_path, metrics)
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:{line}: {field}: expected a metric the base scenario's analyses report" in err, err
    assert "passivity.min_margin_J, passivity.min_margin_time_s" in err, "the known metrics are listed"
    assert not out.exists(), "nothing written"


# -- the declared names against the analyses' own output, on a recording that takes every branch

def recording(blocks: dict, n: int):
    """(columns, data) with 'time' (0..10 s) and each block's columns from blocks[label] = (n, k) array."""
    t = np.linspace(0.0, 10.0, n)
    columns, parts = ["time"], [t[:, None]]
    for label, values in blocks.items():
        values = np.asarray(values, dtype=float).reshape(n, -1)
        columns += [f"{label}[{i + 1}]" for i in range(values.shape[1])] if values.shape[1] > 1 else [label]
        parts.append(values)
    return t, columns, np.hstack(parts)


def shared_control_case(n=1001):
    t = np.linspace(0.0, 10.0, n)
    commanding = t >= 3.0
    x_d = np.zeros((n, 4))
    x_d[commanding, 0] = 0.01                               # one axis commanded: the near-limit claims
    H = np.where(commanding, 0.1, 0.0)
    decay = np.exp(-2.0 * t)
    stage = np.where((t >= 3.0) & (t < 6.0), 1.0, np.where((t >= 6.0) & (t < 7.0), 3.0, 0.0))
    blocks = {"c.q_WG": np.tile([1.0, 0, 0, 0], (n, 1)), "c.p_WG": np.zeros((n, 3)),
              "c.p_WO": np.column_stack([0.2 * decay, np.zeros(n), np.ones(n)]),
              "v.true_cam_p_G": np.column_stack([0.1 + 0.1 * decay, 0.1 * np.ones(n), np.ones(n)]),
              "v.true_cam_p_O": np.column_stack([-0.1 - 0.1 * decay, 0.1 * np.ones(n), np.ones(n)]),
              "o.x_d": x_d, "k.f": -50.0 * x_d, "k.H": H, "o.push_stage": stage, "o.push_index": np.ones(n),
              "o.push_axis": np.ones(n), "g.lambda": x_d, "c.limit": np.zeros(n)}
    _, columns, data = recording(blocks, n)
    roles = {"q_WG": "c.q_WG", "p_WG": "c.p_WG", "p_WO": "c.p_WO", "true_cam_p_G": "v.true_cam_p_G",
             "true_cam_p_O": "v.true_cam_p_O", "x_d": "o.x_d", "f": "k.f", "H": "k.H", "push_stage": "o.push_stage",
             "push_index": "o.push_index", "push_axis": "o.push_axis", "lambda": "g.lambda", "limit": "c.limit"}
    spec = {**roles, "p_d": [0.1, 0.1, -0.1, 0.1], "s_d": [0.0, 0.0, 1.0], "settle": 1.0, "converge_until": 1.0,
            "f_max": 15.0, "letgo": [6.0, 8.0]}
    return columns, data, spec


def other_cases():
    n = 50
    rng = np.random.default_rng(0)
    _, pc, pd = recording({"m.w": rng.random(n), "m.k": rng.random(n), "m.s": rng.random(n), "p.E": rng.random(n)}, n)
    _, sc, sd = recording({"p.y": rng.random((n, 4)), "p.y_bar": rng.random((n, 4)), "p.scale": rng.random(n),
                           "p.E": rng.random(n)}, n)
    _, cc, cd = recording({"c.q_G": np.zeros((3, 6)), "c.q_C": np.zeros((3, 6)), "k.H_terms": np.zeros((3, 4))}, 3)
    x = np.column_stack([np.linspace(0.0, 0.05, n), np.zeros((n, 3))])      # into a wall at 0.02 on axis 1
    _, tc, td = recording({"l.f": rng.random((n, 4)), "l.cue_rendered": rng.random((n, 4)), "m.x_M": x,
                           "e.x": x}, n)
    transparency = {"cue": "l.f", "cue_rendered": "l.cue_rendered", "x_M": "m.x_M", "x_remote": "e.x",
                    "wall_stiffness": 200.0, "wall_position": 0.02, "wall_axis": 1}
    return {"passivity": (pc, pd, ["m.w", "m.k", "m.s", "p.E"]), "pspm": (sc, sd, ["p.y", "p.y_bar", "p.scale", "p.E"]),
            "cue_terms": (cc, cd, {"q_G": "c.q_G", "q_C": "c.q_C", "H_terms": "k.H_terms"}),
            "transparency": (tc, td, transparency)}


def numbers(name, result) -> set:
    return {f"{name}.{k}" for k, v in result.items() if isinstance(v, (int, float, bool)) and not isinstance(v, str)}


@pytest.mark.parametrize("name", sorted(ANALYSES))
def test_the_declared_metrics_are_what_each_analysis_reports(name):
    columns, data, spec = shared_control_case() if name == "shared_control" else other_cases()[name]
    result = ANALYSES[name](columns, data, spec)
    assert "error" not in result
    assert numbers(name, result) == set(analysis_metrics(name, spec))
    assert all(not isinstance(v, float) or math.isfinite(v) or k.endswith("ratio") or "rate" in k
               for k, v in result.items())


def test_without_its_options_shared_control_reports_fewer_and_all_are_declared():
    columns, data, spec = shared_control_case()
    bare = {k: v for k, v in spec.items() if k not in ("push_stage", "f_max", "limit", "letgo")}
    result = ANALYSES["shared_control"](columns, data, bare)
    assert numbers("shared_control", result) <= set(analysis_metrics("shared_control", bare))
    assert "shared_control.cue_clip_fraction" not in analysis_metrics("shared_control", bare)
