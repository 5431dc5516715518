"""The Python API (telecosim/api.py, docs/api.md): what each function returns, its errors, and the README's example
and examples/ run as a user runs them, from a folder of their own."""
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import telecosim
from telecosim.errors import BadInput

ROOT = Path(__file__).resolve().parents[1]


def python(code_or_script, cwd, *args, timeout=600):
    argv = [sys.executable, *(["-c", code_or_script] if "\n" in code_or_script or " " in code_or_script
                              else [code_or_script]), *map(str, args)]
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, encoding="utf-8", timeout=timeout)


@pytest.fixture(scope="module")
def short(project_fmus):
    return telecosim.load("haptic_loop", duration=1.0, **{"units.pspm.parameters.E_init": 0.25})


def test_load_applies_overrides_by_dotted_path(short):
    assert short.duration == 1.0 and short.name == "haptic_loop"
    assert short.units["pspm"].values["E_init"] == 0.25
    base = telecosim.load("haptic_loop")
    assert base.duration == 20.0 and base.units["pspm"].values.get("E_init") != 0.25


def test_load_reads_a_mapping_relative_to_its_origin(tmp_path, project_fmus):
    mapping = {"extends": "../haptic_loop.yaml", "duration": 0.5}
    scenario = telecosim.load(mapping, origin=ROOT / "scenarios" / "variants" / "mine.yaml", seed=7)
    assert scenario.duration == 0.5 and scenario.seed == 7


def test_overrides_of_a_mapping_merge_as_extends_does_and_keep_its_replace(project_fmus):
    """A mapping's `Replace` (a file's `!replace`) survives the overrides: the loader's own merge, not a second one."""
    from telecosim.orchestrator.core.yamlsource import Replace
    bernoulli = {"extends": "../haptic_loop.yaml",
                 "channels": {"downlink": {"delay": 0.1, "loss": Replace(model="bernoulli", p=0.2)}}}
    scenario = telecosim.load(bernoulli, origin=ROOT / "scenarios" / "variants" / "mine.yaml",
                              **{"channels.downlink.loss.p": 0.3, "units.pspm.parameters.E_init": 0.5})
    channel = scenario.channels["downlink"]
    assert (channel.delay, channel.loss.model, channel.loss.p) == (0.1, "bernoulli", 0.3)
    assert scenario.units["pspm"].values["E_init"] == 0.5 and scenario.units["pspm"].values["enabled"] is True


def test_a_bad_override_names_the_field(project_fmus):
    with pytest.raises(BadInput, match=r"units\.pspm\.parameters\.no_such: expected a parameter of PSPM"):
        telecosim.load("haptic_loop", **{"units.pspm.parameters.no_such": 1.0})
    with pytest.raises(BadInput, match="no_such_scenario"):
        telecosim.load("no_such_scenario")


def test_a_run_in_memory_and_in_a_folder_are_the_same_and_open_run_reads_it(short, tmp_path):
    memory = telecosim.run(short)
    assert memory.completed and memory.folder is None and memory.figures == []
    assert memory.summary["passivity"]["holds"] is True and memory.info["completed"]
    folder = telecosim.run(short, tmp_path / "run", plots=False)
    assert folder.folder == tmp_path / "run" and (tmp_path / "run" / "metadata.json").is_file()
    assert folder.columns == memory.columns and np.array_equal(folder.data, memory.data)
    reopened = telecosim.open_run(tmp_path / "run")
    assert np.array_equal(reopened.data, memory.data) and reopened.summary == folder.summary
    assert reopened.summary["passivity"]["final_reservoir_J"] == memory.summary["passivity"]["final_reservoir_J"]
    with pytest.raises(FileExistsError):
        telecosim.run(short, tmp_path / "run")          # never over a run


def test_get_gives_vectors_and_elements_and_names_what_was_recorded(short):
    run = telecosim.run(short)
    rows = len(run.time)
    assert run.time[0] == 0.0 and run.time[-1] == pytest.approx(1.0)
    assert run.get("master.x_M").shape == (rows, 4) and run.get("master.x_M[2]").shape == (rows,)
    np.testing.assert_array_equal(run.get("master.x_M")[:, 1], run.get("master.x_M[2]"))
    with pytest.raises(KeyError, match="not recorded in this run; recorded: .*master.x_M"):
        run.get("master.nothing")


def test_to_pandas_or_the_extra_it_needs(short, monkeypatch):
    run = telecosim.run(short)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"telecosim\[pandas\]"):
            run.to_pandas()
        return
    frame = run.to_pandas()
    assert list(frame.columns) == run.columns[1:] and len(frame) == len(run.time)


def test_open_run_of_a_folder_that_is_no_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        telecosim.open_run(tmp_path)


def test_importing_telecosim_loads_nothing_else(tmp_path):
    out = python("import sys, telecosim; print(sorted(m for m in sys.modules if m.startswith('telecosim.') "
                 "or m in ('numpy', 'fmpy', 'yaml')))", tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_api_runs_from_a_folder_holding_its_own_models_and_fmus_packages(tmp_path, project_fmus):
    """A research folder with packages named models/, fmus/ and orchestrator/ of its own: telecosim's parts are
    telecosim.models etc., so the user's never shadow them (their import fails loudly here if they did)."""
    for name in ("models", "fmus", "orchestrator"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"raise ImportError('the folder\\'s own {name}')\n",
                                                    encoding="utf-8")
    code = ("import telecosim, telecosim.models.poses as p\n"
            "run = telecosim.run(telecosim.load('haptic_loop', duration=0.5))\n"
            "print(run.completed, p.__file__.startswith(%r))" % str(ROOT))
    out = python(code, tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True True"


def readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## From Python", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_example_runs(tmp_path, project_fmus):
    out = python(readme_example(), tmp_path)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "True True" and re.fullmatch(r"5001 samples, max \|x_M\| = \d\.\d{3} m", lines[1])
    assert float(lines[2]) >= -1e-9 and (tmp_path / "haptic_run" / "metadata.json").is_file()


def test_example_compare_gain(tmp_path, project_fmus):
    out = python(str(ROOT / "examples" / "compare_gain.py"), tmp_path, tmp_path)
    assert out.returncode == 0, out.stderr
    assert re.search(r"E_init = 0\.0 J: passive True, margin 0 J", out.stdout)
    assert re.search(r"E_init = 0\.5 J: passive True, margin 0\.5 J", out.stdout)
    assert (tmp_path / "compare_gain.png").stat().st_size > 10_000


def test_example_small_sweep(tmp_path, project_fmus):
    out = python(str(ROOT / "examples" / "small_sweep.py"), tmp_path, tmp_path / "sweep")
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.startswith("delay ")]
    assert len(lines) == 4 and all("margin" in line for line in lines), out.stdout
    # PSPM off over the delayed link violates the passivity bound, and the table says so
    assert any("PSPM off" in line and "violates passivity.min_margin_J" in line for line in lines), out.stdout
    assert not any("PSPM on" in line and "violates" in line for line in lines), out.stdout
    assert (tmp_path / "sweep" / "runs" / "summary.csv").is_file() and "run 0: 8001 rows" in out.stdout


def test_example_read_run(tmp_path, project_fmus):
    out = python(str(ROOT / "examples" / "read_run.py"), tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("haptic_loop: completed True, 3.0 s simulated")
    assert "passivity: bound_J" in out.stdout and "figures: " in out.stdout and "x_M.png" in out.stdout
