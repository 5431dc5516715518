"""docs/scenarios.md holds to the code: its composition example gives the error it quotes, it has a
section per summary analysis with the inputs the core checks and the outputs the analysis returns,
and it names the recorded link columns as a run records them (issue 26)."""
import re
import shutil
from pathlib import Path

import pytest
import yaml

from telecosim.orchestrator.core.exchange import link_name
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.resolve import ANALYSIS_SIGNATURES
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.post.analysis import ANALYSES

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
HAPTIC = ROOT / "scenarios" / "haptic_loop.yaml"


def section(title: str, text: str = DOC, level: str = "##") -> str:
    """The text under a heading, up to the next heading of the same level or above (outside code blocks)."""
    lines = text.splitlines(keepends=True)
    start = lines.index(f"{level} {title}\n") + 1
    fenced = False
    for k in range(start, len(lines)):
        fenced ^= lines[k].startswith("```")
        if not fenced and re.match(rf"#{{1,{len(level)}}} ", lines[k]):
            return "".join(lines[start:k])
    return "".join(lines[start:])


def bullet(text: str, name: str) -> str:
    """A ``- Name...`` bullet of a section, its continuation lines joined."""
    return re.search(rf"^- {name}(.*?)(?=^- |\Z)", text, re.M | re.S).group(1).replace("\n", " ")


def ticked(text: str) -> list[str]:
    return re.findall(r"`([^`]+)`", text)


def analysis_sections() -> dict:
    analyses = section("Summary analyses")
    names = re.findall(r"^### `(\w+)`$", analyses, re.M)
    return {name: section(f"`{name}`", analyses, "###") for name in names}


def test_every_analysis_has_its_section():
    assert sorted(analysis_sections()) == sorted(ANALYSES) == sorted(ANALYSIS_SIGNATURES)


@pytest.mark.parametrize("name", sorted(ANALYSES))
def test_the_documented_inputs_are_the_checked_ones(name):
    inputs = bullet(analysis_sections()[name], "Inputs")
    required = ticked(inputs.split(":", 1)[1].split(";")[0])      # up to the first ';': what must be given
    signature = ANALYSIS_SIGNATURES[name]
    assert (required == list(signature)) if isinstance(signature, tuple) else (set(required) == signature), inputs


def run_haptic(tmp_path, **fields):
    doc = yaml.safe_load(HAPTIC.read_text(encoding="utf-8"))
    doc.update(duration=0.2, plots=[], **fields)
    return run_in_memory(load_scenario(doc, origin=tmp_path / "haptic.yaml")), doc


@pytest.mark.parametrize("name", ["passivity", "pspm"])
def test_the_documented_outputs_are_the_returned_ones(tmp_path, project_fmus, name):
    """The analyses whose outputs do not depend on their options: exactly the documented keys."""
    labels = {"passivity": ["master.work_human", "master.kinetic_energy", "master.spring_energy",
                            "pspm.reservoir_energy"],
              "pspm": ["pspm.y", "pspm.y_bar", "pspm.scale", "pspm.reservoir_energy"]}[name]
    result, _ = run_haptic(tmp_path, summary={name: labels})
    out = ANALYSES[name](result.columns, result.data, labels)
    assert ticked(bullet(analysis_sections()[name], "Outputs")) == list(out)


def test_the_link_columns_are_the_documented_names(tmp_path, project_fmus):
    result, doc = run_haptic(tmp_path, summary={})
    columns = section("Recorded columns")
    links = [link_name(inp["channel"], inp["to"]) for inp in doc["inputs"] if inp.get("channel")]
    assert links == ["downlink.pspm.f"] and "`downlink.pspm.f`" in columns
    for suffix in ("count", "age"):
        assert f"`net.<channel>.<unit>.<input>.{suffix}`" in columns
    assert [c for c in result.columns if c.startswith("net.")] == [f"net.{lk}.{s}" for lk in links for s in ("count", "age")]
    totals = ticked(columns.split("→ `channels`", 1)[1])
    assert totals == list(result.summary["channels"]["downlink.pspm.f"])


def composition_files() -> dict:
    """The composition section's example files: YAML blocks whose first line is `# NAME.yaml`."""
    blocks = re.findall(r"```yaml\n# (\S+\.yaml)\n(.*?)```", section("Composition: `extends:`"), re.S)
    return dict(blocks)


def test_the_forgotten_replace_gives_the_quoted_error(tmp_path, project_fmus, capsys):
    files = composition_files()
    assert set(files) == {"bernoulli_downlink.yaml", "bernoulli_downlink_replaced.yaml"}
    shutil.copy(HAPTIC, tmp_path / HAPTIC.name)
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    quoted = re.search(r"```\n(telecosim: error: .*)\n```", section("Composition: `extends:`")).group(1)

    assert main(["validate", str(tmp_path / "bernoulli_downlink.yaml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.replace(str(tmp_path), "...") == quoted
    assert main(["validate", str(tmp_path / "bernoulli_downlink_replaced.yaml")]) == 0


def test_every_plot_kind_has_its_row():
    """The table of docs/scenarios.md's "Plot kinds" names every kind the scenario check accepts, and no other."""
    from telecosim.orchestrator.core.resolve import PLOT_KINDS
    assert set(re.findall(r"^\| `(\w+)` \|", section("Plot kinds"), re.M)) - {"kind"} == set(PLOT_KINDS)
