"""``telecosim export``: every exported FMU validates, runs standalone and describes itself."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from telecosim.fmus.spec import all_specs
from telecosim.orchestrator.fmi import export as export_mod

ROOT = Path(__file__).resolve().parents[2]
UNITS = [s.name for s in all_specs()]
PYTHON_UNITS = [s.name for s in all_specs() if s.kind == "python"]


def test_every_unit_is_exported(exported):
    assert set(UNITS) <= set(exported)
    assert {"MasterDevice", "PSPM", "Operator", "NetworkChannel", "PassivityObserver", "SlaveCell"} <= set(UNITS)


@pytest.mark.parametrize("name", UNITS)
def test_exported_fmu_validates(exported, name):
    assert validate_fmu(str(exported[name])) == []


@pytest.mark.parametrize("name", UNITS)
def test_exported_fmu_runs_standalone_with_its_default_experiment(exported, name):
    md = read_model_description(str(exported[name]))
    result = simulate_fmu(str(exported[name]))
    assert result["time"][-1] == pytest.approx(float(md.defaultExperiment.stopTime))
    assert len(result) > 100


@pytest.mark.parametrize("name", UNITS)
def test_exported_fmu_describes_itself(exported, name):
    md = read_model_description(str(exported[name]))
    assert md.description and md.author and md.version and md.license == "BSD-3-Clause"
    de = md.defaultExperiment
    assert float(de.startTime) == 0.0 and float(de.stopTime) > 0 and float(de.stepSize) > 0
    assert all(v.unit for v in md.modelVariables if v.type == "Real")
    assert {u.name for u in md.unitDefinitions} >= {v.unit for v in md.modelVariables if v.type == "Real"}
    with zipfile.ZipFile(exported[name]) as zf:
        names = set(zf.namelist())
        doc = zf.read("documentation/index.html").decode()
        env = zf.read("resources/python_env.txt").decode() if "resources/python_env.txt" in names else None
    assert "Using this FMU in another tool" in doc and md.guid in doc and "BSD-3-Clause" in doc
    assert doc.count("</body>") == 1
    if name in PYTHON_UNITS:
        assert "Requirements (Python-backed)" in doc and "numpy" in doc and "TELECOSIM_LIBPYTHON" in doc
        lines = dict(line.split("=", 1) for line in env.splitlines() if line and not line.startswith("#"))
        assert lines["executable"] and "home" in lines
        assert "libpython" in lines, "this machine's Python has a shared libpython"
    else:
        assert env is None and "Native C" in doc


def test_requirements_follow_the_imports():
    specs = {s.name: s for s in all_specs()}
    req = {name: export_mod.unit_requirements(specs[name]) for name in PYTHON_UNITS}
    assert req["PassivityObserver"] == ["numpy", "PyYAML"]
    assert "pin" in req["SlaveCell"] and "dartpy" in req["SlaveCell"]
    assert "opencv-python-headless" in req["Vision"]
    for name in ("GripperController", "CameraController", "ForceCues"):
        assert "pin" in req[name] and "opencv-python-headless" not in req[name]


def test_python_env_names_this_interpreter():
    import sys
    text = export_mod.python_env_text()
    assert f"executable={sys.executable}" in text
    lib = export_mod.libpython_path()
    if lib is not None:
        assert f"libpython={lib}" in text and lib.is_file()


def test_cli_with_scenario_and_network_fmus(tmp_path, capsys):
    out = tmp_path / "out"
    scenario = str(ROOT / "scenarios" / "haptic_loop.yaml")
    code = export_mod.main(["PassivityObserver", "--out", str(out), "--scenario", scenario, "--network-fmus"])
    assert code == 0, capsys.readouterr().err
    files = sorted(p.name for p in out.iterdir())
    assert files == ["PassivityObserver.fmu", "README.txt", "fmi3", "haptic_loop.ssp"]   # no channel on a unit link
    assert [p.name for p in (out / "fmi3").iterdir()] == ["PassivityObserver.fmu"]
    readme = (out / "README.txt").read_text(encoding="utf-8")
    for words in ("SSP 1.0", "per-unit communication steps", "exchange order", "scripted input pspm.f",
                  "NetworkChannel", "not numpy's", "Python-backed: needs Python 3.11 with numpy, PyYAML",
                  "parameter set named 'initialValues'"):
        assert words in readme, words


def test_cli_scenario_units_by_default(tmp_path, capsys, monkeypatch):
    import yaml
    doc = yaml.safe_load((ROOT / "scenarios" / "haptic_loop.yaml").read_text(encoding="utf-8"))
    doc["connections"].append({"from": "operator.tau_h", "to": "pspm.f", "channel": "downlink",
                               "counter": "pspm.packet_count"})
    doc.pop("inputs")
    scen = tmp_path / "s.yaml"
    scen.write_text(yaml.safe_dump(doc), encoding="utf-8")
    out = tmp_path / "out"
    assert export_mod.main(["--out", str(out), "--scenario", str(scen), "--network-fmus", "--ssv-files"]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["MasterDevice.fmu", "NetworkChannel.fmu", "Operator.fmu", "PSPM.fmu", "README.txt",
                     "fmi3", "haptic_loop.ssp"]
    assert sorted(p.name for p in (out / "fmi3").iterdir()) == ["MasterDevice.fmu", "NetworkChannel.fmu",
                                                                 "Operator.fmu", "PSPM.fmu"]
    with zipfile.ZipFile(out / "haptic_loop.ssp") as zf:
        names = set(zf.namelist())
    assert "resources/net_downlink_pspm_f.fmu" in names and "resources/net_downlink_pspm_f.ssv" in names
    # the channel copy carries the units of the signal (N), and still validates
    channel = tmp_path / "channel.fmu"
    with zipfile.ZipFile(out / "haptic_loop.ssp") as zf:
        channel.write_bytes(zf.read("resources/net_downlink_pspm_f.fmu"))
    md = read_model_description(str(channel))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["in[1]"] == units["out[4]"] == "N" and units["in[5]"] == "1"
    assert validate_fmu(str(channel)) == []
    assert "net_downlink_pspm_f" in (out / "README.txt").read_text(encoding="utf-8")


def test_telecosim_export_of_experiment1_writes_every_units_fmi3_copy_vision_included(tmp_path, capsys):
    """The `telecosim export` command (orchestrator/front/cli.py hands it to export.main) with experiment 1: the
    scenario's eight units in both versions, Vision's FMI 3.0 copy valid with the others; the SSP carries the
    FMI 2.0 FMUs (fmpy.ssp, the SSP master tested here, runs FMI 1.0/2.0 only)."""
    from telecosim.orchestrator.front.cli import main
    out = tmp_path / "out"
    assert main(["export", "--out", str(out), "--scenario", str(ROOT / "scenarios" / "experiment1.yaml")]) == 0, \
        capsys.readouterr().err
    units = ["CameraController", "ForceCues", "GripperController", "MasterDevice", "Operator", "PSPM",
             "SlaveCell", "Vision"]
    assert sorted(p.stem for p in (out / "fmi3").iterdir()) == units
    assert sorted(p.stem for p in out.glob("*.fmu")) == units
    assert validate_fmu(str(out / "fmi3" / "Vision.fmu")) == []
    assert read_model_description(str(out / "fmi3" / "Vision.fmu")).fmiVersion == "3.0"
    readme = (out / "README.txt").read_text(encoding="utf-8")
    [line] = [ln for ln in readme.splitlines() if ln.startswith("FMI 3.0 copies (fmi3/, x86_64-linux): ")]
    assert sorted(line.partition(": ")[2].rstrip(";").split(", ")) == units
    with zipfile.ZipFile(out / "experiment1.ssp") as zf:
        vision = zf.read("resources/Vision.fmu")
    assert vision == (out / "Vision.fmu").read_bytes()


@pytest.mark.parametrize("argv, words", [
    (["NoSuchUnit"], "unknown unit"),
    (["--scenario", "no/such/file.yaml"], "file"),
])
def test_cli_bad_input_is_exit_2(tmp_path, capsys, argv, words):
    assert export_mod.main(argv + ["--out", str(tmp_path / "o")]) == 2
    assert words in capsys.readouterr().err


def test_cli_refuses_a_non_empty_folder(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("x", encoding="utf-8")
    assert export_mod.main(["MasterDevice", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_cli_refuses_an_out_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("x", encoding="utf-8")
    assert export_mod.main(["MasterDevice", "--out", str(target)]) == 2
    assert "names a file, not a folder" in capsys.readouterr().err
    assert target.read_text(encoding="utf-8") == "x"


def test_every_unit_is_exported_as_fmi3_too(exported):
    """The same unit.yaml and model.c, also as FMI 3.0 Co-Simulation (issue 14.7), validated with fmpy; and
    every Python-backed one, Vision included (issue 29: tests/export/test_python_fmi3.py)."""
    copies = exported["result"].fmi3
    assert sorted(p.stem for p, _ in copies) == sorted(s.name for s in all_specs())
    for path, problems in copies:
        assert problems == [] and path.parent == exported["dir"] / "fmi3"
        assert read_model_description(str(path)).fmiVersion == "3.0"
