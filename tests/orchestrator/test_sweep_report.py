"""Sweep results that do not mislead (issue 19): every swept axis visible, worst case first, bounds marked.

All but the last test work on synthetic rows (no simulation)."""
import csv
import itertools
import math
from pathlib import Path

import pytest

from telecosim.orchestrator.post.sweep_report import (MAX_LINES, Metric, draw_heatmap, draw_lines, draw_scatter, label,
                                                      line_plan, parse_bound, parse_metrics, plot_plan, scatter_plan,
                                                      write_summary)
from telecosim.orchestrator.core.yamlsource import ScenarioError, load_yaml

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
MARGIN = "passivity.min_margin_J"
RESERVOIR = "passivity.final_reservoir_J"
BERN = [{"model": "bernoulli", "p": 0.0}, {"model": "bernoulli", "p": 0.3}]


def margin_of(point):
    """PSPM on: 0; off: negative, worse with delay (a made-up but shaped-like-the-real-thing response)."""
    if point["units.pspm.parameters.enabled"]:
        return 0.0
    return -0.01 - 0.05 * point["channels.downlink.delay"] - 0.001 * point.get("seed", 0)


def synthetic(axes, metrics=(MARGIN, RESERVOIR), mode="grid", fail=()):
    sweep = {"path": Path("/sweeps/demo.yaml"), "base": Path("/scenarios/haptic_loop.yaml"), "axes": axes,
             "mode": mode, "samples": 0, "seed": 0, "metrics": list(metrics), "duration": 1.0}
    rows = []
    for k, combo in enumerate(itertools.product(*axes.values())):
        point = dict(zip(axes, combo))
        row = {"run": k, "folder": f"run{k:04d}", **point, "completed": k not in fail, "wall_s": 0.1}
        if k in fail:
            row.update(error="ValueError: delay must be non-negative", summary={})
        else:
            row.update(error=None, summary={"passivity": {"min_margin_J": margin_of(point),
                                                          "final_reservoir_J": 0.05 + margin_of(point)}})
        rows.append(row)
    return sweep, rows


AXES = {"channels.downlink.delay": [0.0, 0.15, 0.5], "channels.downlink.jitter": [0.0],
        "channels.downlink.loss": BERN, "units.pspm.parameters.enabled": [True, False], "seed": [1, 2]}


def heat_axes(fig):
    return [ax for ax in fig.axes if ax.images]


# ---------------------------------------------------------------- every axis visible

def test_panels_cover_every_combination_of_the_swept_axes():
    sweep, rows = synthetic(AXES)
    (plan,) = plot_plan(sweep, rows, MARGIN)
    assert (plan.x, plan.y) == ("channels.downlink.delay", "channels.downlink.loss")
    assert plan.panel_axes == ["units.pspm.parameters.enabled", "seed"]
    seen = []
    for panel in plan.panels:
        for (i, j), cell in panel.cells.items():
            assert len(cell.runs) == 1                  # nothing folded by default
            seen.append((plan.xs[i], label(plan.ys[j]), *panel.fixed.values()))
    varied = [a for a in AXES if len(AXES[a]) > 1]
    expected = [(d, label(loss), on, seed) for d, loss, on, seed in itertools.product(*(AXES[a] for a in varied))]
    assert sorted(map(repr, seen)) == sorted(map(repr, expected))
    assert not plan.folded and "over" not in plan.title
    fig = draw_heatmap(plan, sweep)
    axs = heat_axes(fig)
    assert len(axs) == 4                                # pspm on/off x seed 1/2
    titles = [ax.get_title() for ax in axs]
    assert any("pspm.enabled = true, seed = 1" in t for t in titles)
    assert any("pspm.enabled = false, seed = 2" in t for t in titles)
    assert all(im.get_array().shape == (2, 3) for ax in axs for im in ax.images)
    assert "fixed: downlink.jitter = 0.0" in fig.get_suptitle()


def test_many_combinations_continue_in_more_figures_without_losing_one():
    axes = {"a": [1, 2], "b": [1, 2], "c": list(range(5)), "d": list(range(4))}
    sweep, rows = synthetic({**axes, "units.pspm.parameters.enabled": [False], "channels.downlink.delay": [0.1]})
    plans = plot_plan(sweep, rows, MARGIN)
    assert [p.file for p in plans] == ["sweep_passivity_min_margin_J.png", "sweep_passivity_min_margin_J_2.png"]
    fixed = [tuple(p.fixed.values()) for plan in plans for p in plan.panels]
    assert sorted(fixed) == sorted(itertools.product(axes["c"], axes["d"]))
    assert "figure 1 of 2" in plans[0].title


