"""``telecosim new unit`` (orchestrator/front/scaffold.py): what it writes, and what it refuses without writing.
The skeleton built, tested and run in a scenario: tests/test_checklists.py."""
from __future__ import annotations

from pathlib import Path

import pytest

from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.front import cli
from telecosim.orchestrator.front.scaffold import ScaffoldError, new_unit, snake

ROOT = Path(__file__).resolve().parents[1]


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("kind, adapter, tests", [("native", "model.c", "native"), ("python", "unit.py", "python")])
def test_the_skeleton_is_a_valid_declaration_its_adapter_and_a_test(tmp_path, kind, adapter, tests):
    files = new_unit("GainStage", kind, "network", tmp_path)
    folder = tmp_path / "fmus" / "network" / "GainStage"
    assert files == [folder / "unit.yaml", folder / adapter, tmp_path / "tests" / "fmus" / tests / "test_gain_stage.py"]
    spec = load_spec(folder / "unit.yaml")
    assert (spec.name, spec.kind) == ("GainStage", kind)
    assert {s.name: s.causality for s in spec.scalars} == {"tau": "parameter", "u": "input", "y": "output"}
    assert 'project_spec("GainStage")' in files[-1].read_text(encoding="utf-8")


@pytest.mark.parametrize("name, why", [("9lag", "identifier"), ("la-g", "identifier"), ("Läg", "identifier"),
                                       ("class", "identifier"), ("", "identifier")])
def test_a_bad_name_is_refused(tmp_path, name, why):
    with pytest.raises(ScaffoldError, match=why):
        new_unit(name, "native", "robot_side", tmp_path)
    assert _files(tmp_path) == []


def test_a_taken_name_is_refused_whatever_its_case_role_or_kind_and_nothing_is_written(tmp_path):
    new_unit("Lag", "native", "operator_side", tmp_path)
    before = _files(tmp_path)
    for name, kind, role in (("Lag", "python", "robot_side"), ("LAG", "native", "network")):
        with pytest.raises(ScaffoldError, match="taken by .*operator_side/Lag/unit.yaml"):
            new_unit(name, kind, role, tmp_path)
    assert _files(tmp_path) == before


def test_an_existing_test_file_is_refused(tmp_path):
    test = tmp_path / "tests" / "fmus" / "python" / "test_lag.py"
    test.parent.mkdir(parents=True)
    test.write_text("# someone's\n", encoding="utf-8")
    with pytest.raises(ScaffoldError, match="test_lag.py exists"):
        new_unit("Lag", "python", "robot_side", tmp_path)
    assert _files(tmp_path) == [test]


def test_an_unknown_role_is_refused(tmp_path):
    with pytest.raises(ScaffoldError, match="--role 'cloud': expected one of operator_side, network, robot_side"):
        new_unit("Lag", "native", "cloud", tmp_path)


def test_the_cli_refuses_the_project_s_own_unit_names_with_exit_2(capsys):
    before = _files(ROOT / "fmus")
    assert cli.main(["new", "unit", "MasterDevice", "--native"]) == 2
    assert cli.main(["new", "unit", "2x", "--python"]) == 2
    err = capsys.readouterr().err
    assert "telecosim: error: unit name 'MasterDevice': taken by" in err and "'2x': expected an identifier" in err
    assert _files(ROOT / "fmus") == before
    with pytest.raises(SystemExit) as stop:                  # one of --native or --python, not both
        cli.main(["new", "unit", "Lag", "--native", "--python"])
    assert stop.value.code == 2


def test_snake_case_test_names():
    assert [snake(n) for n in ("Lag", "GainStage", "PSPM", "my_unit")] == ["lag", "gain_stage", "pspm", "my_unit"]


def test_the_scaffold_refuses_an_installed_package(monkeypatch):
    from telecosim.orchestrator.front import scaffold
    monkeypatch.setattr(scaffold.paths, "checkout_root", lambda: None)
    with pytest.raises(ScaffoldError, match="writes into a checkout"):
        new_unit("Lag", "native")
