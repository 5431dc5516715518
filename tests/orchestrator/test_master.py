"""The master through real FMUs: rates, exchange order and latency, failures, determinism."""
import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from telecosim.fmus.builder.native import build_native
from telecosim.fmus.spec import load_spec
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.fmi.fmu_loader import UnsafeArchive, safe_extract
from telecosim.orchestrator.core.recorder import load_signals, recording_path

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parents[1] / "scenarios"


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    spec = load_spec(HERE.parent / "fixtures" / "units" / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


def probe_scenario(tmp_path, probe_fmu, extra_units="", connections="", duration=0.03, inputs=None):
    text = textwrap.dedent(f"""\
        name: probe
        duration: {duration}
        base_step: 0.001
        units:
          c: {{fmu: {probe_fmu}, step: 0.003}}
          a: {{fmu: {probe_fmu}, step: 0.001}}
          b: {{fmu: {probe_fmu}, step: 0.002}}
        {extra_units}
        connections:
          - a.y -> b.u
          - a.y -> c.u
        {connections}
        inputs:
          - to: a.u
            signal: {{type: table, times: [0.0, 10.0], values: [0.0, 10.0]}}   # u(t) = t
        record: {{every: 0.001}}
        """)
    path = tmp_path / "probe.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def run_ok(path, out):
    code = main(["run", str(path), "--out", str(out), "--quiet", "--no-plots"])
    meta = json.loads((out / "metadata.json").read_text(encoding="utf-8"))
    return code, meta


def col(columns, data, name):
    return data[:, columns.index(name)]


def test_rates_and_exchange_order(tmp_path, probe_fmu):
    path = probe_scenario(tmp_path, probe_fmu)
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0 and meta["completed"]
    columns, data = load_signals(tmp_path / "run")
    t = data[:, 0]
    ticks = np.rint(t / 0.001).astype(int)          # row k is recorded after tick k-1
    assert np.array_equal(ticks, np.arange(31))
    # each unit steps at its own rate: number of steps taken by time t
    for unit, period in (("a", 1), ("b", 2), ("c", 3)):
        expected = -(-ticks // period)               # ceil
        assert np.array_equal(col(columns, data, f"{unit}.steps"), expected), unit
        last_start = (expected - 1) * period
        assert np.allclose(col(columns, data, f"{unit}.t_end")[1:], ((last_start + period) * 0.001)[1:])
    # a samples the scripted u(t) = t at the start of its step
    y_a = col(columns, data, "a.y")
    assert np.allclose(y_a[1:], (ticks[1:] - 1) * 0.001)
    # b is listed after a: it sees a's output of the same tick (no added latency)
    y_b = col(columns, data, "b.y")
    b_start = (-(-ticks // 2) - 1) * 2
    assert np.allclose(y_b[1:], b_start[1:] * 0.001)
    # c is listed before a: it sees a's output of the previous tick (one source period)
    y_c = col(columns, data, "c.y")
    c_start = (-(-ticks // 3) - 1) * 3
    assert np.allclose(y_c[1:], np.maximum(c_start[1:] - 1, 0) * 0.001)


def test_unit_error_stops_cleanly_and_keeps_data(tmp_path, probe_fmu):
    path = probe_scenario(tmp_path, probe_fmu, duration=0.1)
    text = path.read_text(encoding="utf-8").replace("b: {fmu: " + str(probe_fmu) + ", step: 0.002}",
                                    "b: {fmu: " + str(probe_fmu) + ", step: 0.002, parameters: {fail_at: 0.05}}")
    path.write_text(text, encoding="utf-8")
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 1
    assert meta["completed"] is False
    assert meta["failed_unit"] == "b" and meta["failed_time"] == pytest.approx(0.05)
    assert "requested failure" in meta["error"]
    columns, data = load_signals(tmp_path / "run")
    assert data[-1, 0] == pytest.approx(0.05), "everything up to the failure is kept"


def test_nan_output_stops_the_run_naming_the_variable(tmp_path, probe_fmu):
    path = probe_scenario(tmp_path, probe_fmu, duration=0.1)
    text = path.read_text(encoding="utf-8").replace("a: {fmu: " + str(probe_fmu) + ", step: 0.001}",
                                    "a: {fmu: " + str(probe_fmu) + ", step: 0.001, parameters: {nan_at: 0.02}}")
    path.write_text(text, encoding="utf-8")
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 1 and not meta["completed"]
    assert meta["failed_unit"] == "a" and "'y'" in meta["error"] and "not finite" in meta["error"]
    assert meta["failed_time"] == pytest.approx(0.021)


@pytest.mark.determinism
def test_haptic_loop_is_deterministic(tmp_path, project_fmus):
    text = (SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8").replace("duration: 20.0", "duration: 3.0")
    path = tmp_path / "short.yaml"
    path.write_text(text, encoding="utf-8")
    for out in ("one", "two"):
        code, meta = run_ok(path, tmp_path / out)
        assert code == 0
    one = recording_path(tmp_path / "one").read_bytes()
    two = recording_path(tmp_path / "two").read_bytes()
    assert one == two and len(one) > 10000
    # a different seed changes the network realisation
    path.write_text(text.replace("seed: 42", "seed: 43"), encoding="utf-8")
    run_ok(path, tmp_path / "three")
    assert recording_path(tmp_path / "three").read_bytes() != one


def test_run_folder_never_overwritten(tmp_path, probe_fmu):
    path = probe_scenario(tmp_path, probe_fmu)
    runs = tmp_path / "runs"
    for _ in range(2):
        assert main(["run", str(path), "--runs-dir", str(runs), "--quiet", "--no-plots"]) == 0
    folders = sorted(p.name for p in runs.iterdir())
    assert len(folders) == 2 and folders[0] != folders[1]


def test_metadata_contents(tmp_path, probe_fmu):
    path = probe_scenario(tmp_path, probe_fmu)
    code, meta = run_ok(path, tmp_path / "run")
    assert meta["seed"] == 0 and meta["scenario_text"] == path.read_text(encoding="utf-8")
    assert meta["packages"]["fmpy"] and meta["real_time_factor"] > 0
    assert set(meta["fmus"]) == {"a", "b", "c"} and len(meta["fmus"]["a"]["sha256"]) == 64


@pytest.mark.parametrize("entry", ["../evil.txt", "/abs/evil.txt", "a/../../evil.txt"])
def test_safe_extract_refuses_traversal(tmp_path, entry):
    import zipfile
    fmu = tmp_path / "evil.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", "<x/>")
        zf.writestr(entry, "gotcha")
    with pytest.raises(UnsafeArchive):
        safe_extract(fmu, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()
    assert not any((tmp_path / "out").rglob("evil.txt"))


def test_safe_extract_refuses_symlinks(tmp_path):
    import stat
    import zipfile
    fmu = tmp_path / "link.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        info = zipfile.ZipInfo("resources/link")
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        zf.writestr(info, "/etc/passwd")
    with pytest.raises(UnsafeArchive):
        safe_extract(fmu, tmp_path / "out")


def test_realtime_pacing_follows_the_wall_clock(tmp_path, probe_fmu):
    import time as _time
    path = probe_scenario(tmp_path, probe_fmu, duration=0.3)
    t0 = _time.perf_counter()
    code = main(["run", str(path), "--out", str(tmp_path / "rt"), "--quiet", "--no-plots", "--realtime"])
    wall = _time.perf_counter() - t0
    meta = json.loads((tmp_path / "rt" / "metadata.json").read_text(encoding="utf-8"))
    assert code == 0 and meta["realtime"]["periods"] == 300
    # pacing never runs ahead of the wall clock (it may fall behind on a loaded machine: counted as misses)
    assert meta["simulated_time_s"] / meta["wall_time_s"] <= 1.01
    assert wall >= 0.3
    assert 0 <= meta["realtime"]["deadline_misses"] <= 300
    # pacing only delays: the recording (off the stepping thread when paced) is the unpaced one
    assert main(["run", str(path), "--out", str(tmp_path / "free"), "--quiet", "--no-plots"]) == 0
    paced, free = (recording_path(tmp_path / d).read_bytes() for d in ("rt", "free"))
    assert len(load_signals(tmp_path / "rt")[1]) > 100 and paced == free
    # ... and so is the CSV, written in short chunks when paced
    for d, pace in (("rt_csv", ["--realtime"]), ("free_csv", [])):
        assert main(["run", str(path), "--out", str(tmp_path / d), "--quiet", "--no-plots", "--format", "csv"] + pace) == 0
    paced, free = ((tmp_path / d / "signals.csv").read_bytes() for d in ("rt_csv", "free_csv"))
    assert paced.count(b"\n") > 1 + 100 and paced == free


def test_messages_reach_the_unit_that_sent_them(tmp_path, probe_fmu):
    """fmpy's logger proxy is one callback for the process; messages are routed by instance name (issue 13)."""
    path = probe_scenario(tmp_path, probe_fmu, duration=0.1)
    text = path.read_text(encoding="utf-8").replace("a: {fmu: " + str(probe_fmu) + ", step: 0.001}",
                                    "a: {fmu: " + str(probe_fmu) + ", step: 0.001, parameters: {fail_at: 0.03}}")
    path.write_text(text, encoding="utf-8")        # a is instantiated before b: the proxy's callback is b's
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 1 and meta["failed_unit"] == "a"
    assert "requested failure at t = 0.03" in meta["error"], "the failing unit's own reason is quoted"
    assert any(line.startswith("[a] ERROR:") and "requested failure" in line for line in meta["log"]), meta["log"]
    assert not any(line.startswith("[b] ERROR") for line in meta["log"])


def test_jacobi_exchange_feeds_every_unit_the_values_before_the_tick(tmp_path, probe_fmu):
    """exchange: jacobi (libcosim's order): b, listed after a, now sees a's output of the previous tick."""
    path = probe_scenario(tmp_path, probe_fmu)
    path.write_text(path.read_text(encoding="utf-8").replace("base_step: 0.001", "base_step: 0.001\nexchange: jacobi"), encoding="utf-8")
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0
    columns, data = load_signals(tmp_path / "run")
    ticks = np.rint(data[:, 0] / 0.001).astype(int)
    y_b, y_c = col(columns, data, "b.y"), col(columns, data, "c.y")
    b_start = (-(-ticks // 2) - 1) * 2
    c_start = (-(-ticks // 3) - 1) * 3
    assert np.allclose(y_b[1:], np.maximum(b_start[1:] - 1, 0) * 0.001), "one tick of latency, listed after a"
    assert np.allclose(y_c[1:], np.maximum(c_start[1:] - 1, 0) * 0.001), "the same as before for c"
    assert main(["validate", str(path)]) == 0
    path.write_text(path.read_text(encoding="utf-8").replace("exchange: jacobi", "exchange: parallel"), encoding="utf-8")
    assert main(["validate", str(path)]) == 2