def test_one_varied_axis_and_none():
    sweep, rows = synthetic({"channels.downlink.delay": [0.0, 0.1], "units.pspm.parameters.enabled": [False]})
    (plan,) = plot_plan(sweep, rows, MARGIN)
    assert plan.y is None and len(plan.panels) == 1 and len(plan.panels[0].cells) == 2
    sweep, rows = synthetic({"channels.downlink.delay": [0.1], "units.pspm.parameters.enabled": [False]})
    (plan,) = plot_plan(sweep, rows, MARGIN)
    assert len(plan.panels[0].cells) == 1
    draw_heatmap(plan, sweep)


# ---------------------------------------------------------------- one numeric axis: lines

DELAY, ENABLED = "channels.downlink.delay", "units.pspm.parameters.enabled"


def test_one_numeric_axis_is_drawn_as_lines_one_per_combination_of_the_other_axes(tmp_path):
    sweep, rows = synthetic({DELAY: [0.5, 0.0, 0.15], ENABLED: [True, False], "variant": ["a", "b"]})
    plan = line_plan(sweep, rows, MARGIN)
    assert (plan.x, plan.xs, plan.line_axes) == (DELAY, [0.0, 0.15, 0.5], [ENABLED, "variant"])
    assert plan.labels == ["pspm.enabled = true, variant = a", "pspm.enabled = true, variant = b",
                           "pspm.enabled = false, variant = a", "pspm.enabled = false, variant = b"]
    for line in plan.lines:
        assert [c.value for c in line.cells] == [margin_of({DELAY: d, ENABLED: line.fixed[ENABLED]})
                                                 for d in plan.xs]
        assert all(len(c.runs) == 1 for c in line.cells)
    fig = draw_lines(plan, sweep)
    (ax,) = fig.axes
    assert [ln.get_label() for ln in ax.get_lines() if ln.get_gid() == "metric"] == plan.labels
    (crosses,) = [ln for ln in ax.get_lines() if ln.get_gid() == "violates"]
    assert len(crosses.get_xdata()) == 6                  # PSPM off, 3 delays x 2 variants
    assert "bound >= -1e-09: 6 of 12 runs violate (red x)" in fig.get_suptitle()
    unbounded = draw_lines(line_plan(sweep, rows, RESERVOIR), sweep).axes[0].get_lines()
    assert [ln.get_gid() for ln in unbounded] == ["metric"] * 4     # no bound, no violations: the lines alone
    write_summary(sweep, rows, tmp_path)
    assert (tmp_path / "sweep_passivity_min_margin_J.png").is_file()


def test_lines_only_for_one_numeric_axis_and_a_few_lines():
    two_numeric = {DELAY: [0.0, 0.5], ENABLED: [True, False], "seed": [1, 2]}
    sweep, rows = synthetic(two_numeric)
    assert line_plan(sweep, rows, MARGIN) is None         # heat maps
    plan = line_plan(sweep, rows, Metric(MARGIN, parse_bound(">= -1e-9"), aggregate=["seed"]))
    assert plan.x == DELAY and len(plan.lines) == 2       # seed folded: one numeric axis left
    assert all(len(c.runs) == 2 and c.value == min(metric_of(r) for r in c.runs) for ln in plan.lines for c in ln.cells)
    assert "each point: worst (min) over seed" in plan.title
    sweep, rows = synthetic({DELAY: [0.0, 0.5], ENABLED: [False], "variant": [f"v{k}" for k in range(MAX_LINES + 1)]})
    assert line_plan(sweep, rows, MARGIN) is None
    sweep, rows = synthetic({ENABLED: [True, False], "variant": ["a", "b"], DELAY: [0.1]})
    assert line_plan(sweep, rows, MARGIN) is None         # no numeric axis varies
    (plan,) = plot_plan(sweep, rows, MARGIN)
    assert (plan.x, plan.y) == (ENABLED, "variant")       # the variant is never x before another axis


def metric_of(row):
    return row["summary"]["passivity"]["min_margin_J"]


# ---------------------------------------------------------------- the worst case, not the mean

