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
    readme.write_text(readme.read_text(encoding="utf-8").replace(          # its README row too (step 6)
        "\n| `PSPM` |", "\n| `PyLag` | Python | 1 kHz | a first-order lag |\n| `PSPM` |", 1), encoding="utf-8")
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


def _append(copy: Path, name: str, text: str) -> None:
    with (copy / name).open("a", encoding="utf-8") as file:
        file.write(text)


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
            "tests/stability/test_campaign_draws.py::test_the_cases_are_those_drawn_before_keyed_draws",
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


def test_the_readme_lists_every_top_level_scenario():
    """"A scenario", step 3: each file at the top of scenarios/ is named in README.md's scenario table."""
    assert not missing_scenario_rows(ROOT), "README.md: a row of its scenario table for each scenarios/*.yaml"


def missing_scenario_rows(root: Path) -> list[str]:
    table = (root / "README.md").read_text(encoding="utf-8").split("\n| scenario | what |\n", 1)[1].split("\n\n", 1)[0]
    named = {name for line in table.splitlines() for name in re.findall(r"`([\w.-]+\.yaml)`", line.split("|")[1])}
    return sorted(p.name for p in (root / "scenarios").glob("*.yaml") if p.name not in named)


LOSSLESS_SCENARIO = """\
# The haptic loop over the same delay and jitter without loss: every cue packet sent arrives.
extends: haptic_loop.yaml
name: haptic_loop_lossless
duration: 2.0
channels:
  downlink:
    loss: !replace {model: none}
"""

LOSSLESS_CLAIM = '''\
"""haptic_loop_lossless.yaml: without loss every cue packet arrives; the base's Gilbert-Elliott link loses
about a fifth of them (the counterfactual)."""
import telecosim
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory


def downlink(scenario):
    [stats] = run_in_memory(scenario).summary["channels"].values()
    return stats


def test_every_cue_packet_arrives():
    stats = downlink(load_scenario("haptic_loop_lossless"))
    assert stats["sent"] == 1000 and stats["lost"] == 0 and stats["delivered"] + stats["in_flight"] == 1000


def test_the_base_with_its_loss_loses_packets():
    stats = downlink(telecosim.load("haptic_loop", duration=2.0))
    assert 0.05 < stats["lost"] / stats["sent"] < 0.5
'''


def test_the_scenario_checklist_followed(scratch):
    run = _in(scratch)
    # 1. a file in scenarios/ extending a shipped one, validated without running
    (scratch / "scenarios" / "haptic_loop_lossless.yaml").write_text(LOSSLESS_SCENARIO, encoding="utf-8")
    run(*CLI, "validate", "scenarios/haptic_loop_lossless.yaml")
    # 2. its claim run in memory, and the counterfactual that violates it
    (scratch / "tests" / "experiments" / "test_haptic_loop_lossless.py").write_text(LOSSLESS_CLAIM, encoding="utf-8")
    _pytest(run, "tests/experiments/test_haptic_loop_lossless.py")
    # 3. its README row (checked), its numbers in docs/experiments.md
    assert missing_scenario_rows(scratch) == ["haptic_loop_lossless.yaml"]
    _edit(scratch, "README.md", "\n| `variants/` |",
          "\n| `haptic_loop_lossless.yaml` | the haptic loop over the same delay without loss |\n| `variants/` |")
    assert missing_scenario_rows(scratch) == []
    with (scratch / "docs" / "experiments.md").open("a", encoding="utf-8") as doc:
        doc.write("\n`haptic_loop_lossless.yaml`: 1000 cue packets in 2 s, none lost (the base loses about 20 %).\n")
    _pytest(run, "tests/test_docs.py", "tests/test_checklists.py::test_the_readme_lists_every_top_level_scenario")


PEAK = '''\
def peak(columns, data, labels) -> dict:
    """The largest value of a recorded signal (its first element) and when."""
    values = column_block(columns, data, labels[0])[:, 0]
    k = int(np.argmax(values))
    return {"max": float(values[k]), "time_s": float(data[k, 0])}


'''

