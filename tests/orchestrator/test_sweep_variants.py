"""Sweeps over whole-scenario variants (issue 27): `variants:` is an axis named `variant` whose values are
overlays merged onto the base by the scenario loader's own `extends:` (docs/sweeps_and_realtime.md).

Real runs of the haptic loop, 8 s each (the first 8 s are where PSPM off first breaks passivity: at 7 s
the margins of on and off are still both 0). The units the runs need are built by the sweep's own check of its
variants (validate_base), before any worker starts: no fixture builds the whole project."""
import csv
import textwrap
from pathlib import Path

import numpy as np
import pytest

import telecosim
from telecosim.orchestrator.core.yamlsource import ScenarioError
from telecosim.orchestrator.front.sweep import main, parse_sweep, run_points, run_sweep, validate_base
from telecosim.orchestrator.post.sweep_report import line_plan, draw_lines, metric_specs

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
BASE = SCENARIOS / "haptic_loop.yaml"
MARGIN = "passivity.min_margin_J"
OFF_OVERLAY = "units:\n  pspm:\n    parameters:\n      enabled: false\n"
LOSSLESS = "{channels: {downlink: {loss: !replace {model: bernoulli, p: 0.0}}}}"
DELAYS = [0.05, 0.5]


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def variant_sweep(tmp_path, variants: str, axes="axes: {channels.downlink.delay: [0.05, 0.5]}\n",
                  metrics="metrics: [passivity.min_margin_J, passivity.final_reservoir_J]\n") -> Path:
    """A sweep file in tmp/sweeps/ (so that a variant's relative path has to be taken from the sweep file)."""
    return write(tmp_path / "sweeps" / "s.yaml", f"scenario: {BASE}\nduration: 8.0\nvariants:\n"
                 + textwrap.indent(textwrap.dedent(variants), "  ") + axes + metrics)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """pspm (the base) x pspm_off (a file, relative to the sweep file) x lossless (inline, !replace) over two
    delays, run once on 2 workers."""
    tmp = tmp_path_factory.mktemp("variants")
    write(tmp / "layers" / "pspm_off.yaml", "# PSPM passes the set-position through\n" + OFF_OVERLAY)
    path = variant_sweep(tmp, f"pspm: {{}}\npspm_off: ../layers/pspm_off.yaml\nlossless: {LOSSLESS}\n")
    sweep = parse_sweep(path)
    validate_base(sweep)
    rows = run_sweep(sweep, tmp / "out", workers=2, log=lambda *_: None)
    return tmp, sweep, rows


def test_the_variant_axis_is_crossed_with_the_other_axes_and_names_the_runs(swept):
    tmp, sweep, rows = swept
    expected = [(v, d) for v in ("pspm", "pspm_off", "lossless") for d in DELAYS]
    assert [(p["variant"], p["channels.downlink.delay"]) for p in run_points(sweep)] == expected
    out = tmp / "out"
    table = list(csv.DictReader(open(out / "summary.csv", encoding="utf-8")))
    assert [(r["variant"], float(r["channels.downlink.delay"])) for r in table] == expected
    assert all(r["completed"] == "True" for r in table)
    folders = [f"run{k:04d}_{v}" for k, (v, _) in enumerate(expected)]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(folders)
    assert [r["folder"] for r in rows] == folders
    # the variant is a level of its own: scenario.yaml extends variant.yaml, which extends the base
    run = out / "run0002_pspm_off"
    assert "extends: variant.yaml" in (run / "scenario.yaml").read_text(encoding="utf-8")
    layer = (run / "variant.yaml").read_text(encoding="utf-8")
    assert f"extends: {BASE}" in layer and "enabled: false" in layer
    assert "!replace" in (out / "run0004_lossless" / "variant.yaml").read_text(encoding="utf-8")
    # PSPM off breaks passivity at both delays, the others at neither
    bad = {(r["variant"], float(r["channels.downlink.delay"])) for r in table if r["violates"]}
    assert bad == {("pspm_off", d) for d in DELAYS}


