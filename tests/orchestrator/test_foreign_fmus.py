"""A foreign FMU of every FMI 2.0 type: written by hand in C, not through the project's unit layer.

tests/fixtures/units/Foreign holds its modelDescription.xml and foreign.c; the fixture below
compiles and zips it. It has a unit-less Real output, a stair counter (Integer, +1 every
`period` s), Enumeration, String and Boolean parameters/outputs, and an echo of an input of
each type (issue 14, item 6).
"""
import json
import subprocess
import textwrap
import zipfile
from pathlib import Path

import fmpy
import fmpy.validation
import numpy as np
import pytest

from telecosim.fmus.builder.native import fmi_include_dir
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.runner import load_scenario

SOURCE = Path(__file__).resolve().parents[1] / "fixtures" / "units" / "Foreign"


@pytest.fixture(scope="module")
def foreign_fmu(tmp_path_factory):
    work = tmp_path_factory.mktemp("foreign")
    binary = work / "Foreign.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Werror", "-I", str(fmi_include_dir()),
                    str(SOURCE / "foreign.c"), "-o", str(binary), "-lm"], check=True)
    fmu = work / "Foreign.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(SOURCE / "modelDescription.xml", "modelDescription.xml")
        zf.write(binary, "binaries/linux64/Foreign.so")
    return fmu


def scenario(tmp_path, fmu, body, name="foreign"):
    """A scenario file in tmp_path: ``name`` and ``body``, FMU standing for the foreign FMU's path."""
    text = f"name: {name}\n" + textwrap.dedent(body).replace("FMU", str(fmu))
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


TWO_UNITS = """\
    duration: 2.0
    units:
      a: {fmu: FMU, step: 0.1, parameters: {mode: Fast, label: hello}}
      b: {fmu: FMU, step: 0.01}
    connections:
      - a.stair -> b.i_in
      - a.odd -> b.b_in
      - a.mode_out -> b.e_in
      - a.label_out -> b.s_in
      - a.r_echo -> b.r_in
    record: {every: 0.01}
    """


def run_ok(path, out):
    code = main(["run", str(path), "--out", str(out), "--quiet", "--no-plots"])
    return code, json.loads((out / "metadata.json").read_text(encoding="utf-8"))


def col(columns, data, name):
    return data[:, columns.index(name)]


def test_the_foreign_fmu_is_a_valid_fmi_2_fmu(foreign_fmu):
    assert fmpy.validation.validate_fmu(str(foreign_fmu)) == []


def test_validates_and_runs(tmp_path, foreign_fmu, capsys):
    path = scenario(tmp_path, foreign_fmu, TWO_UNITS)
    assert main(["validate", str(path)]) == 0
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0 and meta["completed"], meta["error"]


def test_enumeration_start_by_name_and_by_number(tmp_path, foreign_fmu):
    for mode, expected in (("Slow", 2), (3, 3), ("'Off'", 1)):
        path = scenario(tmp_path, foreign_fmu, f"""\
            duration: 0.3
            units:
              a: {{fmu: FMU, step: 0.1, parameters: {{mode: {mode}}}, start: {{e_in: Fast}}}}
            """)
        out = tmp_path / f"run-{mode}"
        code, meta = run_ok(path, out)
        assert code == 0, meta["error"]
        columns, data = load_signals(out)
        assert np.all(col(columns, data, "a.mode_out") == expected)
        assert np.all(col(columns, data, "a.e_echo") == 3)


@pytest.mark.parametrize("section, field, value", [("parameters", "mode", "Medium"), ("parameters", "mode", 7),
                                                   ("start", "e_in", "fast"), ("parameters", "mode", "Off")])
def test_a_bad_enumeration_item_is_bad_input_naming_the_field(tmp_path, foreign_fmu, capsys, section, field, value):
    path = scenario(tmp_path, foreign_fmu, f"""\
        duration: 0.3
        units:
          a: {{fmu: FMU, step: 0.1, {section}: {{{field}: {value}}}}}
        """)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"units.a.{section}.{field}" in err and "Off (1), Slow (2), Fast (3)" in err
    if value == "Off":     # YAML 1.1 reads a bare Off as false: the message says to quote it
        assert "quote" in err


def simulation(tmp_path, fmu, body):
    return master.Simulation(load_scenario(scenario(tmp_path, fmu, body), build=False))


def test_string_parameter_and_connection(tmp_path, foreign_fmu):
    sim = simulation(tmp_path, foreign_fmu, TWO_UNITS.replace("b: {fmu: FMU, step: 0.01}",
                                                              "b: {fmu: FMU, step: 0.01, start: {s_in: early}}"))
    try:
        sim.load()
        a, b = sim.units["a"], sim.units["b"]
        # the String parameter, seen in the String output; a's value reached b in initialization
        assert a.texts[a.text_index["label_out"]] == "hello"
        assert b.texts[b.text_index["s_echo"]] == "hello"
        assert b.texts[b.text_index["label_out"]] == "foreign"      # its default, untouched
        for n in range(20):
            sim.step_tick(n)
        assert b.texts[b.text_index["s_echo"]] == "hello"          # set with fmi2SetString every step
        assert a.texts[a.text_index["s_echo"]] == ""
    finally:
        sim.close()


