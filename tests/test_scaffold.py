"""``telecosim new unit`` (orchestrator/front/scaffold.py) and ``telecosim new channel-model``
(orchestrator/front/scaffold_channel.py): what they write, and what they refuse without writing. The skeletons
built, tested and run in a scenario: tests/test_checklists.py."""
from __future__ import annotations

from pathlib import Path

import pytest

from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.front import cli
from telecosim.orchestrator.front.scaffold import ScaffoldError, new_unit, snake
from telecosim.orchestrator.front.scaffold_channel import (CASES, CHANNEL_C, CHANNEL_YAML, GROUP_LOOP, NETWORK, catalogue,
                                                           new_channel_model)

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


# ---------------------------------------------------------------- telecosim new channel-model

CHANNEL_FILES = [NETWORK, GROUP_LOOP, CHANNEL_C, CHANNEL_YAML, CASES]


@pytest.fixture
def checkout_part(tmp_path) -> Path:
    """The five files the channel-model scaffold edits, copied from this checkout."""
    for name in CHANNEL_FILES:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes((ROOT / name).read_bytes())
    return tmp_path


def _texts(root: Path) -> dict:
    return {p.relative_to(root): p.read_bytes() for p in _files(root)}


def test_the_channel_model_goes_above_each_marker_with_the_next_code(checkout_part):
    code = max(catalogue(ROOT).values()) + 1
    files = new_channel_model("periodic", checkout_part)
    assert files == [checkout_part / n for n in CHANNEL_FILES] + [checkout_part / "tests/orchestrator/test_loss_periodic.py"]
    text = {n: (checkout_part / n).read_text(encoding="utf-8") for n in CHANNEL_FILES}
    assert catalogue(checkout_part)["periodic"] == code
    for name, inserted, marker in [
            (NETWORK, f'    LossKind("periodic", {code}, (LossParameter("p", "p", required=True),)),', "LOSS_KINDS entries"),
            (NETWORK, '        if loss.model == "periodic":', "Link._lost branches"),
            (NETWORK, '        if self.model == "periodic":', "stationary_loss branches"),
            (GROUP_LOOP, f"enum {{ LOSS_PERIODIC = {code} }};", "loss codes"),
            (GROUP_LOOP, "    if (what == 0 && code == LOSS_PERIODIC) return 1;", "group_implements codes"),
            (CASES, '    "periodic": lambda rng: {"p": rnd(rng.uniform(0.0, 0.5))},', "LOSS_PARAMETER_DRAWS entries")]:
        lines = text[name].splitlines()
        at = next(k for k, line in enumerate(lines) if f"telecosim new channel-model: {marker} above" in line)
        assert inserted in "\n".join(lines[at - 2:at]), (name, marker)
    assert f"v->loss_model <= {code}," in text[CHANNEL_C] and f"or {code} (periodic)\"" in text[CHANNEL_C]
    declared = {v.name: v for v in load_spec(checkout_part / CHANNEL_YAML).scalars}["loss_model"]
    assert declared.max == code and declared.description.endswith(f"{code} = periodic (p, evenly spaced)")
    assert 'NAME = "periodic"' in files[-1].read_text(encoding="utf-8")
    new_channel_model("burst_every", checkout_part)                  # a second one takes the code after
    assert catalogue(checkout_part)["burst_every"] == code + 1


@pytest.mark.parametrize("name, why", [("Periodic", "lowercase identifier"), ("2x", "lowercase identifier"),
                                       ("la-g", "lowercase identifier"), ("class", "lowercase identifier"),
                                       ("bernoulli", "taken by a loss model"), ("gilbert", "LOSS_GILBERT is taken")])
def test_a_bad_or_taken_channel_model_name_is_refused_and_nothing_written(checkout_part, name, why):
    before = _texts(checkout_part)
    with pytest.raises(ScaffoldError, match=why):
        new_channel_model(name, checkout_part)
    assert _texts(checkout_part) == before


def test_a_missing_marker_writes_no_file(checkout_part):
    """All or none: the last file edited lacks its marker, so the first ones are not written either."""
    cases = checkout_part / CASES
    cases.write_text(cases.read_text(encoding="utf-8").replace(
        "# telecosim new channel-model: LOSS_PARAMETER_DRAWS entries above this line", "#"), encoding="utf-8")
    before = _texts(checkout_part)
    with pytest.raises(ScaffoldError, match="cases.py: expected one marker line .*LOSS_PARAMETER_DRAWS entries.*found 0"):
        new_channel_model("periodic", checkout_part)
    assert _texts(checkout_part) == before


def test_an_existing_channel_model_test_is_refused(checkout_part):
    test = checkout_part / "tests" / "orchestrator" / "test_loss_periodic.py"
    test.parent.mkdir(parents=True)
    test.write_text("# someone's\n", encoding="utf-8")
    with pytest.raises(ScaffoldError, match="test_loss_periodic.py exists"):
        new_channel_model("periodic", checkout_part)


def test_the_cli_refuses_a_taken_channel_model_with_exit_2(capsys):
    before = {n: (ROOT / n).read_bytes() for n in CHANNEL_FILES}
    assert cli.main(["new", "channel-model", "gilbert_elliott"]) == 2
    assert "telecosim: error: channel model name 'gilbert_elliott': taken by a loss model" in capsys.readouterr().err
    assert {n: (ROOT / n).read_bytes() for n in CHANNEL_FILES} == before


def test_the_layer_skeleton_meets_the_contract_and_comes_with_its_variant_and_test(tmp_path):
    from telecosim.orchestrator.front.scaffold_layer import new_layer
    files = new_layer("HoldOrJump", tmp_path)
    folder = tmp_path / "fmus" / "operator_side" / "HoldOrJump"
    assert files == [folder / "unit.yaml", folder / "model.c",
                     tmp_path / "scenarios" / "stability" / "layers" / "hold_or_jump.yaml",
                     tmp_path / "tests" / "fmus" / "native" / "test_hold_or_jump.py"]
    assert load_spec(folder / "unit.yaml").implements == ("passivity_layer",)   # load_spec checks the contract
    assert "fmu: HoldOrJump" in files[2].read_text(encoding="utf-8")


def test_a_taken_layer_name_or_variant_is_refused_and_nothing_is_written(tmp_path):
    from telecosim.orchestrator.front.scaffold_layer import new_layer
    variant = tmp_path / "scenarios" / "stability" / "layers" / "hold_or_jump.yaml"
    variant.parent.mkdir(parents=True)
    variant.write_text("{}\n", encoding="utf-8")
    with pytest.raises(ScaffoldError, match="its variant"):
        new_layer("HoldOrJump", tmp_path)
    assert _files(tmp_path) == [variant]
    with pytest.raises(ScaffoldError, match="taken by"):
        new_layer("PSPM", ROOT)
