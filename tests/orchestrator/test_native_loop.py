"""The native inner loop (orchestrator/core/native_loop): the same recordings as the Python loop, byte for byte.

Each case runs one scenario twice in this process, once with every tick in Python
(``native_loop=False``) and once with the C loop, and compares the recorded files byte for
byte, the run summaries (channel statistics, errors) and that the C loop really stepped the run.
"""
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.core import native_loop
from telecosim.orchestrator.core.execution import run
from telecosim.orchestrator.core.recorder import METADATA_FILE, MemoryRecorder, Recorder
from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
from telecosim.orchestrator.core.scenario import ScenarioError

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parents[1] / "scenarios"


@pytest.fixture(scope="module", autouse=True)
def library(project_fmus):
    path, _ = native_loop.build()
    return path


def scenario_copy(tmp_path, source: Path, seconds: float, substitutions=()) -> Path:
    text = re.sub(r"^duration:.*$", f"duration: {seconds}", source.read_text(encoding="utf-8"), count=1, flags=re.M)
    for pattern, replacement in substitutions:
        text, count = re.subn(pattern, replacement, text, flags=re.M)
        assert count, pattern
    path = tmp_path / source.name
    path.write_text(text, encoding="utf-8")
    return path


def recorded(out: Path) -> dict:
    """Every file the run wrote (the recording, saved frames in subfolders) but the metadata."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name != METADATA_FILE}


def run_both(tmp_path, path: Path, tag="", **options):
    """(summary, recorded files) of the Python loop, then of the native loop (run with ``options``).
    The units' folder parameters (Vision's frames_dir) point into each run's folder."""
    results = []
    for native in (False, True):
        scenario = load_scenario(path)
        out = tmp_path / f"run{tag}-{'native' if native else 'python'}"
        out.mkdir()
        summary = run(in_run_folder(scenario, out), [Recorder(out, scenario)], native_loop=native,
                      **(options if native else {}))
        results.append((summary, recorded(out)))
    return results


TEMP_FOLDER = re.compile(r"telecosim-fmus-[^/]+")   # each run extracts its FMUs into a fresh folder


def assert_same(results, rows_in_c=True):
    (py, py_files), (c, c_files) = results
    assert py["native_loop"]["used"] is False
    assert c["native_loop"]["used"] is True, c["native_loop"]
    assert c["native_loop"]["rows_in_c"] is rows_in_c
    assert py_files.keys() == c_files.keys() and py_files
    for name in py_files:
        assert py_files[name] == c_files[name], f"{name} differs"
    for key in ("completed", "failed_unit", "failed_time", "channels"):
        assert py[key] == c[key], key
    assert TEMP_FOLDER.sub("", py["error"] or "") == TEMP_FOLDER.sub("", c["error"] or ""), "error"


# the channel models the C loop reproduces: jitter, Gilbert-Elliott (haptic_loop), reorder with
# Bernoulli loss, a unit-to-unit link and a zero-delay link with a counter (delayed_position),
# Jacobi exchange, recorded inputs (an FMI get from C: a Real and an Integer one)
REORDER = (r"uplink: \{delay: 0\.3\}.*$",
           "uplink: {delay: 0.05, jitter: 0.03, order: reorder, loss: {model: bernoulli, p: 0.2}}")
