"""Property 7 (orchestrator/campaign/properties/layers.py): every passivity layer holds the contract's bound on
the campaign's random haptic cases, and each one's energy check removed (the counterfactual) violates it on the
same cases — same draws of device, hand, cue and network, only the check differs."""
import pytest

from telecosim.orchestrator.campaign import Results
from telecosim.orchestrator.campaign.cases import haptic_case
from telecosim.orchestrator.campaign.properties import layers

SEEDS = (5, 6, 9)   # a bursty sine undelayed, a chirp over 1 s ± 0.4 s reordered, noise: every check is needed


@pytest.fixture(scope="module")
def results(project_fmus):
    res = Results()
    for seed in SEEDS:
        case = haptic_case(seed)
        for layer in layers.LAYERS:
            for enabled in (True, False):
                res.add("p7", layers.run_layer(case, layer, enabled))
    return res


@pytest.mark.parametrize("layer", sorted(layers.LAYERS))
def test_each_layer_holds_the_bound_and_without_its_check_it_does_not(results, layer):
    rows = {(r["seed"], r["check"]): r for r in results.rows["p7"] if r["layer"] == layer}
    for seed in SEEDS:
        on, off = rows[seed, "on"], rows[seed, "off"]
        assert on["completed"] and on["holds"], on
        assert not off["holds"] and off["min_margin_J"] < -1e-3, off
        assert (on["delay"], on["loss"]) == (off["delay"], off["loss"])     # the same case


def test_the_layers_see_the_same_case(results):
    """Device, hand, cue and network are the case's for every layer: only the layer differs."""
    by_seed = {}
    for r in results.rows["p7"]:
        by_seed.setdefault(r["seed"], set()).add((r["delay"], r["loss"], r["loss_model"]))
    assert all(len(draws) == 1 for draws in by_seed.values())


def test_the_summary_rows_and_report_name_every_layer(results, tmp_path):
    rows = layers.PROPERTY.rows(results)
    assert [r["property"] for r in rows] == [f"7 {p}" for layer in layers.LAYERS for p in
                                             (f"{layer} passive (its check on)", f"mutation {layer} check off caught")]
    assert all(r["passed"] == r["cases"] == len(SEEDS) for r in rows)
    files = layers.PROPERTY.figures(results, tmp_path)
    assert (tmp_path / files["p7"]).stat().st_size > 10_000
    report = "\n".join(layers.PROPERTY.report(results, files))
    assert all(f"| {layer} | on | {len(SEEDS)} | {len(SEEDS)} |" in report for layer in layers.LAYERS), report
