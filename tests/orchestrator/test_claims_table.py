"""claims_table's marked sections: read and replaced whole, a bad marker named with the file. (That the committed
tables are the experiments' is tests/experiments/test_experiments.py::test_the_docs_claims_tables_are_these_runs.)"""
import pytest

from telecosim.orchestrator.post import claims_table


def doc_with(tmp_path, claims="| old |", per_push="| old push |"):
    text = ("# Doc\n\n" + claims_table.marker("claims", False) + "\n" + claims + "\n" + claims_table.marker("claims", True)
            + "\n\nbetween\n\n" + claims_table.marker("per_push", False) + "\n" + per_push + "\n"
            + claims_table.marker("per_push", True) + "\n\nafter\n")
    path = tmp_path / "doc.md"
    path.write_text(text, encoding="utf-8")
    return path


def test_sections_are_read_between_their_markers(tmp_path):
    assert claims_table.read_sections(doc_with(tmp_path)) == {"claims": "| old |", "per_push": "| old push |"}


def test_writing_replaces_only_the_marked_text(tmp_path):
    path = doc_with(tmp_path)
    claims_table.write_sections(path, {"claims": "| new |\n| rows |", "per_push": "| new push |"})
    assert claims_table.read_sections(path) == {"claims": "| new |\n| rows |", "per_push": "| new push |"}
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# Doc\n\n") and "\n\nbetween\n\n" in text and text.endswith("\n\nafter\n")
    claims_table.write_sections(path, {"claims": "| new |\n| rows |", "per_push": "| new push |"})
    assert path.read_text(encoding="utf-8") == text, "writing the same tables again changes nothing"


@pytest.mark.parametrize("damage", ["drop the end", "twice", "swapped"])
def test_a_bad_marker_is_an_error_naming_the_file_and_the_marker(tmp_path, damage):
    path = doc_with(tmp_path)
    text = path.read_text(encoding="utf-8")
    begin, end = claims_table.marker("claims", False), claims_table.marker("claims", True)
    text = {"drop the end": text.replace(end, ""), "twice": text + begin + "\n",
            "swapped": text.replace(begin, "@@").replace(end, begin).replace("@@", end)}[damage]
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=rf"{path.name}: expected one '{begin}' line followed by one '{end}' line"):
        claims_table.read_sections(path)
    with pytest.raises(ValueError):
        claims_table.write_sections(path, {"claims": "x", "per_push": "y"})
    assert path.read_text(encoding="utf-8") == text, "nothing is written when a marker is bad"
