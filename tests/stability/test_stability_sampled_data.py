"""Property 3: Colgate–Schenkel's sampled-data condition b > K T / 2.

telecosim.orchestrator.post.stability_checks.sampled_data_warnings(scenario) warns about every MasterDevice whose spring
K_M at its step, or whose directly coupled Operator spring K_h at the operator's step, violates
it. Every shipped scenario passes; violating variants are warned about; and in the time domain a
2000 N/m wall sampled every 2 ms (KT/2 = 2 N·s/m) grows below the threshold and decays above it.
"""
import pytest
import yaml

from telecosim.orchestrator import campaign
from telecosim.orchestrator.post.stability_checks import layer_warnings, sampled_data_margins, sampled_data_warnings
from telecosim.orchestrator.front.runner import load_scenario

SHIPPED = sorted(campaign.SCENARIOS.glob("*.yaml")) + sorted(campaign.STABILITY.glob("*.yaml"))


def variant(tmp_path, base, over, name):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(campaign.compose(base, {"name": name, **over})), encoding="utf-8")
    return load_scenario(path)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(campaign.SCENARIOS)))
def test_every_shipped_scenario_passes(project_fmus, path):
    scenario = load_scenario(path)
    assert sampled_data_warnings(scenario) == []
    assert layer_warnings(scenario) == []
    rows = sampled_data_margins(scenario)
    assert rows, "every shipped scenario has a MasterDevice"
    assert all(r["margin"] > 0 or r["K"] == 0 for r in rows)


def test_a_stiff_device_spring_is_warned_about(project_fmus, tmp_path):
    """haptic_loop with K_M = 5000 N/m at 1 ms and B_M = 1 on axis 2 only: KT/2 = 2.5 > 1."""
    sc = variant(tmp_path, campaign.HAPTIC_BASE,
                 {"units": {"master": {"parameters": {"K_M": 5000.0, "B_M": [3.0, 1.0, 3.0, 3.0]}},
                            "pspm": {"parameters": {"K_M": 5000.0, "B_M": [3.0, 1.0, 3.0, 3.0]}}}}, "stiff")
    warnings = sampled_data_warnings(sc)
    assert len(warnings) == 1, warnings
    assert "unit 'master'" in warnings[0] and "K_M[2] = 5000" in warnings[0] and "2.5" in warnings[0], warnings


def test_a_sampled_wall_below_the_threshold_is_warned_about_and_grows(stability_work, tmp_path):
    grows = campaign.extend(campaign.STABILITY / "colgate_wall.yaml", {"units": {"master": {"parameters": {"B_M": 1.6}}}},
                            stability_work, "wall_violating")
    decays = campaign.extend(campaign.STABILITY / "colgate_wall.yaml", {}, stability_work, "wall_ok")
    warnings = sampled_data_warnings(grows.scenario)
    assert len(warnings) == 1 and "'wall'" in warnings[0] and "K T / 2 = 2 " in warnings[0], warnings
    assert sampled_data_warnings(decays.scenario) == []
    for run, sign in ((grows, 1), (decays, -1)):
        x, v = run.get1("master.x_M[1]"), run.get1("master.v_M[1]")
        energy = 0.5 * 0.3 * v ** 2 + 0.5 * 2000.0 * x ** 2
        rate = campaign.growth_rate(run.data[:, 0], energy, 0.2, 0.1)
        assert sign * rate > 0.5, (run.scenario.name, rate)
        # for ωT small the sampled spring acts as a damper −KT/2: energy rate ≈ −(b − KT/2)/M
        b = run.scenario.units["master"].values["B_M[1]"]
        assert abs(rate + (b - 2.0) / 0.3) < 0.25 * abs((b - 2.0) / 0.3), (b, rate)


@pytest.mark.slow
@pytest.mark.parametrize("ratio", [0.95, 1.05])
def test_the_wall_threshold_is_sharp(stability_work, ratio):
    """5 % on either side of b = KT/2 already decides growth or decay."""
    b = 2.0 * ratio
    run = campaign.extend(campaign.STABILITY / "colgate_wall.yaml", {"units": {"master": {"parameters": {"B_M": b}}}},
                          stability_work, f"wall_{int(ratio * 100)}")
    x, v = run.get1("master.x_M[1]"), run.get1("master.v_M[1]")
    energy = 0.5 * 0.3 * v ** 2 + 0.5 * 2000.0 * x ** 2
    assert (energy[-1] > energy[0]) == (ratio < 1), (ratio, energy[0], energy[-1])
    assert bool(sampled_data_warnings(run.scenario)) == (ratio < 1)


def test_pspm_parameter_mismatch_is_warned_about(project_fmus, tmp_path):
    sc = variant(tmp_path, campaign.HAPTIC_BASE, {"units": {"pspm": {"parameters": {"K_M": 60.0, "B_M": 2.5}}}}, "mismatch")
    warnings = layer_warnings(sc)
    assert any("K_M[1] = 60" in w for w in warnings) and any("B_M[1] = 2.5" in w for w in warnings), warnings
    assert all("unit 'pspm'" in w and "unit 'master'" in w and "the layer's passivity guarantee" in w
               for w in warnings), warnings
