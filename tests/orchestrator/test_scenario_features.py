"""Scenario features: extends (merging, errors in the right file), rates in Hz, unit seeds."""
from pathlib import Path

import pytest

from telecosim.orchestrator.core.resolve import resolve_scenario
from telecosim.orchestrator.core.scenario import parse_scenario
from telecosim.orchestrator.core.yamlsource import ScenarioError

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_extends_merges_mappings_and_replaces_the_rest(tmp_path, project_fmus):
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nname: child\nduration: 1.0\n"
                     "units:\n  pspm:\n    parameters: {E_init: 0.5}\n", encoding="utf-8")
    sc = resolve_scenario(parse_scenario(child))
    assert sc.name == "child" and sc.duration == 1.0
    assert sc.units["pspm"].values["E_init"] == 0.5           # overridden alone
    assert sc.units["pspm"].values["K_M[1]"] == 50.0          # the rest of the unit kept
    assert list(sc.units) == ["master", "pspm", "operator"]   # step order kept
    assert len(sc.files) == 2


def test_error_in_the_child_names_the_child_file(tmp_path):
    child = tmp_path / "child.yaml"
    child.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nchannels:\n  downlink: " + "{delay: -1.0}\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as e:
        parse_scenario(child)
    assert Path(e.value.file) == child and e.value.line == 3


def test_extends_cycle_is_an_error(tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n", encoding="utf-8")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="no cycle"):
        parse_scenario(tmp_path / "a.yaml")


def test_rate_in_hz_is_exact(tmp_path, project_fmus):
    sc = parse_scenario(SCENARIOS / "experiment1.yaml")
    assert sc.units["vision"].step_ticks * sc.base_step == pytest.approx(1 / 30, abs=1e-15)
    assert sc.units["master"].step_ticks == 3 and sc.units["cell"].step_ticks == 6   # base tick 1/3000 s


def test_unit_seed_defaults_from_the_scenario_seed(project_fmus):
    a = resolve_scenario(parse_scenario(SCENARIOS / "experiment1.yaml"))
    assert isinstance(a.units["vision"].values["seed"], int)
    b = parse_scenario(SCENARIOS / "experiment1.yaml")
    b.seed = a.seed + 1
    assert resolve_scenario(b).units["vision"].values["seed"] != a.units["vision"].values["seed"]