RECORD_INPUTS = (r"echo\.x_M\]", "echo.x_M, master.tau_h, pspm.packet_count]")
CASES = {
    "haptic_loop": (SCENARIOS / "haptic_loop.yaml", ()),
    "haptic_loop_pspm_off_jacobi": (SCENARIOS / "haptic_loop_pspm_off.yaml", ((r"^name:", "exchange: jacobi\nname:"),)),
    "delayed_position_pspm_off": (SCENARIOS / "stability" / "delayed_position_pspm_off.yaml", ()),
    "delayed_position_reorder_bernoulli": (SCENARIOS / "stability" / "delayed_position_pspm_off.yaml",
                                           (REORDER, RECORD_INPUTS)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_recordings_identical_byte_for_byte(tmp_path, case):
    source, substitutions = CASES[case]
    assert_same(run_both(tmp_path, scenario_copy(tmp_path, source, 3.0, substitutions)))


def test_pspm_on_over_a_delay_identical(tmp_path):
    """delayed_position_pspm_on extends the _off file: the copy keeps its base beside it."""
    scenario_copy(tmp_path, SCENARIOS / "stability" / "delayed_position_pspm_off.yaml", 3.0)
    path = scenario_copy(tmp_path, SCENARIOS / "stability" / "delayed_position_pspm_on.yaml", 3.0,
                         ((r"^name:", "duration: 3.0\nname:"),))
    assert_same(run_both(tmp_path, path))


def test_native_stretches_between_python_steps_identical(tmp_path, monkeypatch):
    """Experiment 1 with the Python units out of the group (native_loop_python=False) and every
    stretch taken natively: the haptic ticks between robot steps (in Python) run in C and the
    link state moves back and forth."""
    golden = HERE.parents[0] / "fixtures" / "golden" / "experiment1_short.yaml"
    base = (SCENARIOS / "variants" / "experiment1_box_limits.yaml").as_posix()
    path = scenario_copy(tmp_path, golden, 0.4, ((r"^extends:.*$", f"extends: {base}"),
                                                 (r"^record:\n  every: 0.01", "record:\n  every: 0.002")))
    monkeypatch.setattr(native_loop, "MIN_UNIT_STEPS", 1)
    stretches = []
    monkeypatch.setattr(native_loop.NativeLoop, "run", lambda self, n0, n1, run=native_loop.NativeLoop.run:
                        (stretches.append(n1 - n0), run(self, n0, n1))[1])
    results = run_both(tmp_path, path, native_loop_python=False)
    assert_same(results, rows_in_c=False)   # it records the controllers' inputs: rows in Python
    assert len(stretches) > 50 and max(stretches) >= 2
    assert results[1][0]["native_loop"]["outside"]["cell"] == "runs Python (native_loop_python off)"


# ------------------------------------------------------------------ Python units in the C loop

EXPERIMENT1_UNITS = ["master", "pspm", "operator", "cell", "vision", "gripper", "camera", "cues"]


def counted_stretches(monkeypatch) -> list:
    stretches = []
    monkeypatch.setattr(native_loop.NativeLoop, "run", lambda self, n0, n1, run=native_loop.NativeLoop.run:
                        (stretches.append((n0, n1)), run(self, n0, n1))[1])
    return stretches


LOSSY_LINKS = [(r"^  (up|down)link: \{delay: 0\.0\}",
                r"  \1link: {delay: 0.05, jitter: 0.01, order: reorder, loss: {model: bernoulli, p: 0.1}}")]


@pytest.mark.parametrize("images", ["rendered", "projected", "projected, lossy links"])
def test_experiment1_with_every_unit_in_the_c_loop_identical(tmp_path, monkeypatch, images):
    """Experiment 1 as shipped (Vision rendering in its worker process, worker: 2), 0.5 s, the same
    with projected markers (mode 0), and with delay, jitter, reordering and loss on both links (sent
    and received by Python units): every unit, the Python ones too, is stepped by the C loop in
    stretches of about MAX_PYTHON_STEPS Python steps, rows every robot step built in C."""
    substitutions = [(r"^record:\n  every: 0.01", "record:\n  every: 0.002")]
    if images != "rendered":
        substitutions.append((r"worker: 2\}", "worker: 2, mode: 0}"))
    if "lossy" in images:
        substitutions += LOSSY_LINKS
    path = scenario_copy(tmp_path, SCENARIOS / "experiment1.yaml", 0.5, substitutions)
    stretches = counted_stretches(monkeypatch)
    results = run_both(tmp_path, path)
    assert_same(results)
    assert results[1][0]["native_loop"]["units"] == EXPERIMENT1_UNITS
    assert results[1][0]["native_loop"]["outside"] == {}
    ticks = [n1 - n0 for n0, n1 in stretches]
    assert sum(ticks) == 1500 and max(ticks) == 378 == native_loop.stretch_ticks([6, 6, 6, 6, 100])
    assert any(name.startswith("frames/") for name in results[0][1]) is (images == "rendered")
    channels = results[1][0]["channels"]
    if "lossy" in images:
        assert all(c["lost"] > 0 and c["delivered"] > 0 for c in channels.values()), channels


def test_a_stretch_with_python_units_is_bounded_by_their_steps():
    assert native_loop.stretch_ticks([]) == native_loop.MAX_STRETCH
    assert native_loop.stretch_ticks([1]) == native_loop.MAX_PYTHON_STEPS
    assert native_loop.stretch_ticks([2, 2]) == native_loop.MAX_PYTHON_STEPS
    assert native_loop.stretch_ticks([10**6]) == native_loop.MAX_STRETCH


@pytest.fixture(scope="module")
def pyprobe_fmu(tmp_path_factory):
    from telecosim.fmus.builder.python import build_python
    from telecosim.fmus.spec import load_spec
    spec = load_spec(HERE.parent / "fixtures" / "units" / "PyProbe" / "unit.yaml")
    return build_python(spec, tmp_path_factory.mktemp("pyprobe") / "PyProbe.fmu", "0.0.0-test")


def pyprobe_scenario(tmp_path, probe_fmu, pyprobe_fmu, p_parameters="{}"):
    """A Python unit p (2 ms) between native units a (1 ms, a noisy scripted input) and c (3 ms,
    behind a lossy link), its Real and Integer outputs and its input recorded."""
    path = tmp_path / "pyprobe.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: pyprobe
        duration: 0.4
        base_step: 0.001
        units:
          a: {{fmu: {probe_fmu}, step: 0.001}}
          p: {{fmu: {pyprobe_fmu}, step: 0.002, parameters: {p_parameters}}}
          c: {{fmu: {probe_fmu}, step: 0.003}}
        channels:
          net: {{delay: 0.004, jitter: 0.002, order: reorder, loss: {{model: bernoulli, p: 0.3}}}}
        connections:
          - a.y -> p.u
          - {{from: p.y, to: c.u, channel: net}}
        inputs:
          - to: a.u
            signal: {{type: sum, terms: [{{type: table, times: [0.0, 10.0], values: [0.0, 10.0]}},
                                         {{type: noise, std: 0.1}}]}}
        record: {{every: 0.002, signals: [a.y, p.u, p.y, p.steps, p.t_end, c.y, c.steps]}}
        """), encoding="utf-8")
    return path


def test_a_python_unit_in_the_c_loop_identical(tmp_path, probe_fmu, pyprobe_fmu):
    results = run_both(tmp_path, pyprobe_scenario(tmp_path, probe_fmu, pyprobe_fmu))
    assert_same(results)
    assert results[1][0]["native_loop"]["units"] == ["a", "p", "c"]


def test_with_every_unit_in_the_group_the_links_stay_in_c(tmp_path, probe_fmu, pyprobe_fmu, monkeypatch):
    """A progress bar looks every 2 ticks (3 unit steps: fewer than MIN_UNIT_STEPS). With every unit
    in the group each of those stretches still runs in C and the link state goes back to Python
    only at the end; the rows are the Python loop's."""
    from telecosim.orchestrator.core.observers import Progress
    releases = []
    release = native_loop.NativeLoop.release_links
    monkeypatch.setattr(native_loop.NativeLoop, "release_links",
                        lambda self: (releases.append(self.sim.tick), release(self))[1])
    stretches = counted_stretches(monkeypatch)
    path = pyprobe_scenario(tmp_path, probe_fmu, pyprobe_fmu)
    rows, looks = {}, []
    for native in (False, True):
        scenario = load_scenario(path)
        recorder = MemoryRecorder(scenario)
        progress = Progress(looks.append, scenario.duration_ticks)
        assert run(scenario, [recorder, progress], native_loop=native)["completed"]
        rows[native] = recorder.data
    assert rows[True].tobytes() == rows[False].tobytes()
    assert looks[:200] == looks[200:] == list(range(2, 401, 2))
    assert stretches == [(n, n + 2) for n in range(0, 400, 2)]
    assert len(releases) == 1, "the links went back to Python before the end"


def test_a_python_unit_raising_mid_stretch_stops_the_run_with_the_python_loop_message(
        tmp_path, probe_fmu, pyprobe_fmu):
    results = run_both(tmp_path, pyprobe_scenario(tmp_path, probe_fmu, pyprobe_fmu, "{fail_at: 0.25}"))
    assert_same(results)
    summary = results[1][0]
    assert summary["failed_unit"] == "p" and summary["failed_time"] == pytest.approx(0.25)
    assert "doStep: fmi2DoStep failed with status 3 (error)." in summary["error"]
    assert "RuntimeError: requested failure at t = 0.25" in summary["error"]


def test_a_python_unit_nan_output_stops_the_run_naming_the_variable(tmp_path, probe_fmu, pyprobe_fmu):
    results = run_both(tmp_path, pyprobe_scenario(tmp_path, probe_fmu, pyprobe_fmu, "{nan_at: 0.1}"))
    assert_same(results)
    summary = results[1][0]
    assert summary["failed_unit"] == "p" and summary["failed_time"] == pytest.approx(0.102)
    assert "output 'y' is not finite (nan)" in summary["error"]


# ------------------------------------------------------------------ mixed rates, failures (Probe)

@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    from telecosim.fmus.builder.native import build_native
    from telecosim.fmus.spec import load_spec
    spec = load_spec(HERE.parent / "fixtures" / "units" / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


def probe_scenario(tmp_path, probe_fmu, b_parameters="{}", a_parameters="{}", exchange="gauss-seidel"):
    """Three rates (1, 2, 3 ms: Integer outputs, a scripted direct input, a lossy link between units)."""
    path = tmp_path / "probe.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: probe
        duration: 0.4
        base_step: 0.001
        exchange: {exchange}
        units:
          c: {{fmu: {probe_fmu}, step: 0.003}}
          a: {{fmu: {probe_fmu}, step: 0.001, parameters: {a_parameters}}}
          b: {{fmu: {probe_fmu}, step: 0.002, parameters: {b_parameters}}}
        channels:
          net: {{delay: 0.004, jitter: 0.002, order: reorder, loss: {{model: bernoulli, p: 0.3}}}}
        connections:
          - a.y -> b.u
          - {{from: a.y, to: c.u, channel: net}}
        inputs:
          - to: a.u
            signal: {{type: sum, terms: [{{type: table, times: [0.0, 10.0], values: [0.0, 10.0]}},
                                         {{type: noise, std: 0.1}}]}}
        record: {{every: 0.002}}
        """), encoding="utf-8")
    return path


@pytest.mark.parametrize("exchange", ["gauss-seidel", "jacobi"])
def test_mixed_rates_identical(tmp_path, probe_fmu, exchange):
    assert_same(run_both(tmp_path, probe_scenario(tmp_path, probe_fmu, exchange=exchange)))


def test_a_unit_error_stops_the_run_with_the_python_loop_message(tmp_path, probe_fmu):
    results = run_both(tmp_path, probe_scenario(tmp_path, probe_fmu, b_parameters="{fail_at: 0.25}"))
    assert_same(results)
    summary = results[1][0]
    assert summary["failed_unit"] == "b" and summary["failed_time"] == pytest.approx(0.25)
    assert "doStep: fmi2DoStep failed with status 3 (error)." in summary["error"]
    assert "requested failure" in summary["error"]


def test_a_nan_output_stops_the_run_naming_the_variable(tmp_path, probe_fmu):
    results = run_both(tmp_path, probe_scenario(tmp_path, probe_fmu, a_parameters="{nan_at: 0.1}"))
    assert_same(results)
    summary = results[1][0]
    assert summary["failed_unit"] == "a" and "output 'y' is not finite (nan)" in summary["error"]


# ------------------------------------------------------------------ when it is not used

def test_switched_off_in_the_scenario(tmp_path):
    path = scenario_copy(tmp_path, SCENARIOS / "haptic_loop.yaml", 0.05, ((r"^name:", "native_loop: false\nname:"),))
    summary = run(load_scenario(path), [])
    assert summary["completed"] and summary["native_loop"]["used"] is False
    assert "native_loop: false" in summary["native_loop"]["reason"]


def test_native_loop_must_be_a_boolean(tmp_path):
    path = scenario_copy(tmp_path, SCENARIOS / "haptic_loop.yaml", 0.05, ((r"^name:", "native_loop: 1\nname:"),))
    with pytest.raises(ScenarioError, match="native_loop.*true or false"):
        load_scenario(path)


def test_not_built_falls_back_to_python_and_says_why(tmp_path, monkeypatch):
    missing = tmp_path / "libgrouploop.so"
    reason = native_loop.load_library(missing)
    assert isinstance(reason, str) and "not built" in reason and "telecosim build" in reason
    original = native_loop.load_library
    monkeypatch.setattr(native_loop, "load_library", lambda path=missing: original(path))
    summary = run(load_scenario(scenario_copy(tmp_path, SCENARIOS / "haptic_loop.yaml", 0.05)), [])
    assert summary["completed"] and summary["native_loop"] == {"used": False, "reason": reason}


def test_a_stale_library_is_not_loaded(tmp_path):
    library, _ = native_loop.build(tmp_path)
    (tmp_path / (library.name + ".sha256")).write_text("0" * 64 + "\n", encoding="utf-8")
    reason = native_loop.load_library(library)
    assert isinstance(reason, str) and "older than group_loop.c" in reason


@pytest.mark.parametrize("unit, python", [("MasterDevice", False), ("NetworkChannel", False),
                                          ("GripperController", True)])
def test_python_inside_tells_the_units_that_run_python(tmp_path, project_fmus, unit, python):
    from telecosim.orchestrator.fmi.fmu_loader import safe_extract
    rt = type("Runtime", (), {})()
    rt.loaded = type("Loaded", (), {})()
    rt.loaded.slave = type("Slave", (), {"unzipDirectory": str(safe_extract(project_fmus[unit], tmp_path))})()
    assert native_loop.python_inside(rt) is python


# ------------------------------------------------------------------ scripted signals in batches

SIGNALS = {
    "noise": {"type": "noise", "std": [0.5, 2.0], "mean": 1.0, "start": 0.3},
    "alternating": {"type": "alternating", "amplitude": [1.0, -2.0], "start": 0.1},
    "sum": {"type": "sum", "terms": [{"type": "steps", "times": [0.2, 0.5], "values": [[1, 2], [3, -4]]},
                                     {"type": "sine", "amplitude": 1.0, "frequency": [3.0, 8.0], "start": 0.4},
                                     {"type": "chirp", "amplitude": 1.0, "f0": 1.0, "f1": 9.0, "duration": 0.5},
                                     {"type": "table", "times": [0, 1], "values": [[0, 1], [2, -1]]},
                                     {"type": "square", "amplitude": 2.0, "frequency": 5.0}]},
}


@pytest.mark.parametrize("kind", sorted(SIGNALS))
def test_a_batch_of_samples_equals_the_samples_one_by_one(kind):
    from telecosim.orchestrator.core.waveforms import parse_signal
    from telecosim.orchestrator.core.yamlsource import Mapping

    def mapping(raw):
        if isinstance(raw, dict):
            m = Mapping({k: mapping(v) for k, v in raw.items()})
            m.line, m.file, m.key_lines = 1, "test", {}
            return m
        return [mapping(v) for v in raw] if isinstance(raw, list) else raw
    make = lambda: parse_signal(mapping(SIGNALS[kind]), 2, "test", "signal",  # noqa: E731
                                lambda: np.random.default_rng(5))
    times = np.arange(0, 500) * 0.002
    one_by_one = np.array([make_one.value(t, k) for make_one in [make()] for k, t in enumerate(times)])
    batches = make()
    parts = [batches.values(times[i:i + 37], np.arange(i, min(i + 37, len(times)))) for i in range(0, 500, 37)]
    assert np.concatenate(parts).tobytes() == one_by_one.tobytes()


def test_a_sampler_may_take_the_rows_as_one_block(tmp_path):
    from telecosim.orchestrator.core.recorder import MemoryRecorder

    class BlockRecorder(MemoryRecorder):
        blocks = 0

        def keep_rows(self, block):
            self.blocks += 1
            self._rows.extend(block)

    path = scenario_copy(tmp_path, SCENARIOS / "haptic_loop.yaml", 1.0)
    data = {}
    for native, recorder in ((False, MemoryRecorder), (True, BlockRecorder)):
        scenario = load_scenario(path)
        sampler = recorder(scenario)
        assert run(scenario, [sampler], native_loop=native)["completed"]
        data[native] = sampler.data
    assert sampler.blocks >= 1 and len(data[True]) == 1001
    assert data[True].tobytes() == data[False].tobytes()


def test_python_ticks_between_stretches_hand_over_the_scripted_values(tmp_path, probe_fmu):
    """A Python unit due every 50 ticks splits the run into stretches; the scripted input (every 3
    ticks) is sampled now by Python, now by C, and the native unit must see each sample."""
    path = tmp_path / "mixed.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: mixed
        duration: 0.5
        base_step: 0.001
        units:
          a: {{fmu: {probe_fmu}, step: 0.001}}
          po: {{fmu: PassivityObserver, step: 0.05}}
        inputs:
          - to: a.u
            rate: 0.003
            signal: {{type: noise, std: 1.0}}
        record: {{every: 0.001, signals: [a.y, po.energy_observed]}}
        """), encoding="utf-8")
    results = run_both(tmp_path, path, native_loop_python=False)
    assert_same(results)
    assert results[1][0]["native_loop"]["outside"] == {"po": "runs Python (native_loop_python off)"}
