"""The one run path: in-memory scenarios, observers on the master, run folders."""
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.fmus.builder.native import build_native
from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.core.execution import run
from telecosim.orchestrator.core.observers import Observer
from telecosim.orchestrator.core.recorder import Recorder, load_signals
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory, run_to_folder
from telecosim.orchestrator.core.yamlsource import Replace, ScenarioError

HERE = Path(__file__).resolve().parent
GOLDEN = HERE.parent / "fixtures" / "golden"


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    spec = load_spec(HERE.parent / "fixtures" / "units" / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


def probe_document(probe_fmu) -> dict:
    return yaml.safe_load(textwrap.dedent(f"""\
        name: probe
        duration: 0.03
        base_step: 0.001
        units:
          a: {{fmu: {probe_fmu}, step: 0.001}}
          b: {{fmu: {probe_fmu}, step: 0.002}}
        connections: [a.y -> b.u]
        inputs:
          - to: a.u
            signal: {{type: table, times: [0.0, 10.0], values: [0.0, 10.0]}}
        record: {{every: 0.001}}
        """))


def test_a_mapping_runs_exactly_as_its_file(tmp_path, probe_fmu):
    doc = probe_document(probe_fmu)
    path = tmp_path / "probe.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    from_file = load_scenario(path, build=False)
    out = tmp_path / "run"
    out.mkdir()
    assert run(from_file, [Recorder(out, from_file)])["completed"]
    columns, data = load_signals(out)
    in_memory = run_in_memory(load_scenario(doc, build=False, origin=tmp_path / "mem.yaml"))
    assert in_memory.columns == columns
    assert np.array_equal(in_memory.data, data), "the CSV round trip and the memory recorder agree bit for bit"
    assert len(data) == 31 and np.isclose(in_memory.get("b.y")[-1, 0], 0.028)   # b last stepped at t = 0.028


def test_a_bad_mapping_is_named_by_its_origin(tmp_path, probe_fmu):
    doc = probe_document(probe_fmu)
    doc["units"]["b"]["step"] = -1.0
    with pytest.raises(ScenarioError, match=r"mem\.yaml.*step"):
        load_scenario(doc, build=False, origin=tmp_path / "mem.yaml")


def test_a_mapping_extends_a_file_and_replaces_a_mapping(tmp_path, probe_fmu):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(probe_document(probe_fmu)), encoding="utf-8")
    scenario = load_scenario({"extends": "base.yaml", "duration": 0.01,
                              "record": Replace({"every": 0.002})}, build=False, origin=tmp_path / "child.yaml")
    assert scenario.duration == 0.01 and scenario.record_every == 0.002
    assert scenario.files == [base.resolve()]
    assert "duration: 0.01" in scenario.text


class Ticks(Observer):
    every = 4

    def __init__(self):
        self.seen = []

    def simulation_initialized(self, view):
        self.probe = view.port_probe(view.scenario.record[0])
        self.seen.append(("init", view.tick))

    def step_complete(self, view, tick):
        self.seen.append((tick, float(self.probe()[0])))

    def simulation_finished(self, view, ticks_done):
        return {"ticks_seen": ticks_done}


def test_observers_see_every_nth_tick_and_add_to_the_summary(tmp_path, probe_fmu):
    scenario = load_scenario(probe_document(probe_fmu), build=False, origin=tmp_path / "p.yaml")
    watcher = Ticks()
    result = run_in_memory(scenario, observers=[watcher])
    assert result.summary["ticks_seen"] == 30
    assert [s[0] for s in watcher.seen] == ["init", *range(4, 31, 4)]
    ticks = [s for s in watcher.seen[1:]]
    recorded = {round(t, 9): row for t, row in zip(result.data[:, 0], result.data[:, 1])}
    assert all(recorded[round(t * 0.001, 9)] == v for t, v in ticks), "the observer sees what is recorded"


def test_units_write_their_files_inside_the_run_folder_only(tmp_path, project_fmus):
    """The Vision unit's frames_dir is a parameter the scenario sets; the runner places it in the run folder."""
    path = tmp_path / "frames.yaml"
    path.write_text(f"extends: {GOLDEN / 'experiment1_short.yaml'}\nduration: 0.1\n"
                    "units: {vision: {parameters: !replace {mode: 1, save_every: 1, frames_dir: shots/cam}}}\n", encoding="utf-8")
    scenario = load_scenario(path)
    assert scenario.units["vision"].run_folder_parameters == ("frames_dir",)
    out = tmp_path / "run"
    out.mkdir()
    meta = run_to_folder(scenario, out, ["test"])
    assert meta["completed"], meta["error"]
    # the frame of initialization, then those published by the camera steps at 0.033 and 0.067 s (one
    # frame of latency: the frame taken at 0.067 s would be published at 0.1 s, the end of the run)
    assert len(list((out / "shots" / "cam").glob("frame_*.png"))) == 3
    assert "camera_frames.png" in meta["plots"]
    memory = run_in_memory(scenario)
    assert memory.summary["completed"] and len(list((out / "shots" / "cam").glob("*.png"))) == 3


@pytest.mark.parametrize("folder", ["../outside", "/tmp/abs", "a/../../b", "bad name"])
def test_a_unit_folder_outside_the_run_folder_is_refused(tmp_path, project_fmus, folder):
    path = tmp_path / "frames.yaml"
    path.write_text(f"extends: {GOLDEN / 'experiment1_short.yaml'}\n"
                    f"units: {{vision: {{parameters: {{frames_dir: '{folder}'}}}}}}\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="units.vision.parameters.frames_dir.*inside the run folder"):
        load_scenario(path, build=False)


def test_the_pacer_percentile_is_numpys_without_storing_every_period():
    from telecosim.orchestrator.core.observers import percentile_with_zeros
    rng = np.random.default_rng(3)
    for n, misses in ((1000, 0), (1000, 5), (1000, 30), (7, 7), (1, 1), (250, 3)):
        late = np.zeros(n)
        late[rng.choice(n, misses, replace=False)] = rng.uniform(1e-6, 1e-2, misses)
        got = percentile_with_zeros(np.sort(late[late > 0]), n, 99)
        assert got == pytest.approx(float(np.percentile(late, 99)), rel=1e-12, abs=0.0)
