"""Foreign FMUs (issue 29): every FMI 3.0 variable type, an FMU's own request to stop, and cleanup that follows
the FMI state machines of both versions.

The FMUs are hand-written in C (tests/fixtures/units/Foreign3, Stair3, Stair2), standing for the Modelica
Reference FMUs and other tools' FMUs: Foreign3 has a variable of each FMI 3.0 type (Enumeration, Int8..UInt64,
Float32, Boolean, String, Binary, a fixed 2x3 array, an array sized by a structural parameter, an unused periodic
Clock, an unused Float32 local); Stair3 (the same binary) and Stair2 count seconds and ask the host to end the
simulation at ``stop_at``. Each checks every call against its version's state machine and logs the illegal ones
(``TELECOSIM_CALL_LOG``); ``TELECOSIM_FAIL`` makes a chosen call fail.
"""
import json
import subprocess
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from telecosim.fmus.builder.native import fmi_include_dir
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.front.runner import load_scenario

UNITS = Path(__file__).resolve().parents[1] / "fixtures" / "units"
INT_TYPES = {"i8": (-2**7, 2**7 - 1), "u8": (0, 2**8 - 1), "i16": (-2**15, 2**15 - 1), "u16": (0, 2**16 - 1),
             "i32": (-2**31, 2**31 - 1), "u32": (0, 2**32 - 1), "i64": (-2**63, 2**63 - 1), "u64": (0, 2**64 - 1)}


def _fmu(work: Path, name: str, sources: list[Path], description: Path, platform: str) -> Path:
    binary = work / f"{name}.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-Wno-unused-parameter",
                    "-I", str(fmi_include_dir()), "-I", str(sources[0].parent), *map(str, sources),
                    "-o", str(binary), "-lm"], check=True)
    fmu = work / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(description, "modelDescription.xml")
        zf.write(binary, f"binaries/{platform}/{name}.so")
    return fmu


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    work = tmp_path_factory.mktemp("fmi3_import")
    sources3 = [UNITS / "Foreign3" / "foreign3.c", UNITS / "Foreign3" / "stubs3.c"]
    return {"Foreign3": _fmu(work, "Foreign3", sources3, UNITS / "Foreign3" / "modelDescription.xml", "x86_64-linux"),
            "Stair3": _fmu(work, "Stair3", sources3, UNITS / "Stair3" / "modelDescription.xml", "x86_64-linux"),
            "Stair2": _fmu(work, "Stair2", [UNITS / "Stair2" / "stair2.c"], UNITS / "Stair2" / "modelDescription.xml",
                           "linux64")}


@pytest.fixture
def call_log(tmp_path, monkeypatch):
    """The file every fixture FMU logs its calls to; read() gives its lines."""
    path = tmp_path / "calls.log"
    monkeypatch.setenv("TELECOSIM_CALL_LOG", str(path))
    monkeypatch.delenv("TELECOSIM_FAIL", raising=False)
    return lambda: path.read_text(encoding="utf-8").splitlines() if path.exists() else []


def scenario(tmp_path, fmus, body, name="fmi3"):
    text = f"name: {name}\n" + textwrap.dedent(body)
    for key, fmu in fmus.items():
        text = text.replace(key.upper(), str(fmu))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def run_ok(path, out):
    code = main(["run", str(path), "--out", str(out), "--quiet", "--no-plots"])
    return code, json.loads((out / "metadata.json").read_text(encoding="utf-8"))


def col(columns, data, name):
    return data[:, columns.index(name)]


def simulation(tmp_path, fmus, body):
    return master.Simulation(load_scenario(scenario(tmp_path, fmus, body), build=False))


# ---------------------------------------------------------------- types

