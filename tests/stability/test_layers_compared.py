"""The layers compared (docs/stability.md, "Passivity layers compared"): both layers sweeps run from their files,
their tables are the ones the docs show (so the docs cannot drift from what the code gives), every layer holds
the bound with its check on, and the counterfactuals violate it where the docs say."""
import re
from pathlib import Path

import pytest

import telecosim
from telecosim.orchestrator.post import layers_table

ROOT = Path(__file__).resolve().parents[2]
SWEEPS = ("layers_position", "layers_haptic")


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory, project_fmus):
    out = tmp_path_factory.mktemp("layers")
    return {name: telecosim.sweep(ROOT / "scenarios" / "sweeps" / f"{name}.yaml", out / name, workers=2).folder
            for name in SWEEPS}


def documented(name: str) -> str:
    text = (ROOT / "docs" / "stability.md").read_text(encoding="utf-8")
    return re.search(rf"<!-- layers-table:{name} -->\n(.*?)\n<!-- /layers-table -->", text, re.S).group(1)


@pytest.mark.parametrize("name", SWEEPS)
def test_the_documented_tables_are_what_the_sweeps_give(sweeps, name):
    assert layers_table.table(sweeps[name]) == documented(name), \
        f"docs/stability.md is stale: python -m telecosim.orchestrator.post.layers_table {sweeps[name]}"


@pytest.mark.parametrize("name", SWEEPS)
def test_every_layer_holds_the_bound_with_its_check_on(sweeps, name):
    rows = layers_table.rows_of(sweeps[name] / "summary.csv")
    on = [r for r in rows if r[layers_table.CHECK_AXIS] == "true"]
    assert {r["variant"] for r in on} == {"pspm", "tdpa", "wave"}
    assert all(r["completed"] == "True" and float(r["passivity.min_margin_J"]) >= -1e-9 for r in on)


def test_the_counterfactuals_violate_where_the_loop_is_active(sweeps):
    """Position loop: the pass-through (PSPM removed, TDPA's controller off) violates at round trips past the
    delayed spring's 0.184 s, and only there; haptic loop: every layer's check off violates in every run."""
    rows = layers_table.rows_of(sweeps["layers_position"] / "summary.csv")
    for variant in ("pspm", "tdpa"):
        off = [r for r in rows if r["variant"] == variant and r[layers_table.CHECK_AXIS] == "false"]
        violated = {float(r["channels.uplink.delay"]) for r in off if float(r["passivity.min_margin_J"]) < -1e-9}
        assert violated == {0.3, 0.5}, (variant, violated)
    haptic = layers_table.rows_of(sweeps["layers_haptic"] / "summary.csv")
    assert all(float(r["passivity.min_margin_J"]) < -1e-3 for r in haptic if r[layers_table.CHECK_AXIS] == "false")