def test_each_run_is_bit_for_bit_the_variant_scenario_run_alone(swept, tmp_path):
    tmp, sweep, rows = swept
    overlays = {"pspm": "", "pspm_off": OFF_OVERLAY, "lossless": f"channels: {LOSSLESS[len('{channels: '):-1]}\n"}
    recordings = {}
    for row in rows:
        alone = write(tmp_path / f"{row['folder']}.yaml",
                      f"extends: {BASE}\nduration: 8.0\n{overlays[row['variant']]}")
        scenario = telecosim.load(alone, **{"channels.downlink.delay": row["channels.downlink.delay"]})
        mine = telecosim.run(scenario, tmp_path / "alone" / row["folder"], plots=False)
        swept_run = telecosim.open_run(tmp / "out" / row["folder"])
        assert swept_run.columns == mine.columns
        assert np.array_equal(swept_run.data, mine.data), row["folder"]
        assert swept_run.summary == mine.summary
        recordings[row["folder"]] = swept_run.data
    # and the variants are different runs: an overlay that was not applied would pass the comparison above only
    # if the standalone loader ignored it too
    assert not np.array_equal(recordings["run0000_pspm"], recordings["run0002_pspm_off"])
    assert not np.array_equal(recordings["run0000_pspm"], recordings["run0004_lossless"])


def test_a_one_axis_sweep_is_drawn_as_one_line_per_variant_with_the_bound_and_the_violations(swept):
    tmp, sweep, rows = swept
    assert (tmp / "out" / "sweep_passivity_min_margin_J.png").is_file()
    margin = metric_specs(sweep)[0]
    plan = line_plan(sweep, rows, margin)
    assert plan.x == "channels.downlink.delay" and plan.xs == DELAYS
    assert plan.labels == ["variant = pspm", "variant = pspm_off", "variant = lossless"]
    fig = draw_lines(plan, sweep)
    (ax,) = fig.axes
    drawn = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_gid() == "metric"}
    assert list(drawn) == plan.labels
    by_run = {(r["variant"], r["channels.downlink.delay"]): r["summary"]["passivity"]["min_margin_J"] for r in rows}
    for text, line in drawn.items():
        variant = text.split(" = ")[1]
        assert list(line.get_xdata()) == DELAYS
        assert list(line.get_ydata()) == [by_run[(variant, d)] for d in DELAYS]
    (bound,) = [ln for ln in ax.get_lines() if ln.get_gid() == "bound"]
    assert list(bound.get_ydata()) == [-1e-9, -1e-9]
    (crosses,) = [ln for ln in ax.get_lines() if ln.get_gid() == "violates"]
    assert sorted(crosses.get_ydata()) == sorted(by_run[("pspm_off", d)] for d in DELAYS)
    assert "2 of 6 runs violate" in fig.get_suptitle()


def test_the_report_puts_the_variants_side_by_side(swept):
    tmp, sweep, rows = swept
    report = (tmp / "out" / "report.md").read_text(encoding="utf-8")
    side = report.split("### Side by side")[1].split("\n## ")[0]
    header = next(ln for ln in side.splitlines() if ln.startswith("| metric |"))
    assert header == "| metric | pspm | pspm_off | lossless |"
    worst = next(ln for ln in side.splitlines() if ln.startswith(f"| `{MARGIN}`: worst"))
    cells = [c.strip() for c in worst.strip("|").split("|")][1:]
    for variant, cell in zip(("pspm", "pspm_off", "lossless"), cells):
        mine = [r for r in rows if r["variant"] == variant]
        low = min(mine, key=lambda r: r["summary"]["passivity"]["min_margin_J"])
        assert cell.startswith(f"{low['summary']['passivity']['min_margin_J']:.6g} at downlink.delay="), cell
        assert low["folder"] in cell
    assert "downlink.delay=0.5" in cells[1] and "(run0003_pspm_off)" in cells[1]   # PSPM off: worst at 0.5 s
    violated = next(ln for ln in side.splitlines() if ln.startswith(f"| `{MARGIN}` >= -1e-09: violated by"))
    assert "none of 2 | **2 of 2**: run0002_pspm_off, run0003_pspm_off | none of 2 |" in violated
    assert "| pspm_off | `" in report and "pspm_off.yaml` |" in report      # what each variant is
    assert "| pspm | the base as it is |" in report