def test_an_fmu_with_every_type_loads_when_the_scenario_uses_one_variable(tmp_path, fmus, capsys):
    path = scenario(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1}
        record: {signals: [a.x]}
        """)
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0 and meta["completed"], meta["error"]
    columns, data = load_signals(tmp_path / "run")
    assert np.allclose(col(columns, data, "a.x"), [0.0, 0.1, 0.2, 0.3])


def test_enumeration_output_and_input_are_int64(tmp_path, fmus):
    """An Enumeration is read and written with fmi3Get/SetInt64, its default recording included."""
    path = scenario(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1, parameters: {mode: Fast}}
          b: {fmu: FOREIGN3, step: 0.1, start: {e_in: Slow}}
        connections:
          - a.mode_out -> b.e_in
        """)
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "run")
    assert np.all(col(columns, data, "a.mode_out") == 3)
    assert np.all(col(columns, data, "b.e_echo") == 3)        # set from a in initialization, then every step
    assert np.all(col(columns, data, "b.mode_out") == 1)
    assert meta["recording"]["enumerations"]["a.mode_out"]["items"] == {"1": "Off", "2": "Slow", "3": "Fast"}


INTEGERS = """\
    duration: 0.3
    units:
      a: {fmu: FOREIGN3, step: 0.1, start: START}
      b: {fmu: FOREIGN3, step: 0.1}
    connections: CONNECTIONS
    """


def test_every_integer_width_connects_exactly(tmp_path, fmus):
    """<T>_out = <T>_in + steps; a's top-of-range start values reach b unchanged, 64-bit ones too (no float64)."""
    start = {f"{t}_in": hi - 10 for t, (lo, hi) in INT_TYPES.items()}
    body = INTEGERS.replace("START", json.dumps(start)).replace(
        "CONNECTIONS", json.dumps([f"a.{t}_out -> b.{t}_in" for t in INT_TYPES]))
    sim = simulation(tmp_path, fmus, body)
    try:
        sim.load()
        for n in range(3):
            sim.step_tick(n)
        for t, (lo, hi) in INT_TYPES.items():
            a, b = (sim.units[u].loaded.block_of(f"{t}_out") for u in "ab")
            assert int(a.read()[0]) == hi - 10 + 3, t
            # b stepped after a in each tick: b's input is a's output of the same tick (hi - 10 + n + 1)
            assert int(b.read()[0]) == hi - 10 + 3 + 3, t
    finally:
        sim.close()


@pytest.mark.parametrize("source, target, lossy", [("a.i8_out", "b.i16_in", False), ("a.u16_out", "b.i32_in", False),
                                                   ("a.i32_out", "b.i64_in", False), ("a.f32_out", "b.vec_in[1]", False),
                                                   ("a.u8_out", "b.f32_in", False), ("a.b_out", "b.i8_in", False),
                                                   ("a.i16_out", "b.i8_in", True), ("a.i8_out", "b.u8_in", True),
                                                   ("a.x", "b.f32_in", True), ("a.x", "b.i32_in", True),
                                                   ("a.i64_out", "b.x_in_real", True), ("a.u64_out", "b.i64_in", True)])
def test_a_lossy_connection_is_refused_unless_asked(tmp_path, fmus, capsys, source, target, lossy):
    if target == "b.x_in_real":
        target = "b.vec_in[2]"
    body = f"""\
        duration: 0.2
        units:
          a: {{fmu: FOREIGN3, step: 0.1}}
          b: {{fmu: FOREIGN3, step: 0.1}}
        connections:
          - CONNECTION
        """
    plain = scenario(tmp_path, fmus, body.replace("CONNECTION", f"{source} -> {target}"), "plain")
    assert main(["validate", str(plain)]) == (2 if lossy else 0)
    err = capsys.readouterr().err
    if lossy:
        assert "connections[0]" in err and "types: convert" in err, err
    asked = scenario(tmp_path, fmus, body.replace("CONNECTION", f"{{from: '{source}', to: '{target}', types: convert}}"),
                     "asked")
    assert main(["validate", str(asked)]) == 0, capsys.readouterr().err


