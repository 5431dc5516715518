"""Scenario fields kept for older scenarios work and are warned about at validate and run (issue 25)."""
from telecosim.orchestrator.front.cli import main
from telecosim.paths import scenario_file


def test_vision_worker_thread_is_warned_about_at_validate_naming_its_line(tmp_path, capsys, project_fmus):
    scenario = tmp_path / "old.yaml"
    scenario.write_text(f"extends: {scenario_file('experiment1_delay100ms_loss10')}\nduration: 0.1\n"
                        "units:\n  vision:\n    parameters: {worker_thread: true}\n", encoding="utf-8")
    assert main(["validate", str(scenario)]) == 0
    out = capsys.readouterr().out
    assert f"warning: {scenario}:5: units.vision.parameters.worker_thread is deprecated: write worker: 1" in out


def test_a_scenario_without_deprecated_fields_hears_nothing_of_them(capsys, project_fmus):
    assert main(["validate", str(scenario_file("experiment1_delay100ms_loss10"))]) == 0
    assert "deprecated" not in capsys.readouterr().out
