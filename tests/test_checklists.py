"""The checklists of docs/extending.md hold: "A unit" followed in a scratch copy of the repository, through
``telecosim new unit``, gives a unit that builds, validates, passes its generated test and the shared tests
that read every unit.yaml, and runs in a scenario; the README's unit table lists every unit."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from telecosim.fmus.spec import all_specs

ROOT = Path(__file__).resolve().parents[1]
KIND_TEXT = {"native": "native C", "python": "Python"}
CLI = ("-m", "telecosim.orchestrator.front.cli")


def rate_text(step: float) -> str:
    """A unit's default step as the README writes its rate: 0.001 -> '1 kHz', 0.002 -> '500 Hz'."""
    hz = round(1.0 / step)
    return f"{hz // 1000} kHz" if hz % 1000 == 0 else f"{hz} Hz"


def readme_units(readme: Path) -> dict[str, list[str]]:
    """The README's unit table: name -> its cells (kind, rate, role)."""
    section = readme.read_text(encoding="utf-8").split("\n## Units\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        match = re.fullmatch(r"`(\w+)`", cells[0]) if len(cells) == 4 else None
        if match:
            rows[match.group(1)] = cells[1:]
    return rows


def test_the_readme_lists_every_unit_with_its_kind_and_rate():
    rows = readme_units(ROOT / "README.md")
    specs = {s.name: s for s in all_specs()}
    assert sorted(rows) == sorted(specs), "README.md '## Units': one row per fmus/<role>/<Name>/unit.yaml"
    for name, spec in specs.items():
        kind, rate, _ = rows[name]
        assert kind.startswith(KIND_TEXT[spec.kind]), (name, kind, spec.kind)
        assert rate.startswith(rate_text(spec.default_step)), (name, rate, spec.default_step)


def _tracked_copy(dest: Path) -> Path:
    """The files of this checkout git sees (tracked, and new ones not ignored), as they are in the working tree,
    copied into ``dest``: the code under test, without build/, runs/ or a venv."""
    listing = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in listing.decode("utf-8").split("\0"):
        source = ROOT / name
        if name and source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    return dest


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout")
    return _tracked_copy(tmp_path_factory.mktemp("checkout"))


def _in(copy: Path):
    """Run a command in the copy with this venv's python: a checkout's telecosim is the checkout's code."""
    env = {**os.environ, "PYTHONPATH": str(copy)}
    env.pop("TELECOSIM_BUILD_DIR", None)

    def run(*args, check=True):
        proc = subprocess.run([sys.executable, *args], cwd=copy, env=env, capture_output=True, text=True,
                              encoding="utf-8", timeout=300)
        assert not check or proc.returncode == 0, f"{args}:\n{proc.stdout}\n{proc.stderr}"
        return proc
    run.copy = copy
    return run


def test_the_unit_checklist_followed_through_the_scaffold(scratch):
    run = _in(scratch)
    cli = ("-m", "telecosim.orchestrator.front.cli")
    # 2-3. the declaration, the adapter and its test, from the scaffold; a taken or bad name writes nothing
    made = run(*cli, "new", "unit", "Lag", "--native", "--role", "operator_side").stdout
    assert "fmus/operator_side/Lag/model.c" in made and "tests/fmus/native/test_lag.py" in made
    before = sorted(p for p in scratch.rglob("*") if p.is_file())
    assert run(*cli, "new", "unit", "Lag", "--python", check=False).returncode == 2
    assert run(*cli, "new", "unit", "2lag", "--python", check=False).returncode == 2
    assert sorted(p for p in scratch.rglob("*") if p.is_file()) == before
    # 4. build and look; regenerate docs/units.md; 6. the README row
    run(*cli, "build", "Lag")
    assert "tau" in run(*cli, "list", "Lag").stdout
    run("-m", "telecosim.fmus.builder.docs")
    readme = scratch / "README.md"
    readme.write_text(readme.read_text(encoding="utf-8").replace(
        "\n| `PSPM` |", "\n| `Lag` | native C | 1 kHz | a first-order lag |\n| `PSPM` |", 1), encoding="utf-8")
    # 5. its generated test, and the tests that read every unit.yaml (they cover it unlisted)
    pytest = ("-m", "pytest", "-q", "-p", "no:cacheprovider")
    for selection in (("tests/fmus/native/test_lag.py", "tests/test_docs.py",
                       "tests/test_checklists.py::test_the_readme_lists_every_unit_with_its_kind_and_rate"),
                      ("tests/fmus/native/test_native_fmi_layer.py", "-k", "Lag")):
        out = run(*pytest, *selection).stdout
        assert "failed" not in out and " passed" in out, out
    assert "Lag" in (scratch / "docs" / "units.md").read_text(encoding="utf-8")
    # the Python skeleton too: built, and its generated test
    run(*cli, "new", "unit", "PyLag", "--python")
    run(*cli, "build", "PyLag")
    out = run(*pytest, "tests/fmus/python/test_py_lag.py").stdout
    assert "failed" not in out and "2 passed" in out, out
    # 7. in a scenario: validated, then run
    scenario = scratch / "lag.yaml"
    scenario.write_text("name: lag_check\nduration: 0.1\n"
                        "units:\n  lag: {fmu: Lag, step: 0.001, parameters: {tau: 0.05}}\n"
                        "  pylag: {fmu: PyLag, step: 0.002}\nconnections:\n  - lag.y -> pylag.u\n"
                        "inputs:\n  - to: lag.u\n    signal: {type: table, times: [0.0, 1.0], values: [1.0, 1.0]}\n"
                        "record: {every: 0.001, signals: [lag.y, pylag.y]}\n", encoding="utf-8")
    run(*cli, "validate", "lag.yaml")
    run(*cli, "run", "lag.yaml", "--out", "runs/lag", "--quiet", "--no-plots", "--no-video")
    meta = json.loads((scratch / "runs" / "lag" / "metadata.json").read_text(encoding="utf-8"))
    assert meta["completed"], meta
    y = run("-c", "import telecosim; r = telecosim.open_run('runs/lag'); print(r.get('lag.y')[-1], r.get('pylag.y')[-1])")
    lag, pylag = map(float, y.stdout.split())
    assert 0.8 < lag < 1.0 and 0.0 < pylag < lag, y.stdout


def _files(copy: Path) -> dict[str, bytes]:
    """Every file of the copy but its build and run folders: what a refused scaffold must leave as it was."""
    return {p.relative_to(copy).as_posix(): p.read_bytes() for p in sorted(copy.rglob("*"))
            if p.is_file() and p.relative_to(copy).parts[0] not in ("build", "runs") and "__pycache__" not in p.parts}


def _pytest(run, *selection):
    out = run("-m", "pytest", "-q", "-p", "no:cacheprovider", *selection).stdout
    assert "failed" not in out and " passed" in out, out
    return out


def _edit(copy: Path, name: str, old: str, new: str) -> None:
    """Replace the one ``old`` of a file of the copy: a checklist step written as its smallest real change."""
    path = copy / name
    text = path.read_text(encoding="utf-8")
    assert text.count(old) == 1, f"{name}: {old!r}"
    path.write_text(text.replace(old, new), encoding="utf-8")


def _haptic(copy: Path, name: str, duration: float, **fields) -> str:
    """The copy's haptic loop, ``duration`` s, no plots or summary unless given, as ``name``.yaml."""
    doc = yaml.safe_load((copy / "scenarios" / "haptic_loop.yaml").read_text(encoding="utf-8"))
    doc.update(duration=duration, plots=[], summary={})
    for key, value in fields.items():
        doc[key] = value
    (copy / f"{name}.yaml").write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return f"{name}.yaml"


def _run_folder(run, scenario: str, out: str) -> tuple[dict, dict]:
    """``telecosim run`` of a scenario of the copy: (its metadata.json, every other file it wrote)."""
    run(*CLI, "run", scenario, "--out", out, "--quiet", "--no-plots", "--no-video")
    folder = Path(run.copy) / out
    meta = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
    assert meta["completed"], meta["error"]
    return meta, {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != "metadata.json"}


CASES_DUMP = ("import json; from telecosim.orchestrator.campaign import cases; "
              "print(json.dumps([[c.over for c in (cases.haptic_case(s), cases.robot_case(s))] for s in range(150)]))")


def _loss_models(case: dict) -> set:
    return {channel["loss"]["model"] for channel in case["channels"].values()}


def test_the_channel_model_checklist_followed_through_the_scaffold(scratch):
    """"A channel model" through ``telecosim new channel-model``: the model in every place the list names runs
    in the C loop (not declined) as in the Python loop, at its stationary rate, in the NetworkChannel FMU as in
    the orchestrator (its generated test), and the campaign's keyed draws leave the other cases as they were."""
    run = _in(scratch)
    cases_before = json.loads(run("-c", CASES_DUMP).stdout)
    # 1-3: network.py, group_loop.c, NetworkChannel (model.c, unit.yaml), cases.py and a test, from the scaffold
    made = run(*CLI, "new", "channel-model", "periodic").stdout
    for name in ("orchestrator/core/network.py", "orchestrator/core/native_loop/group_loop.c",
                 "fmus/network/NetworkChannel/model.c", "fmus/network/NetworkChannel/unit.yaml",
                 "orchestrator/campaign/cases.py", "tests/orchestrator/test_loss_periodic.py"):
        assert f"{name}\n" in made, made
    before = _files(scratch)
    for refused in ("periodic", "bernoulli", "gilbert", "Periodic", "2x", "class"):   # taken (C: LOSS_GILBERT), bad
        proc = run(*CLI, "new", "channel-model", refused, check=False)
        assert proc.returncode == 2 and "telecosim: error: channel model name" in proc.stderr, proc.stderr
    assert _files(scratch) == before
    # 2. the FMU rebuilt, docs/units.md regenerated (the loss_model parameter's range and description)
    run(*CLI, "build", "NetworkChannel")
    run("-m", "telecosim.fmus.builder.docs")
    # 4. its generated test (stationary rate, no draws, parser, both loops, the FMU against the orchestrator)
    # and the tests the list names that read the catalogue
    _pytest(run, "tests/orchestrator/test_loss_periodic.py", "tests/orchestrator/test_network.py",
            "tests/orchestrator/test_native_loop_declines.py::test_the_implemented_kinds_are_the_catalogue",
            "tests/stability/test_campaign_draws.py::test_a_new_kind_changes_only_the_cases_that_draw_it",
            "tests/stability/test_campaign_draws.py::test_every_kind_of_the_catalogue_is_drawn", "tests/test_docs.py")
    # a scenario with the model, in both loops: the C loop does not decline it and records what Python records
    loss = {"delay": 0.05, "jitter": 0.02, "order": "fifo", "loss": {"model": "periodic", "p": 0.25}}
    native, native_files = _run_folder(run, _haptic(scratch, "periodic_c", 1.0, channels={"downlink": loss}),
                                       "runs/periodic-c")
    python, python_files = _run_folder(run, _haptic(scratch, "periodic_py", 1.0, channels={"downlink": loss},
                                                    native_loop=False), "runs/periodic-py")
    assert native["native_loop"]["used"] is True and "reason" not in native["native_loop"], native["native_loop"]
    assert python["native_loop"]["used"] is False and "native_loop: false" in python["native_loop"]["reason"]
    assert native["channels"] == python["channels"] and native_files == python_files and native_files
    [link] = native["channels"].values()
    assert link["sent"] == 500 and abs(link["lost"] / link["sent"] - 0.25) <= 1 / link["sent"]
    # 3. keyed draws: every case that does not draw the new model is the case drawn before it
    cases_after = json.loads(run("-c", CASES_DUMP).stdout)
    drawn = [a for pair in cases_after for a in pair if "periodic" in _loss_models(a)]
    assert 0.03 < len(drawn) / (2 * len(cases_after)) < 0.3
    for old, new in zip(cases_before, cases_after):
        for b, a in zip(old, new):
            assert a == b or "periodic" in _loss_models(a)


def test_every_test_a_checklist_names_exists():
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    named = set(re.findall(r"tests/[\w/]+\.py", text))
    missing = sorted(p for p in named if not (ROOT / p).is_file())
    assert named and not missing, f"docs/extending.md names tests that do not exist: {missing}"
