"""orchestrator/fmu_loader.safe_extract: into an empty folder the checks by name; into one that holds files
already, every destination resolved on disk, so that a link placed there cannot lead an entry out."""
from __future__ import annotations

import zipfile

import pytest

from telecosim.orchestrator.fmi.fmu_loader import UnsafeArchive, safe_extract


def archive(path, entries: dict[str, str]):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", "<x/>")
        for name, text in entries.items():
            zf.writestr(name, text)
    return path


def test_an_archive_extracts_whole_into_an_empty_or_absent_folder(tmp_path):
    fmu = archive(tmp_path / "a.fmu", {"resources/a/b.py": "B", "binaries/linux64/x.so": "X"})
    for target in (tmp_path / "absent", tmp_path / "empty"):
        if target.name == "empty":
            target.mkdir()
        root = safe_extract(fmu, target)
        assert (root / "resources" / "a" / "b.py").read_text(encoding="utf-8") == "B"
        assert (root / "binaries" / "linux64" / "x.so").read_text(encoding="utf-8") == "X"


@pytest.mark.parametrize("link", ["resources", "resources/victim.txt"])
def test_a_link_already_in_the_folder_cannot_lead_an_entry_out(tmp_path, link):
    outside = tmp_path / "outside"
    outside.mkdir()
    victim = outside / "victim.txt"
    victim.write_text("untouched", encoding="utf-8")
    target = tmp_path / "target"
    (target / "resources").mkdir(parents=True)
    if link == "resources":
        (target / "resources").rmdir()
        (target / "resources").symlink_to(outside, target_is_directory=True)
    else:
        (target / link).symlink_to(victim)
    fmu = archive(tmp_path / "a.fmu", {"resources/victim.txt": "overwritten"})
    with pytest.raises(UnsafeArchive, match=r"entry 'resources/victim.txt' escapes the extraction folder"):
        safe_extract(fmu, target)
    assert victim.read_text(encoding="utf-8") == "untouched"
