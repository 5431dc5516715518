"""Generated documentation is current."""
from fmus.docs import DOC_PATH, units_markdown


def test_units_doc_is_generated_from_the_declarations():
    assert DOC_PATH.read_text() == units_markdown(), "run: python -m fmus.docs"