def test_folded_cells_show_the_worst_case_and_say_so():
    sweep, rows = synthetic(AXES)
    m = Metric(MARGIN, parse_bound(">= -1e-9"), aggregate=["seed"])
    (plan,) = plot_plan(sweep, rows, m)
    assert plan.panel_axes == ["units.pspm.parameters.enabled"] and len(plan.panels) == 2
    off = next(p for p in plan.panels if p.fixed["units.pspm.parameters.enabled"] is False)
    cell = off.cells[(2, 0)]                              # delay 0.5
    runs = [r["summary"]["passivity"]["min_margin_J"] for r in cell.runs]
    assert len(runs) == 2 and cell.value == min(runs) != sum(runs) / 2
    assert "worst (min) over seed" in plan.title
    # higher is worse: the max
    (plan,) = plot_plan(sweep, rows, Metric(MARGIN, worse="higher", aggregate=["seed"]))
    assert plan.panels[1].cells[(2, 0)].value == max(runs)
    assert "worst (max) over seed" in plan.title
    # the mean only when asked, and said
    (plan,) = plot_plan(sweep, rows, Metric(MARGIN, aggregate=["seed"], how="mean"))
    assert plan.panels[1].cells[(2, 0)].value == pytest.approx(sum(runs) / 2)
    assert "mean over seed" in plan.title


def test_a_value_listed_twice_is_folded_worst_first():
    sweep, rows = synthetic({"channels.downlink.delay": [0.0, 0.5], "units.pspm.parameters.enabled": [True, False],
                             "seed": [1, 1]})
    for r in rows:
        r["summary"]["passivity"]["min_margin_J"] -= 0.1 * r["run"]   # the two seed-1 rows differ
    (plan,) = plot_plan(sweep, rows, MARGIN)
    cell = plan.panels[0].cells[(0, 1)]
    assert len(cell.runs) == 2 and cell.value == min(r["summary"]["passivity"]["min_margin_J"] for r in cell.runs)
    assert "worst (min) over repeated values" in plan.title


# ---------------------------------------------------------------- bounds marked

def test_violations_are_marked_in_the_figure_and_in_summary_csv(tmp_path):
    sweep, rows = synthetic(AXES)
    (plan,) = plot_plan(sweep, rows, MARGIN)              # plain name: the analysis' bound >= -1e-9
    assert "bound >= -1e-09: 12 of 24 runs violate" in plan.title
    for panel in plan.panels:
        n_bad = sum(len(c.violating) for c in panel.cells.values())
        assert n_bad == (0 if panel.fixed["units.pspm.parameters.enabled"] else 6)
    fig = draw_heatmap(plan, sweep)
    for ax in heat_axes(fig):
        hatched = [p for p in ax.patches if p.get_hatch()]
        off = "pspm.enabled = false" in ax.get_title()
        assert len(hatched) == (6 if off else 0)
        assert ("6 of 6 violate" if off else "0 of 6 violate") in ax.get_title()
    write_summary(sweep, rows, tmp_path)
    table = list(csv.DictReader(open(tmp_path / "summary.csv", encoding="utf-8")))
    for r in table:
        bad = r["units.pspm.parameters.enabled"] == "false"
        assert r["violates"] == (f"{MARGIN} >= -1e-09" if bad else "")
    assert (tmp_path / "sweep_passivity_min_margin_J.png").is_file()


def test_failed_runs_are_neither_values_nor_violations(tmp_path):
    sweep, rows = synthetic({"channels.downlink.delay": [0.0, -1.0], "units.pspm.parameters.enabled": [False]},
                            fail={1})
    (plan,) = plot_plan(sweep, rows, MARGIN)
    cell = plan.panels[0].cells[(1, 0)]
    assert cell.failed and not cell.violating and math.isnan(cell.value)
    assert "1 run failed" in plan.title
    write_summary(sweep, rows, tmp_path)
    table = list(csv.DictReader(open(tmp_path / "summary.csv", encoding="utf-8")))
    assert [r["violates"] for r in table] == [f"{MARGIN} >= -1e-09", ""]


