"""Generated documentation is current."""
from fmus.docs import DOC_PATH, units_markdown


def test_units_doc_is_generated_from_the_declarations():
    assert DOC_PATH.read_text(encoding="utf-8") == units_markdown(), "run: python -m fmus.docs"


FORBIDDEN = ("../" + "shared", "DESIGN" + ".md")   # spelled apart, so that this file does not name them


def test_the_design_is_in_the_repository():
    """Users have no team folder: every design reference points at docs/design.md, which exists."""
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    assert (root / "docs" / "design.md").is_file()
    offenders = []
    for path in root.rglob("*"):
        if (path.suffix in {".py", ".md", ".yaml", ".c", ".h", ".toml"} and ".venv" not in path.parts
                and "build" not in path.parts and path.is_file()):
            text = path.read_text(encoding="utf-8", errors="replace")
            if any(word in text for word in FORBIDDEN):
                offenders.append(str(path.relative_to(root)))
    assert not offenders, offenders