PEAK_DOC = """### `peak`
The largest value of a signal and when.

- Inputs, a list of one signal: `signal`; for example `[master.kinetic_energy]`.
- Outputs: `max`, `time_s`.

"""


def test_the_analysis_and_plot_kind_checklist_followed(scratch):
    run = _in(scratch)
    # the analysis: its function registered in ANALYSES, its signature checked before the run, its section
    # (registered by statements at the end of the modules: the smallest change, whatever the tables hold today)
    _append(scratch, "orchestrator/post/analysis.py", "\n\n" + PEAK + 'ANALYSES["peak"] = peak\n')
    _append(scratch, "orchestrator/core/resolve.py", '\nANALYSIS_SIGNATURES["peak"] = ("signal",)\n')
    _edit(scratch, "docs/scenarios.md", "### `pspm`\n", PEAK_DOC + "### `pspm`\n")
    # the plot kind: its name in PLOT_KINDS, its drawing in scenario_plots
    _append(scratch, "orchestrator/core/resolve.py", 'PLOT_KINDS = (*PLOT_KINDS, "log")\n')
    _edit(scratch, "orchestrator/post/plots.py", "                _lines(ax, columns, data, port.label)\n",
          "                _lines(ax, columns, data, port.label)\n"
          "            if panel.kind == \"log\":\n                ax.set_yscale(\"log\")\n")
    scenario = _haptic(scratch, "peak", 1.0, summary={"peak": ["master.kinetic_energy"]},
                       plots=[{"title": "KE", "kind": "log", "signals": ["master.kinetic_energy"], "file": "ke.png"}])
    run(*CLI, "validate", scenario)
    run(*CLI, "run", scenario, "--out", "runs/peak", "--quiet", "--no-video")
    meta = json.loads((scratch / "runs" / "peak" / "metadata.json").read_text(encoding="utf-8"))
    recorded = run("-c", "import telecosim; print(repr(float(telecosim.open_run('runs/peak').get('master.kinetic_energy').max())))")
    assert meta["summary"]["peak"]["max"] == float(recorded.stdout) > 0, meta["summary"]
    assert (scratch / "runs" / "peak" / "ke.png").read_bytes().startswith(b"\x89PNG")
    _pytest(run, "tests/test_scenarios_doc.py", "-k", "analysis or documented_inputs", "tests/test_docs.py")


PROPERTY_MODULE = '''\
"""Property 8: PSPM keeps the shipped haptic loop passive at every seed of its network; off, it does not."""
from __future__ import annotations

from telecosim.orchestrator.campaign.case_runs import extend
from telecosim.orchestrator.campaign.common import SCENARIOS, md_table, say
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.post.analysis import passivity

LABELS = ["master.work_human", "master.kinetic_energy", "master.spring_energy", "pspm.reservoir_energy"]


def margin(ctx, seed: int, enabled: bool) -> float:
    over = {"seed": seed, "plots": [], "summary": {}, "record": {"every": 0.001, "signals": LABELS},
            "units": {"pspm": {"parameters": {"enabled": enabled}}}}
    run = extend(SCENARIOS / "haptic_loop_pspm_off.yaml", over, ctx.work, f"p7_seed{seed}_{'on' if enabled else 'off'}")
    return passivity(run.columns, run.data, LABELS)["min_margin_J"]


def run(ctx) -> None:
    for seed in (ctx.seed, ctx.seed + 1):
        row = {"seed": seed, "margin_on_J": margin(ctx, seed, True), "margin_off_J": margin(ctx, seed, False)}
        row["passes"] = row["margin_on_J"] >= -1e-9
        ctx.results.add("p8", row)
        say(f"[8] seed {seed}: margin {row['margin_on_J']:.3g} J with PSPM, {row['margin_off_J']:.3g} J without")


def rows(res) -> list[dict]:
    p7 = res.rows.get("p8", [])
    return [{"property": "8 PSPM passive at every network seed", "cases": len(p7), "passed": sum(r["passes"] for r in p7),
             "worst_margin": min(r["margin_on_J"] for r in p7), "unit": "J"}] if p7 else []


def report(res, files) -> list[str]:
    p7 = res.rows.get("p8", [])
    return ["## 8. PSPM at every network seed", "",
            md_table(p7, ["seed", "margin_on_J", "margin_off_J"], ["seed", "margin, PSPM on", "PSPM off"]), ""] if p7 else []


PROPERTY = Property(key="8", title="PSPM passive at every network seed", part="8 network seeds", run=run, rows=rows,
                    report=report)
'''