def test_a_converted_value_is_rounded_and_one_out_of_range_fails_the_run(tmp_path, fmus):
    body = """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1, start: {i16_in: START}}
          b: {fmu: FOREIGN3, step: 0.1}
        connections:
          - {from: a.i16_out, to: b.i8_in, types: convert}
          - {from: a.x, to: b.i32_in, types: convert}
        record: {every: 0.1}
        """
    code, meta = run_ok(scenario(tmp_path, fmus, body.replace("START", "100"), "fits"), tmp_path / "fits")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "fits")
    steps = np.arange(4)
    assert np.array_equal(col(columns, data, "b.i8_out")[1:], (100 + steps + steps)[1:])
    assert np.array_equal(col(columns, data, "b.i32_out")[1:], (np.rint(steps * 0.1) + steps)[1:])
    code, meta = run_ok(scenario(tmp_path, fmus, body.replace("START", "126"), "over"), tmp_path / "over")
    assert code == 1 and not meta["completed"]
    assert "a.i16_out" in meta["error"] and "128" in meta["error"] and "Int8" in meta["error"]


def test_float32_boolean_string_and_binary_connect(tmp_path, fmus):
    sim = simulation(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1, start: {f32_in: 0.1, s_in: "ü", bin_in: "0102ff", b_in: true}}
          b: {fmu: FOREIGN3, step: 0.1}
        connections:
          - a.f32_out -> b.f32_in
          - a.s_out -> b.s_in
          - a.bin_out -> b.bin_in
          - a.b_out -> b.b_in
        """)
    try:
        sim.load()
        sim.step_tick(0)
        a, b = sim.units["a"], sim.units["b"]
        f32 = np.float32(0.1) * np.float32(3)
        assert b.outputs[b.out_index["f32_out"]] == float(np.float32(3) * f32)    # Float32 arithmetic, exact
        assert a.outputs[a.out_index["b_out"]] == 0.0 and b.outputs[b.out_index["b_out"]] == 1.0
        assert b.texts[b.text_index["s_out"]] == "ü!!"
        assert a.texts[a.text_index["bin_out"]] == bytes.fromhex("ff0201")
        assert b.texts[b.text_index["bin_out"]] == bytes.fromhex("0102ff")
    finally:
        sim.close()


def test_arrays_connect_whole_and_element_wise_and_are_recorded_as_columns(tmp_path, fmus):
    path = scenario(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1}
          b: {fmu: FOREIGN3, step: 0.1, start: {vec_in: [1, 2, 3, 4]}}
        connections:
          - a.arr_out -> b.arr_in
          - a.vec_out[3] -> b.vec_in[2]
        record: {signals: [a.arr_out, b.arr_echo, a.vec_out, b.vec_sum], every: 0.1}
        """)
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "run")
    t = data[:, 0]
    names = [f"arr_out[{r},{c}]" for r in (1, 2) for c in (1, 2, 3)]
    assert [c for c in columns if c.startswith("a.arr_out")] == [f"a.{n}" for n in names]
    for r in (1, 2):
        for c in (1, 2, 3):
            assert np.allclose(col(columns, data, f"a.arr_out[{r},{c}]"), 10 * r + c + t)
            assert np.allclose(col(columns, data, f"b.arr_echo[{r},{c}]"), 10 * r + c + t)   # a before b
    assert [c for c in columns if c.startswith("a.vec_out")] == [f"a.vec_out[{i}]" for i in (1, 2, 3, 4)]  # n = 4
    assert np.allclose(col(columns, data, "b.vec_sum"), 1 + (3 + t) + 3 + 4)   # element 2 from a, the others held


