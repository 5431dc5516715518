"""Unit specs are parsed with libyaml when PyYAML has it: the same documents, the same errors."""
import yaml
import pytest

from telecosim.fmus import spec


def test_every_shipped_spec_parses_the_same_with_both_loaders():
    paths = sorted(spec.UNITS_FILE.parent.rglob("unit.yaml"))
    assert len(paths) >= 10
    for path in paths:
        text = path.read_text(encoding="utf-8")
        assert spec._safe_load(text) == yaml.load(text, Loader=yaml.SafeLoader), path


def test_malformed_spec_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "Foo" / "unit.yaml"
    path.parent.mkdir()
    path.write_text("name: Foo\nkind: [\n", encoding="utf-8")
    with pytest.raises(spec.SpecError, match=r"(?s)Foo/unit\.yaml: malformed YAML:.*line 3"):
        spec.load_spec(path)


def test_a_tag_the_safe_loader_refuses_is_refused(tmp_path):
    path = tmp_path / "Foo" / "unit.yaml"
    path.parent.mkdir()
    path.write_text("name: !!python/object/apply:os.system ['true']\n", encoding="utf-8")
    with pytest.raises(spec.SpecError, match="malformed YAML"):
        spec.load_spec(path)