PROPERTY_TEST = '''\
"""Property 8 (haptic_seeds.py) on two seeds, and its counterfactual: PSPM off violates the bound."""
from telecosim.orchestrator.campaign import Context, Results
from telecosim.orchestrator.campaign.properties import haptic_seeds


def test_pspm_holds_and_off_it_does_not(tmp_path):
    ctx = Context(Results(), tmp_path, seed=3)
    haptic_seeds.PROPERTY.run(ctx)
    [row] = haptic_seeds.PROPERTY.rows(ctx.results)
    assert row["cases"] == row["passed"] == 2
    assert all(r["margin_off_J"] < -1e-3 for r in ctx.results.rows["p8"])
'''


def test_the_stability_property_checklist_followed(scratch):
    run = _in(scratch)
    # 1. its module with PROPERTY; 2. its line in PROPERTIES
    (scratch / "orchestrator" / "campaign" / "properties" / "haptic_seeds.py").write_text(PROPERTY_MODULE, encoding="utf-8")
    _edit(scratch, "orchestrator/campaign/properties/__init__.py", "import (counterexample,", "import (counterexample, haptic_seeds,")
    _edit(scratch, "orchestrator/campaign/properties/__init__.py", "    robot.PROPERTY,", "    robot.PROPERTY,\n    haptic_seeds.PROPERTY,")
    # 3. its test with the counterfactual; 4. its paragraph in docs/stability.md
    (scratch / "tests" / "stability" / "test_stability_haptic_seeds.py").write_text(PROPERTY_TEST, encoding="utf-8")
    _pytest(run, "tests/stability/test_stability_haptic_seeds.py")
    _edit(scratch, "docs/stability.md", "\n## Figures from the full campaign",
          "\n## 8. PSPM at every network seed\n\nThe shipped haptic loop with PSPM on at two seeds: passive; off: not.\n"
          "\n## Figures from the full campaign")
    # the campaign selects it, and its row and section reach the summary and report.md
    run("-m", "telecosim.orchestrator.campaign", "--properties", "8", "--out", "runs/campaign8")
    report = (scratch / "runs" / "campaign8" / "report.md").read_text(encoding="utf-8")
    assert "8 PSPM passive at every network seed" in report and "## 8. PSPM at every network seed" in report, report


CUE_TERM = '''\
"""Wrist-roll cue term: a quadratic barrier on joint 6 outside [-roll_th, roll_th],
H = k_roll max(|q6| - roll_th, 0)^2, dH/dq6 = 2 k_roll max(|q6| - roll_th, 0) sign(q6)."""
from __future__ import annotations

import numpy as np


class WristRollTerm:
    name = "wrist_roll"
    parameters = ("roll_th", "k_roll")

    def __init__(self, roll_th, k_roll):
        self.roll_th, self.k = float(roll_th), float(k_roll)
        if not self.roll_th >= 0:
            raise ValueError(f"roll_th must be >= 0, got {self.roll_th}")
        if not self.k >= 0:
            raise ValueError(f"k_roll must be >= 0, got {self.k}")

    def value_and_gradient(self, cfg) -> tuple[float, np.ndarray]:
        q6 = float(cfg.q_G[5])
        excess = abs(q6) - self.roll_th
        gradient = np.zeros(6)
        if excess <= 0:
            return 0.0, gradient
        gradient[5] = 2 * self.k * excess * np.sign(q6)
        return self.k * excess ** 2, gradient
'''

