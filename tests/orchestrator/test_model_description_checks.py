"""An FMI 3.0 FMU without the instantiationToken FMI requires is bad input at validate and run (exit 2,
naming the scenario's fmu: line and the file, nothing written), not an internal error at instantiation.
(The FMI 2.0 twin, no guid, and the DTD checks are cases of test_bad_fmus.py.)"""
import re
import zipfile
from pathlib import Path

import pytest

from telecosim.fmus.builder.native import build_native, native_specs
from telecosim.orchestrator.front.cli import main


@pytest.fixture(scope="module")
def pspm3(tmp_path_factory):
    spec = {s.name: s for s in native_specs()}["PSPM"]
    return build_native(spec, tmp_path_factory.mktemp("fmi3"), "0.1.0", "3.0")


def without_token(src: Path, dst: Path) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                data = re.sub(rb'\s+instantiationToken="[^"]*"', b"", data)
            zout.writestr(info, data)
    return dst


def scenario_with(tmp_path, fmu: Path) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(f"name: s\nduration: 0.01\nunits:\n  a:\n    step: 0.001\n    fmu: {fmu}\n", encoding="utf-8")
    return path


def test_an_fmi3_fmu_without_instantiation_token_is_refused(tmp_path, pspm3, capsys):
    bad = without_token(Path(pspm3), tmp_path / "PSPM.fmu")
    path = scenario_with(tmp_path, bad)
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "run"), "--quiet"]):
        assert main(command) == 2, command
        err = capsys.readouterr().err
        assert f"{path}:6: units.a.fmu" in err and f"{bad}: modelDescription.xml has no instantiationToken" in err
        assert "Traceback" not in err
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir()), "nothing written"


def test_the_fmi3_fmu_with_its_token_validates(tmp_path, pspm3):
    assert main(["validate", str(scenario_with(tmp_path, Path(pspm3)))]) == 0