def test_string_start_value(tmp_path, foreign_fmu):
    sim = simulation(tmp_path, foreign_fmu, """\
        duration: 0.3
        units:
          a: {fmu: FMU, step: 0.1, start: {s_in: "ünïcode text"}, parameters: {label: ""}}
        """)
    try:
        sim.load()
        a = sim.units["a"]
        assert a.texts == ["", "ünïcode text"]                      # label_out, s_echo
    finally:
        sim.close()


def test_every_type_connects_and_is_recorded(tmp_path, foreign_fmu):
    path = scenario(tmp_path, foreign_fmu, TWO_UNITS.replace("a: {fmu: FMU, step: 0.1, parameters: {mode: Fast, label: hello}}",
                                                             "a: {fmu: FMU, step: 0.1, parameters: {mode: Fast, label: hello}, "
                                                             "start: {r_in: 2.5}}"))
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "run")
    t = data[:, 0]
    # Integer, Boolean, Enumeration and Real outputs are columns; b (after a) echoes what a sent
    assert np.array_equal(col(columns, data, "b.i_echo")[1:], col(columns, data, "a.stair")[1:])
    assert np.array_equal(col(columns, data, "b.b_echo")[1:], col(columns, data, "a.odd")[1:])
    assert set(np.unique(col(columns, data, "a.odd"))) == {0.0, 1.0}
    assert np.all(col(columns, data, "a.mode_out") == 3) and np.all(col(columns, data, "b.e_echo")[1:] == 3)
    assert np.all(col(columns, data, "b.r_echo")[1:] == 2.5)
    assert np.allclose(col(columns, data, "b.x"), t)
    # Strings are not in the CSV; metadata.json says which and why; Enumerations carry their items
    assert not any(c.endswith(("label_out", "s_echo")) for c in columns)
    skipped = {entry["signal"]: entry for entry in meta["recording"]["not_recorded"]}
    assert set(skipped) == {"a.label_out", "a.s_echo", "b.label_out", "b.s_echo"}
    assert all(e["type"] == "String" and "numbers only" in e["reason"] for e in skipped.values())
    assert meta["recording"]["enumerations"]["a.mode_out"] == {"type": "Mode",
                                                               "items": {"1": "Off", "2": "Slow", "3": "Fast"}}
    assert meta["recording"]["instant"] == "end_of_step"


def test_naming_a_string_in_record_signals_is_bad_input(tmp_path, foreign_fmu, capsys):
    path = scenario(tmp_path, foreign_fmu, """\
        duration: 0.3
        units:
          a: {fmu: FMU, step: 0.1}
        record: {signals: [a.stair, a.label_out]}
        """)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "record.signals[1]" in err and "String" in err


def test_a_string_connection_cannot_use_a_channel(tmp_path, foreign_fmu, capsys):
    path = scenario(tmp_path, foreign_fmu, """\
        duration: 0.3
        units:
          a: {fmu: FMU, step: 0.1}
          b: {fmu: FMU, step: 0.1}
        channels: {net: {delay: 0.1}}
        connections:
          - {from: a.label_out, to: b.s_in, channel: net}
        """)
    assert main(["validate", str(path)]) == 2
    assert "connections[0].channel" in capsys.readouterr().err


UNITLESS = """\
    duration: 0.5
    units:
      a: {fmu: FMU, step: 0.1}
      b: {fmu: FMU, step: 0.1}
    connections:
      - CONNECTION
    record: {every: 0.1}
    """


def test_units_ignore_accepts_a_unitless_output_driving_an_input_with_a_unit(tmp_path, foreign_fmu, capsys):
    without = scenario(tmp_path, foreign_fmu, UNITLESS.replace("CONNECTION", "a.x -> b.r_in"), "without")
    assert main(["validate", str(without)]) == 2
    err = capsys.readouterr().err
    assert "connections[0]" in err and "a.x has no unit" in err and "b.r_in is 'N'" in err and "units: ignore" in err
    with_it = scenario(tmp_path, foreign_fmu, UNITLESS.replace("CONNECTION", "{from: a.x, to: b.r_in, units: ignore}"),
                       "with")
    code, meta = run_ok(with_it, tmp_path / "run")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "run")
    assert np.allclose(col(columns, data, "b.r_echo")[1:], col(columns, data, "a.x")[1:])   # passed unconverted
    bad = scenario(tmp_path, foreign_fmu, UNITLESS.replace("CONNECTION", "{from: a.x, to: b.r_in, units: convert}"),
                   "bad")
    assert main(["validate", str(bad)]) == 2
    assert "connections[0].units" in capsys.readouterr().err