CUE_TERM_TEST = '''\
"""The wrist-roll term: its gradient against central differences, descent along its cue, and zero inside."""
import numpy as np
import pytest

from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import CellKinematics, object_direction_and_distance
from telecosim.models.shared_control import damped_inverse, force_cues, null_space_basis
from telecosim.models.wrist_roll import WristRollTerm

START = initial_state(CellConfig())
Q = START.q_G + np.array([0, 0, 0, 0, 0, 0.9])
TERM = WristRollTerm(0.5, 2.0)


@pytest.fixture(scope="module")
def kin():
    return CellKinematics()


def value(kin, q):
    return TERM.value_and_gradient(kin.configuration(q, START.q_C))[0]


def test_gradient_matches_finite_differences(kin):
    h, grad = TERM.value_and_gradient(kin.configuration(Q, START.q_C))
    fd = np.array([(value(kin, Q + 1e-6 * e) - value(kin, Q - 1e-6 * e)) / 2e-6 for e in np.eye(6)])
    assert h > 0 and np.abs(grad - fd).max() <= 1e-6


def test_commanding_along_the_cue_lowers_h(kin):
    cfg = kin.configuration(Q, START.q_C)
    s, d = object_direction_and_distance(cfg)
    J, N = cfg.gripper_jacobian(), null_space_basis(s, d)
    f = force_cues(TERM.value_and_gradient(cfg)[1], J, N)
    step = 1e-3 / np.abs(f).max()
    along, against = (value(kin, Q + step * damped_inverse(J) @ N @ (sign * f)) for sign in (1, -1))
    assert along < value(kin, Q) < against


def test_zero_inside_and_a_bad_parameter_names_itself(kin):
    assert TERM.value_and_gradient(kin.configuration(START.q_G, START.q_C))[0] == 0.0
    with pytest.raises(ValueError, match="^roll_th"):
        WristRollTerm(-1.0, 1.0)
'''

CUE_TERM_FMU = """\
import json, sys
import numpy as np
sys.path.insert(0, "tests/helpers")
from fmu_driver import FmuDriver
from telecosim.fmus.builder import DEFAULT_OUT
from telecosim.models.cell import CellConfig, initial_state
q = initial_state(CellConfig()).q_G + np.array([0, 0, 0, 0, 0, 0.9])
unit = FmuDriver(DEFAULT_OUT / "ForceCues.fmu", instance_name="cues")
unit.initialize(w_joint_limits=0.0, w_wrist_roll=1.0, roll_th=0.5, k_roll=2.0, q_G=q)
unit.step(0.0, 0.002)
print(json.dumps([list(unit.get("H_terms")), float(np.abs(unit.get("f")).max())]))
unit.close()
"""


def test_the_cue_term_checklist_followed(scratch):
    run = _in(scratch)
    # 1. the term, once, in models/; 2. its line in the registry
    (scratch / "models" / "wrist_roll.py").write_text(CUE_TERM, encoding="utf-8")
    _edit(scratch, "models/cost_terms.py", "from telecosim.models.visual_quality import VisualQualityTerm\n",
          "from telecosim.models.visual_quality import VisualQualityTerm\nfrom telecosim.models.wrist_roll import WristRollTerm\n")
    _edit(scratch, "models/cost_terms.py", '"visual_quality": VisualQualityTerm}',
          '"visual_quality": VisualQualityTerm, "wrist_roll": WristRollTerm}')
    # 3. ForceCues: its weight (0: off), its parameters, H_terms one longer; docs/units.md regenerated
    _edit(scratch, "fmus/robot_side/ForceCues/unit.yaml", "  - {name: q_G, type: Real, causality: input,",
          '  - {name: w_wrist_roll, type: Real, causality: parameter, start: 0.0, unit: "1", description: "weight of the '
          'wrist-roll term (roll_th, k_roll) in H; 0: off, not evaluated"}\n'
          "  - {name: roll_th, type: Real, causality: parameter, start: 2.5, unit: rad, description: "
          '"wrist-roll term: active while |q6| exceeds this"}\n'
          "  - {name: k_roll, type: Real, causality: parameter, start: 1.0, unit: J/rad2, description: "
          '"wrist-roll term: k_roll (|q6| - roll_th)^2"}\n'
          "  - {name: q_G, type: Real, causality: input,")
    _edit(scratch, "fmus/robot_side/ForceCues/unit.yaml", "causality: output, size: 4, unit: J, description: \"w_term H_term",
          "causality: output, size: 5, unit: J, description: \"w_term H_term")
    run("-m", "telecosim.fmus.builder.docs")
    # 4. its tests; the unit built and stepped: the term's value in H_terms, a cue
    (scratch / "tests" / "models" / "test_models_wrist_roll.py").write_text(CUE_TERM_TEST, encoding="utf-8")
    _pytest(run, "tests/models/test_models_wrist_roll.py", "tests/test_docs.py")
    run(*CLI, "build", "ForceCues")
    H_terms, cue = json.loads(run("-c", CUE_TERM_FMU).stdout)
    assert H_terms == [0.0, 0.0, 0.0, 0.0, pytest.approx(2.0 * 0.4 ** 2)] and cue > 0