def test_random_sweeps_scatter_each_metric_against_each_sampled_axis(tmp_path):
    sweep, rows = synthetic({"channels.downlink.delay": [0.0, 0.15, 0.5], "channels.downlink.loss": BERN,
                             "units.pspm.parameters.enabled": [True, False]}, mode="random")
    plan = scatter_plan(sweep, rows, MARGIN)
    assert plan["axes"] == ["channels.downlink.delay", "channels.downlink.loss", "units.pspm.parameters.enabled"]
    fig = draw_scatter(plan, sweep)
    panels = [ax for ax in fig.axes if ax.lines]
    assert len(panels) == 3
    for ax in panels:
        bound_lines = [ln for ln in ax.lines if list(ln.get_ydata()) == [-1e-9, -1e-9]]
        assert bound_lines, "the bound line"
    assert "6 of 12 runs violate" in fig.get_suptitle()
    write_summary(sweep, rows, tmp_path)
    assert (tmp_path / "sweep_passivity_min_margin_J.png").is_file()


# ---------------------------------------------------------------- labels

def test_structured_values_get_short_labels_and_keep_the_full_value(tmp_path):
    assert label({"model": "bernoulli", "p": 0.3}) == "bernoulli p=0.3"
    assert label({"p_good_to_bad": 0.05, "model": "gilbert_elliott", "loss_bad": 1.0}) == \
        "gilbert_elliott loss_bad=1.0 p_good_to_bad=0.05"
    assert label(0.15) == "0.15" and label(True) == "true" and label([1.0, 5.0]) == "[1.0, 5.0]"
    sweep, rows = synthetic(AXES)
    write_summary(sweep, rows, tmp_path)
    table = list(csv.DictReader(open(tmp_path / "summary.csv", encoding="utf-8")))
    assert table[1]["channels.downlink.loss"] in ("bernoulli p=0.0", "bernoulli p=0.3")
    assert {r["channels.downlink.loss (value)"] for r in table} == \
        {'{"model": "bernoulli", "p": 0.0}', '{"model": "bernoulli", "p": 0.3}'}
    assert "channels.downlink.delay (value)" not in table[0]
    (plan,) = plot_plan(sweep, rows, MARGIN)
    fig = draw_heatmap(plan, sweep)
    assert [t.get_text() for t in heat_axes(fig)[0].get_yticklabels()] == ["bernoulli p=0.0", "bernoulli p=0.3"]


# ---------------------------------------------------------------- report.md

def test_report_says_what_ran_what_failed_and_how_to_rerun_the_worst(tmp_path):
    sweep, rows = synthetic({"channels.downlink.delay": [0.0, 0.15, 0.5, -1.0], "channels.downlink.loss": BERN,
                             "units.pspm.parameters.enabled": [True, False]}, fail={13})
    write_summary(sweep, rows, tmp_path)
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "runs: 16: 15 completed, 1 failed" in text
    assert "| `channels.downlink.loss` | bernoulli p=0.0, bernoulli p=0.3 | 2 |" in text
    assert "run0013" in text and "delay must be non-negative" in text
    worst = text.split("### `passivity.min_margin_J`")[1].split("###")[0]
    lines = [ln for ln in worst.splitlines() if ln.startswith("| run0")]
    assert len(lines) == 3
    assert lines[0].startswith("| run0009 |") or lines[0].startswith("| run0011 |")   # delay 0.5, PSPM off
    assert f"`telecosim run {(tmp_path / 'run0009' / 'scenario.yaml').resolve()}`" in worst
    assert "**6 of 15 runs violate**" in text
    assert "![sweep_passivity_min_margin_J.png](sweep_passivity_min_margin_J.png)" in text
    assert "![sweep_passivity_final_reservoir_J.png](sweep_passivity_final_reservoir_J.png)" in text


# ---------------------------------------------------------------- the sweep file's metric fields

def sweep_file(tmp_path, metrics):
    path = tmp_path / "s.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\n"
                    f"axes: {{seed: [1, 2], channels.downlink.delay: [0.0, 0.1]}}\nduration: 0.3\nmetrics:\n{metrics}", encoding="utf-8")
    return path