def test_a_structural_parameter_is_not_a_parameter_to_set(tmp_path, fmus, capsys):
    path = scenario(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1, parameters: {n: 3}}
        """)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "units.a.parameters.n" in err and "structuralParameter" in err


def test_a_clock_is_refused_only_when_used(tmp_path, fmus, capsys):
    """A Clock has no value to record (its clocked variables do: tests/orchestrator/test_fmi3_clocks.py)."""
    path = scenario(tmp_path, fmus, """\
        duration: 0.3
        units:
          a: {fmu: FOREIGN3, step: 0.1}
        record: {signals: [a.x, a.tick]}
        """)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "record.signals[1]" in err and "a.tick is a Clock" in err and "a Clock has none" in err


# ---------------------------------------------------------------- the FMU asks to stop

@pytest.mark.parametrize("stair", ["Stair3", "Stair2"])
def test_the_fmus_request_to_stop_ends_the_run_normally_with_its_last_sample(tmp_path, fmus, call_log, stair):
    path = scenario(tmp_path, fmus, f"""\
        duration: 20.0
        units:
          s: {{fmu: {stair.upper()}, step: 0.2}}
        record: {{every: 0.6}}
        """)
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0 and meta["completed"] and meta["error"] is None
    assert meta["terminated"]["unit"] == "s" and meta["terminated"]["time"] == pytest.approx(10.0)
    assert "asked" in meta["terminated"]["reason"]
    columns, data = load_signals(tmp_path / "run")
    t, counter = data[:, 0], col(columns, data, "s.counter")
    assert t[-1] == pytest.approx(10.0) and counter[-1] == 10              # the last sample, off the 0.6 s grid
    assert np.allclose(t[:-1], np.arange(len(t) - 1) * 0.6)
    assert np.array_equal(counter[:-1], np.floor(t[:-1] + 1e-9))
    assert meta["simulated_time_s"] == pytest.approx(10.0)
    log = call_log()
    assert not [line for line in log if "ILLEGAL" in line], log
    prefix = "fmi3" if stair == "Stair3" else "fmi2"
    assert [line.split()[1] for line in log[-2:]] == [f"{prefix}Terminate", f"{prefix}FreeInstance"]


# ---------------------------------------------------------------- cleanup follows the state machines

CLEANUP = """\
    duration: 1.0
    units:
      a: {fmu: STAIR, step: 0.1}
      b: {fmu: STAIR, step: 0.1}
    """


@pytest.mark.parametrize("stair, failure, terminated", [
    ("Stair3", "b:fmi3EnterInitializationMode=3", ""),      # a is in Initialization Mode: FreeInstance only
    ("Stair3", "b:fmi3ExitInitializationMode=3", "a"),      # a left it before b failed: a terminates
    ("Stair3", "a:fmi3DoStep@0.5=3", "b"),                   # a in error: FreeInstance only; b terminates
    ("Stair3", "a:fmi3DoStep@0.5=4", "b"),
    ("Stair3", "a:fmi3GetInt32@0=3", ""),
    ("Stair2", "b:fmi2EnterInitializationMode=3", ""),
    ("Stair2", "a:fmi2DoStep@0.5=3", "b"),
    ("Stair2", "a:fmi2DoStep@0.5=4", "b"),
    ("Stair3", "", "ab"),                                    # a whole run: both terminate
    ("Stair2", "", "ab")])
def test_cleanup_makes_no_call_the_state_machine_forbids(tmp_path, fmus, call_log, monkeypatch, stair, failure,
                                                         terminated):
    if failure:
        monkeypatch.setenv("TELECOSIM_FAIL", failure)
    path = scenario(tmp_path, fmus, CLEANUP.replace("STAIR", stair.upper()))
    code, meta = run_ok(path, tmp_path / "run")
    assert code == (1 if failure else 0)
    log = call_log()
    assert not [line for line in log if "ILLEGAL" in line], log
    prefix = "fmi3" if stair == "Stair3" else "fmi2"
    for unit in "ab":
        calls = [line.split()[1] for line in log if line.startswith(f"{unit} ")]
        assert calls[-1] == f"{prefix}FreeInstance", (unit, calls)
        assert calls.count(f"{prefix}FreeInstance") == 1
        assert (f"{prefix}Terminate" in calls) == (unit in terminated), (unit, calls)