LAYER_SWEEP_CHECK = """\
from pathlib import Path
from telecosim.orchestrator.front.sweep import parse_sweep, validate_base
spec = parse_sweep(Path("scenarios/sweeps/layers_position.yaml"))
validate_base(spec)
print(spec["axes"]["variant"])
"""

LAYER_WARNINGS = """\
from telecosim.orchestrator.core.loading import load_variant
from telecosim.orchestrator.post.stability_checks import layer_warnings
L = "scenarios/stability/layers/"
good = load_variant(L + "position_loop.yaml", L + "bumper.yaml")
bad = load_variant(L + "position_loop.yaml", L + "bumper.yaml", {"units": {"layer": {"parameters": {"K_M": 60.0}}}})
print(len(layer_warnings(good)), len(layer_warnings(bad)))
"""


def test_the_passivity_layer_checklist_followed_through_the_scaffold(scratch):
    run = _in(scratch)
    # 1-3, 5. the declaration (the contract), model.c, the variant overlay and the test, from the scaffold
    made = run(*CLI, "new", "layer", "Bumper").stdout
    for path in ("fmus/operator_side/Bumper/unit.yaml", "fmus/operator_side/Bumper/model.c",
                 "scenarios/stability/layers/bumper.yaml", "tests/fmus/native/test_bumper.py"):
        assert path in made, made
    assert run(*CLI, "new", "layer", "Bumper", check=False).returncode == 2     # taken: nothing written
    # 4. build and look; docs/units.md; the README row
    run(*CLI, "build", "Bumper")
    assert "stored_energy" in run(*CLI, "list", "Bumper").stdout
    run("-m", "telecosim.fmus.builder.docs")
    _edit(scratch, "README.md", "\n| `PSPM` |", "\n| `Bumper` | native C | 1 kHz | a passivity layer that holds or jumps |\n| `PSPM` |")
    # 5. its test (the bound in both bases, the counterfactual), the shared tests that read every unit.yaml
    _pytest(run, "tests/fmus/native/test_bumper.py", "tests/test_docs.py",
            "tests/test_checklists.py::test_the_readme_lists_every_unit_with_its_kind_and_rate")
    _pytest(run, "tests/fmus/native/test_native_fmi_layer.py", "-k", "Bumper")
    # the layer-neutral checks know it as a layer: quiet when its K_M is the device's, a warning when not
    assert run("-c", LAYER_WARNINGS).stdout.split() == ["0", "4"]
    # 6. compared: a variant of the layers sweep, which validates with it
    _edit(scratch, "scenarios/sweeps/layers_position.yaml", "  wave: ../stability/layers/wave_position.yaml\n",
          "  wave: ../stability/layers/wave_position.yaml\n  bumper: ../stability/layers/bumper.yaml\n")
    assert "bumper" in run("-c", LAYER_SWEEP_CHECK).stdout