def test_metric_bounds_directions_and_aggregation_are_read_from_the_sweep_file(tmp_path):
    path = sweep_file(tmp_path, "  - passivity.final_reservoir_J\n  - passivity.min_margin_J\n"
                                "  - {name: passivity.final_work_J, bound: '<= 2.5', aggregate: {over: [seed]}}\n"
                                "  - {name: passivity.min_margin_J, worse: lower, aggregate: {over: seed, how: mean}}\n")
    plain_reservoir, plain_margin, work, mean_margin = parse_metrics(load_yaml(path), path)
    assert plain_reservoir == RESERVOIR and plain_reservoir.bound is None and plain_reservoir.worse == "lower"
    assert str(plain_margin.bound) == ">= -1e-09" and plain_margin.bound_from == "analysis default"
    assert work.bound.op == "<=" and work.bound.value == 2.5 and work.worse == "higher"
    assert work.aggregate == ("seed",) and work.how == "worst"
    assert mean_margin.how == "mean" and mean_margin.bound is not None
    assert all(isinstance(m, str) for m in (plain_reservoir, work))     # still a list of names


@pytest.mark.parametrize("metrics, line, field, words", [
    ("  - passivity\n", 5, "metrics[0]", "'analysis.key'"),
    ("  - {name: passivity.min_margin_J, bound: '=> 0'}\n", 5, "metrics[0].bound", ">= -1e-9"),
    ("  - passivity.final_work_J\n  - {name: passivity.min_margin_J, bound: '>= .nan'}\n", 6, "metrics[1].bound",
     "finite"),
    ("  - name: passivity.min_margin_J\n    worse: down\n", 6, "metrics[0].worse", "'lower' or 'higher'"),
    ("  - name: passivity.min_margin_J\n    bound: '>= 0'\n    worse: higher\n", 7, "metrics[0].worse",
     "'lower' for the bound"),
    ("  - {name: passivity.min_margin_J, limit: 0}\n", 5, "metrics[0].limit", "one of"),
    ("  - name: passivity.min_margin_J\n    aggregate: {over: [sed]}\n", 6, "metrics[0].aggregate.over",
     "axes of this sweep"),
    ("  - name: passivity.min_margin_J\n    aggregate:\n      over: [seed]\n      how: median\n", 8,
     "metrics[0].aggregate.how", "'worst' or 'mean'"),
    ("  - name: passivity.min_margin_J\n    aggregate: [seed]\n", 6, "metrics[0].aggregate", "a mapping"),
])
def test_bad_metric_fields_name_file_line_and_field(tmp_path, metrics, line, field, words):
    path = sweep_file(tmp_path, metrics)
    with pytest.raises(ScenarioError) as err:
        parse_metrics(load_yaml(path), path)
    assert err.value.line == line and err.value.field == field
    assert str(err.value).startswith(f"{path}:{line}: {field}: expected") and words in str(err.value)


# ---------------------------------------------------------------- end to end

def test_a_tiny_real_sweep_writes_summary_figures_and_report(tmp_path, project_fmus):
    from telecosim.orchestrator.front.sweep import main
    path = tmp_path / "tiny.yaml"
    path.write_text(f"scenario: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.3\naxes:\n"
                    "  channels.downlink.loss: [{model: bernoulli, p: 0.0}, {model: bernoulli, p: 0.3}]\n"
                    "  units.pspm.parameters.enabled: [true, false]\n"
                    "metrics: [passivity.min_margin_J]\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    for name in ("summary.csv", "report.md", "sweep_passivity_min_margin_J.png"):
        assert (out / name).is_file(), name
    table = list(csv.DictReader(open(out / "summary.csv", encoding="utf-8")))
    assert [r["channels.downlink.loss"] for r in table] == ["bernoulli p=0.0"] * 2 + ["bernoulli p=0.3"] * 2
    assert all(r["violates"] == "" for r in table if r["units.pspm.parameters.enabled"] == "true")
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "runs: 4: 4 completed, 0 failed" in report
    worst = report.split("### `passivity.min_margin_J`")[1]
    assert f"`telecosim run {(out / 'run0000').resolve()}" in worst or f"`telecosim run {out.resolve()}/run" in worst


def test_a_metric_listed_twice_gets_two_figures_and_one_column(tmp_path):
    sweep, rows = synthetic(AXES, metrics=[MARGIN, Metric(MARGIN, aggregate=["seed"]), MARGIN])
    write_summary(sweep, rows, tmp_path)
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "sweep_passivity_min_margin_J.png", "sweep_passivity_min_margin_J_over_seed.png",
        "sweep_passivity_min_margin_J_v2.png"]
    header = next(csv.reader(open(tmp_path / "summary.csv", encoding="utf-8")))
    assert header.count(MARGIN) == 1
