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

from telecosim.fmus.spec import all_specs

ROOT = Path(__file__).resolve().parents[1]
KIND_TEXT = {"native": "native C", "python": "Python"}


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


def test_every_test_a_checklist_names_exists():
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    named = set(re.findall(r"tests/[\w/]+\.py", text))
    missing = sorted(p for p in named if not (ROOT / p).is_file())
    assert named and not missing, f"docs/extending.md names tests that do not exist: {missing}"
