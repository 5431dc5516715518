"""Every variant sees the same network: a link's random stream is named by its channel and its place on it
(network.link_stream), not by the unit that receives it, so renaming the passivity layer leaves every
delay and loss draw unchanged. ``network_seeding: link`` restores the seeding before issue 27."""
import re

import numpy as np
import pytest
import yaml

from telecosim.errors import ScenarioError
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.paths import scenario_file

HAPTIC = scenario_file("haptic_loop")


def haptic_loop(layer_name="pspm", duration=4.0, **top):
    """haptic_loop.yaml (150 ms ± 20 ms, Gilbert–Elliott loss) with its PSPM unit named ``layer_name``."""
    text = re.sub(r"\bpspm\b", layer_name, HAPTIC.read_text(encoding="utf-8"))
    return load_scenario({**yaml.safe_load(text), "duration": duration, **top}, origin=HAPTIC)


def network_of(run):
    """Per link: its totals, and its recorded counter and age columns (the names without the receiver)."""
    cols = {re.sub(r"^net\.(\w+)\.\w+\.", r"net.\1.", c): i for i, c in enumerate(run.columns) if c.startswith("net.")}
    return ({re.sub(r"^(\w+)\.\w+\.", r"\1.", name): stats for name, stats in run.summary["channels"].items()},
            {c: run.data[:, i] for c, i in cols.items()})


@pytest.mark.determinism
def test_renaming_the_layer_leaves_every_channel_draw_unchanged(project_fmus):
    stats_a, columns_a = network_of(run_in_memory(haptic_loop("pspm")))
    stats_b, columns_b = network_of(run_in_memory(haptic_loop("tdpa_like_layer")))
    assert stats_a == stats_b                       # sent, lost, delivered, reordered, in flight, max age
    assert stats_a["downlink.f"]["lost"] > 100      # the channel does lose packets: the comparison means something
    assert columns_a.keys() == columns_b.keys() == {"net.downlink.f.count", "net.downlink.f.age"}
    for name in columns_a:
        np.testing.assert_array_equal(columns_a[name], columns_b[name], err_msg=name)


@pytest.mark.determinism
def test_the_old_seeding_gives_the_old_draws_and_depends_on_the_name(project_fmus):
    """`network_seeding: link` reproduces the draws recorded before issue 27 (haptic_loop, 20 s: 1853 of 10000
    lost), and there a renamed receiver sees another network: the bug the channel seeding removes."""
    old = run_in_memory(haptic_loop("pspm", duration=20.0, network_seeding="link")).summary["channels"]
    assert old["downlink.pspm.f"] == {"sent": 10000, "lost": 1853, "delivered": 8071, "reordered": 0,
                                      "in_flight": 76, "max_age_s": 0.2}
    renamed = run_in_memory(haptic_loop("other", duration=20.0, network_seeding="link")).summary["channels"]
    assert renamed["downlink.other.f"]["lost"] != 1853


def test_links_sharing_a_channel_draw_from_streams_of_their_own():
    """Two links on one channel are told apart by their place on it (downlink#0, downlink#1)."""
    from telecosim.orchestrator.core.exchange import ExchangePlan
    scenario = load_scenario({**yaml.safe_load(HAPTIC.read_text(encoding="utf-8")), "duration": 0.1,
                              "connections": yaml.safe_load(HAPTIC.read_text(encoding="utf-8"))["connections"]
                              + [{"from": "master.x_M", "to": "operator.y_bar", "channel": "downlink"}]},
                             origin=HAPTIC)
    streams = {spec.name: spec.stream for spec in ExchangePlan(scenario).links}
    assert streams == {"downlink.operator.y_bar": "downlink#0", "downlink.pspm.f": "downlink#1"}


def test_an_unknown_seeding_is_refused_with_its_field():
    with pytest.raises(ScenarioError, match=r"network_seeding.*'channel' or 'link'"):
        haptic_loop(network_seeding="unit")