def test_a_changed_variant_is_run_again(tmp_path, capsys):
    layer = write(tmp_path / "off.yaml", OFF_OVERLAY)
    path = write(tmp_path / "s.yaml", f"scenario: {BASE}\nduration: 0.2\nvariants: {{pspm: {{}}, pspm_off: off.yaml}}\n"
                 "metrics: [passivity.min_margin_J]\n")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["run0000_pspm", "run0001_pspm_off"]
    capsys.readouterr()
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "2 runs, 2 already done, 0 to run" in capsys.readouterr().out
    layer.write_text(OFF_OVERLAY + "      E_init: 0.01\n", encoding="utf-8")
    assert main([str(path), "--out", str(out), "--workers", "1"]) == 0
    said = capsys.readouterr().out
    assert "2 runs, 1 already done, 1 to run" in said and "run0001_pspm_off: what it ran differs" in said
    assert "E_init: 0.01" in (out / "run0001_pspm_off" / "variant.yaml").read_text(encoding="utf-8")


# ---------------------------------------------------------------- bad input: file, line, field, expectation

@pytest.mark.parametrize("variants, line, field, words", [
    ("tdpa: ../layers/tdpa.yaml\n", 4, "variants.tdpa", "an existing variant file (a path relative to the sweep"),
    ("a: {}\nb: 3\n", 5, "variants.b", "an overlay mapping of scenario fields ({} for the base as it is) or the path"),
    ("a: [1, 2]\n", 4, "variants.a", "an overlay mapping"),
    ("a:\n", 4, "variants.a", "an overlay mapping"),
    ("A: {}\na: {}\n", 5, "variants.a", "a name distinct from the other variants' (also ignoring case: 'A'"),
    ("a b: {}\n", 4, "variants.a b", "a variant name of at most 40 letters"),
    ("off: {}\n", 4, "variants.False", "quote the name"),
    ("a: {extends: ../x.yaml}\n", 4, "variants.a.extends", "no extends: a variant is merged onto the sweep's base"),
])
def test_bad_variants_name_the_sweep_file_the_field_and_what_was_expected(tmp_path, variants, line, field, words):
    path = variant_sweep(tmp_path, variants)
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert (err.value.file, err.value.line, err.value.field) == (path, line, field), str(err.value)
    assert words in str(err.value)


@pytest.mark.parametrize("value", ["{}", "[]", "[pspm.yaml]", "x.yaml"])
def test_an_empty_or_unnamed_list_of_variants_is_refused(tmp_path, value):
    path = write(tmp_path / "s.yaml", f"scenario: {BASE}\nvariants: {value}\naxes: {{seed: [1]}}\n")
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert (err.value.line, err.value.field) == (2, "variants")
    assert "a non-empty mapping of variant name -> overlay mapping or variant file" in str(err.value)


def test_duplicate_names_are_refused_where_they_are_written(tmp_path):
    path = variant_sweep(tmp_path, "a: {}\nb: {}\na: {}\n")
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert err.value.file == path and err.value.line == 6 and "duplicate key 'a'" in str(err.value)


def test_a_variant_file_is_read_as_data_only(tmp_path):
    """Nothing in a sweep or a variant file runs: a Python tag is a syntax error of the variant file."""
    marker = tmp_path / "ran"
    evil = write(tmp_path / "layers" / "evil.yaml", f"units: !!python/object/apply:os.system ['touch {marker}']\n")
    path = variant_sweep(tmp_path, "evil: ../layers/evil.yaml\n")
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert err.value.file == evil and err.value.field == "(syntax)" and not marker.exists()
    listing = write(tmp_path / "layers" / "list.yaml", "- units\n")
    path = variant_sweep(tmp_path, "l: ../layers/list.yaml\n")
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert err.value.file == listing and "a mapping of scenario fields (the overlay of variants.l" in str(err.value)


def test_an_axis_may_not_be_called_variant(tmp_path):
    path = variant_sweep(tmp_path, "a: {}\n", axes="axes: {variant: [1, 2]}\n")
    with pytest.raises(ScenarioError) as err:
        parse_sweep(path)
    assert err.value.field == "axes.variant" and "listed under `variants:`" in str(err.value)


def test_a_variant_that_breaks_the_scenario_or_drops_a_metric_is_bad_input_before_any_run(tmp_path, capsys):
    path = variant_sweep(tmp_path, "a: {}\nbad: {units: {pspm: {parameters: {K_M: soft}}}}\n")
    out = tmp_path / "out"
    assert main([str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:5: variants.bad: expected an overlay that makes a valid scenario of the base" in err, err
    assert "units.pspm.parameters.K_M" in err and not out.exists()
    path = variant_sweep(tmp_path, "a: {}\nblind: {summary: !replace {}}\n")
    assert main([str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "metrics[0]: expected a metric of variant 'blind''s analyses, but its summary: names none" in err, err
    assert not out.exists()