def test_units_ignore_also_covers_two_different_declared_units(tmp_path, foreign_fmu, capsys, probe_fmu):
    body = """\
        duration: 0.5
        units:
          p: {fmu: PROBE, step: 0.1}
          b: {fmu: FMU, step: 0.1}
        connections:
          - CONNECTION
        """.replace("PROBE", str(probe_fmu))
    path = scenario(tmp_path, foreign_fmu, body.replace("CONNECTION", "p.t_end -> b.r_in"), "two")   # 's' vs 'N'
    assert main(["validate", str(path)]) == 2
    assert "p.t_end is 's', b.r_in is 'N'" in capsys.readouterr().err
    path = scenario(tmp_path, foreign_fmu, body.replace("CONNECTION", "{from: p.t_end, to: b.r_in, units: ignore}"),
                    "two_ok")
    assert main(["validate", str(path)]) == 0


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory):
    from telecosim.fmus.builder.native import build_native
    from telecosim.fmus.spec import load_spec
    spec = load_spec(SOURCE.parent / "Probe" / "unit.yaml")
    return build_native(spec, tmp_path_factory.mktemp("probe") / "Probe.fmu", "0.0.0-test")


STAIR = """\
    duration: 3.0
    units:
      slow: {fmu: FMU, step: 0.1}      # the stair counter, stepped every 0.1 s
      fast: {fmu: FMU, step: 0.01}     # sets the base tick: 0.01 s
    record: {every: 0.01, instant: INSTANT}
    """


def test_the_recorded_stair_as_of_each_instant_matches_fmpy(tmp_path, foreign_fmu):
    """With ``instant: as_of`` each row at time t shows the value the unit has at t (fmpy's view)."""
    path = scenario(tmp_path, foreign_fmu, STAIR.replace("INSTANT", "as_of"))
    code, meta = run_ok(path, tmp_path / "as_of")
    assert code == 0 and meta["recording"]["instant"] == "as_of"
    columns, data = load_signals(tmp_path / "as_of")
    t, stair, x = data[:, 0], col(columns, data, "slow.stair"), col(columns, data, "slow.x")
    # fmpy alone, reporting every 0.01 s (stepping at 0.01 s) and every 0.1 s (at the unit's own step)
    fine = fmpy.simulate_fmu(str(foreign_fmu), stop_time=3.0, output_interval=0.01)
    assert len(fine) == len(t) and np.allclose(fine["time"], t)
    assert np.array_equal(stair, fine["stair"])
    coarse = fmpy.simulate_fmu(str(foreign_fmu), stop_time=3.0, output_interval=0.1)
    ticks = np.rint(t / 0.01).astype(int)
    assert np.array_equal(stair[ticks % 10 == 0], coarse["stair"])
    assert np.allclose(x[ticks % 10 == 0], coarse["x"])
    # between the slow unit's steps its values are held: the value for t_k + h appears at t_k + h
    assert np.allclose(x, (ticks // 10) * 0.1)
    assert stair[ticks == 99] == 0 and stair[ticks == 100] == 1
    # the fast unit (stepped every base tick) reads the same under both instants
    end = scenario(tmp_path, foreign_fmu, STAIR.replace("INSTANT", "end_of_step"), "end")
    code, meta = run_ok(end, tmp_path / "end")
    columns_end, data_end = load_signals(tmp_path / "end")
    assert columns_end == columns
    assert np.array_equal(col(columns, data_end, "fast.x"), col(columns, data, "fast.x"))
    # end_of_step (the default) shows the slow unit's end-of-step value from the tick its step starts
    stair_end = col(columns, data_end, "slow.stair")
    assert stair_end[ticks == 91] == 1 and stair[ticks == 91] == 0
    assert np.array_equal(stair_end[1:], fine["stair"][(ticks[1:] - 1) // 10 * 10 + 10])


def test_as_of_with_a_record_interval_coarser_than_the_unit_step(tmp_path, foreign_fmu):
    """Rows every 0.25 s of a unit stepped every 0.1 s: each shows the step ended at or before the row."""
    path = scenario(tmp_path, foreign_fmu, """\
        duration: 3.0
        units:
          slow: {fmu: FMU, step: 0.1, parameters: {period: 0.2}}
          fast: {fmu: FMU, step: 0.05}
        record: {every: 0.25, instant: as_of}
        """)
    code, meta = run_ok(path, tmp_path / "run")
    assert code == 0, meta["error"]
    columns, data = load_signals(tmp_path / "run")
    t = data[:, 0]
    assert np.allclose(col(columns, data, "slow.x"), np.floor(t / 0.1 + 1e-9) * 0.1)
    assert np.allclose(col(columns, data, "fast.x"), t)
    fine = fmpy.simulate_fmu(str(foreign_fmu), stop_time=3.0, output_interval=0.05, start_values={"period": 0.2})
    rows = np.searchsorted(fine["time"], np.floor(t / 0.1 + 1e-9) * 0.1 - 1e-9)
    assert np.array_equal(col(columns, data, "slow.stair"), fine["stair"][rows])


def test_a_bad_record_instant_is_bad_input(tmp_path, foreign_fmu, capsys):
    path = scenario(tmp_path, foreign_fmu, STAIR.replace("INSTANT", "later"))
    assert main(["validate", str(path)]) == 2
    assert "record.instant" in capsys.readouterr().err
