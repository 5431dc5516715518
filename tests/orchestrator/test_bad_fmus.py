"""Bad FMU archives are bad input: `validate` exits 2 naming the unit's fmu: line and what is wrong (issue 13)."""
import stat
import textwrap
import zipfile
from pathlib import Path

import pytest

from telecosim.fmus.builder.native import build_native
from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.fmi import fmu_loader
from telecosim.orchestrator.front.cli import main

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    spec = load_spec(HERE.parent / "fixtures" / "units" / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


def rewrite(src: Path, dst: Path, change) -> Path:
    """Copy the archive entry by entry; change(name, data) -> (name, data) or None (dropped) or a list."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            out = change(info.filename, zin.read(info))
            for name, data in ([] if out is None else out if isinstance(out, list) else [out]):
                zout.writestr(name, data)
    return dst


def md_edit(old, new):
    def change(name, data):
        return name, data.replace(old, new) if name == "modelDescription.xml" else data
    return change


def symlink_entry(name, data):
    if name != "modelDescription.xml":
        return name, data
    link = zipfile.ZipInfo("link")
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    return [(name, data), (link, b"/etc/passwd")]


CASES = {
    "not a zip": (lambda src, dst: dst.write_bytes(b"not an archive at all" * 10), "not a zip archive"),
    "truncated": (lambda src, dst: dst.write_bytes(src.read_bytes()[:2000]), "not a zip archive"),
    "no modelDescription": (lambda src, dst: rewrite(src, dst, lambda n, d: None if n == "modelDescription.xml"
                                                     else (n, d)), "no modelDescription.xml"),
    "malformed XML": (lambda src, dst: rewrite(src, dst, md_edit(b"</fmiModelDescription>", b"")), "malformed"),
    "entity bomb": (lambda src, dst: rewrite(src, dst, md_edit(
        b'<fmiModelDescription', b'<!DOCTYPE x [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;">]><fmiModelDescription')),
        "DTD or entities"),
    "entity bomb after 4 KiB": (lambda src, dst: rewrite(src, dst, md_edit(   # the check once read 4 KiB only
        b'<fmiModelDescription', b'<!--' + b' ' * 5000 + b'--><!DOCTYPE x [<!ENTITY a "aaaa">]><fmiModelDescription')),
        "DTD or entities"),
    "no guid": (lambda src, dst: rewrite(src, dst, md_edit(b'guid="', b'nothing="')), "no guid"),
    "FMI 1.0": (lambda src, dst: rewrite(src, dst, md_edit(b'fmiVersion="2.0"', b'fmiVersion="1.0"')),
                "fmiVersion"),
    "FMI 4.0": (lambda src, dst: rewrite(src, dst, md_edit(b'fmiVersion="2.0"', b'fmiVersion="4.0"')),
                "fmiVersion"),
    "FMI 2.0 text as 3.0": (lambda src, dst: rewrite(src, dst, md_edit(b'fmiVersion="2.0"', b'fmiVersion="3.0"')),
                            "malformed"),
    "no fmiVersion": (lambda src, dst: rewrite(src, dst, md_edit(b'fmiVersion="2.0"', b'')), "fmiVersion"),
    "no binary": (lambda src, dst: rewrite(src, dst, lambda n, d: None if n.endswith(".so") else (n, d)),
                  "no binaries/linux64/Probe.so"),
    "not ELF": (lambda src, dst: rewrite(src, dst, lambda n, d: (n, b"#!/bin/sh\n" if n.endswith(".so") else d)),
                "not an ELF"),
    "identifier ../": (lambda src, dst: rewrite(src, dst, md_edit(b'modelIdentifier="Probe"',
                                                                  b'modelIdentifier="../../Probe"')),
                       "not a plain C identifier"),
    "entry ../": (lambda src, dst: rewrite(src, dst, lambda n, d: [(n, d), ("../evil.txt", b"x")]
                                           if n == "modelDescription.xml" else (n, d)), "escapes"),
    "absolute entry": (lambda src, dst: rewrite(src, dst, lambda n, d: [(n, d), ("/tmp/evil.txt", b"x")]
                                                if n == "modelDescription.xml" else (n, d)), "escapes"),
    "symlink entry": (lambda src, dst: rewrite(src, dst, symlink_entry), "symbolic link"),
}


def scenario_with(tmp_path, fmu: Path) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: s
        duration: 0.01
        units:
          a:
            step: 0.001
            fmu: {fmu}
        """), encoding="utf-8")
    return path


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_archive_is_bad_input_at_validate_and_run(tmp_path, probe_fmu, capsys, case):
    make, expected = CASES[case]
    bad = tmp_path / "bad.fmu"
    make(Path(probe_fmu), bad)
    path = scenario_with(tmp_path, bad)
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "run"), "--quiet"]):
        assert main(command) == 2, command
        err = capsys.readouterr().err
        assert f"{path}:6: units.a.fmu" in err and expected in err, err
        assert "Traceback" not in err
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir()), "nothing written"


def test_an_archive_that_inflates_too_far_is_refused(tmp_path, probe_fmu, capsys, monkeypatch):
    monkeypatch.setattr(fmu_loader, "MAX_INFLATED", 200_000)
    big = rewrite(Path(probe_fmu), tmp_path / "big.fmu",
                  lambda n, d: [(n, d), ("resources/zeros", bytes(300_000))] if n == "modelDescription.xml" else (n, d))
    assert main(["validate", str(scenario_with(tmp_path, big))]) == 2
    assert "more than the" in capsys.readouterr().err


def test_the_good_archive_passes(tmp_path, probe_fmu):
    assert main(["validate", str(scenario_with(tmp_path, Path(probe_fmu)))]) == 0
