"""Every bad input is rejected before any FMU is loaded, naming file, line and field (exit 2)."""
import re
import textwrap
from pathlib import Path

import pytest

from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.core.yamlsource import ScenarioError

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
HAPTIC = (SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8")


def write(tmp_path, text, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def mutate(old, new, count=1):
    assert old in HAPTIC, old
    return HAPTIC.replace(old, new, count)


def error_of(tmp_path, text, capsys):
    path = write(tmp_path, text)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    assert code == 2, err
    return path, err


def line_of(text, fragment):
    for i, line in enumerate(text.splitlines(), start=1):
        if fragment in line:
            return i
    raise AssertionError(fragment)


# (description, mutated text, fragment on the offending line or None, words the message must contain)
CASES = [
    ("malformed yaml", "units: [a, b\n", None, ["well-formed YAML"]),
    ("missing duration", mutate("duration: 20.0\n", ""), None, ["duration"]),
    ("unknown top field", mutate("seed: 42", "seed: 42\nsede: 1"), "sede: 1", ["sede"]),
    ("unknown fmu", mutate("fmu: PSPM", "fmu: PSPMX"), "fmu: PSPMX", ["units.pspm.fmu", "PSPMX"]),
    ("missing fmu file", mutate("fmu: PSPM", "fmu: nowhere/PSPM.fmu"), "nowhere/PSPM.fmu", ["existing .fmu"]),
    ("negative delay", mutate("delay: 0.150", "delay: -0.150"), "delay: -0.150", ["channels.downlink.delay", "non-negative"]),
    ("jitter above delay", mutate("jitter: 0.020", "jitter: 0.200"), "jitter: 0.200", ["jitter"]),
    ("probability above 1", mutate("p_bad_to_good: 0.2", "p_bad_to_good: 1.2"), "p_bad_to_good: 1.2", ["[0.0, 1.0]"]),
    ("probability below 0", mutate("loss_good: 0.0", "loss_good: -0.1"), "loss_good: -0.1", ["loss_good"]),
    ("step not a multiple of base tick", mutate("duration: 20.0", "duration: 20.0\nbase_step: 0.0004"), "step: 0.001",
     ["multiple of the base tick"]),
    ("unknown variable", mutate("master.x_M -> pspm.x_M", "master.x_MM -> pspm.x_M"), "master.x_MM", ["x_MM"]),
    ("unknown unit in connection", mutate("master.x_M -> pspm.x_M", "mastr.x_M -> pspm.x_M"), "mastr.x_M", ["mastr"]),
    ("causality mismatch", mutate("master.x_M -> pspm.x_M", "pspm.x_M -> master.x_M"), "pspm.x_M -> master.x_M",
     ["causality output"]),
    ("unit mismatch", mutate("master.v_M -> operator.v_M", "master.tau -> operator.v_M"), "master.tau -> operator.v_M",
     ["matching units", "'N'", "'m/s'"]),
    ("length mismatch", mutate("master.x_M -> pspm.x_M", "master.kinetic_energy -> pspm.x_M"), "master.kinetic_energy",
     ["equal length"]),
    ("input driven twice", mutate("  - pspm.y_bar -> master.y_bar", "  - pspm.y_bar -> master.y_bar\n  - pspm.y -> master.y_bar"),
     "pspm.y -> master.y_bar", ["driven once"]),
    ("unknown parameter", mutate("E_init: 0.0", "E_initial: 0.0"), "E_initial", ["E_initial"]),
    ("parameter of wrong length", mutate("K_lambda: [1.0, 5.0, 1.0, 1.0]", "K_lambda: [1.0, 5.0]"), "K_lambda",
     ["list of 4"]),
    ("boolean parameter given a number", mutate("enabled: true", "enabled: 3"), "enabled: 3", ["true or false"]),
    ("unknown channel", mutate("channel: downlink", "channel: uplink"), "channel: uplink", ["uplink"]),
    ("unknown signal type", mutate("{type: sine,", "{type: sinus,"), "type: sinus", ["sinus"]),
    ("segments out of order", mutate("{t: 2.0,  axis: 1", "{t: 0.1,  axis: 1"), "t: 0.1,", ["time order"]),
    ("bad axis", mutate("axis: 4, move: 0.05}", "axis: 5, move: 0.05}"), "axis: 5", ["axis"]),
    ("record signal not plotted", mutate("pspm.scale, ", ""), None, []),  # valid: removing a recorded signal is fine
    ("plot of unrecorded signal", mutate("signals: [pspm.y, pspm.y_bar]", "signals: [pspm.y, pspm.f]"), None,
     ["record.signals"]),
    ("record every not multiple", mutate("every: 0.001", "every: 0.0015"), "every: 0.0015", ["multiple"]),
    ("negative seed", mutate("seed: 42", "seed: -1"), "seed: -1", ["non-negative integer"]),
    ("unknown analysis", mutate("  passivity: [master.work_human", "  passivty: [master.work_human"), "passivty",
     ["analyses"]),
]


@pytest.mark.parametrize("name,text,fragment,words", CASES, ids=[c[0] for c in CASES])
def test_bad_input(tmp_path, capsys, project_fmus, name, text, fragment, words):
    path = write(tmp_path, text)
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    if not words:
        assert code == 0, err
        return
    assert code == 2, f"expected exit 2, got {code}: {err}"
    assert str(path) in err, "the message names the file"
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    if fragment is not None:
        m = re.search(rf"{re.escape(str(path))}:(\d+):", err)
        assert m, f"no line number in {err!r}"
        assert int(m.group(1)) == line_of(text, fragment), err


def test_missing_scenario_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "none.yaml")]) == 2
    assert "existing scenario file" in capsys.readouterr().err


def test_yaml_tags_are_not_executed(tmp_path, capsys):
    marker = tmp_path / "pwned"
    text = f"name: x\nduration: !!python/object/apply:os.system ['touch {marker}']\nunits: {{}}\n"
    path = write(tmp_path, text)
    assert main(["validate", str(path)]) == 2
    assert not marker.exists()
    assert "well-formed YAML" in capsys.readouterr().err


def test_run_refuses_nonempty_out_and_writes_nothing(tmp_path, capsys, project_fmus):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("precious", encoding="utf-8")
    assert main(["run", str(SCENARIOS / "haptic_loop.yaml"), "--out", str(out), "--quiet"]) == 2
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert "not empty" in capsys.readouterr().err


def test_error_is_scenario_error_with_fields(tmp_path):
    from telecosim.orchestrator.core.scenario import parse_scenario
    path = write(tmp_path, mutate("delay: 0.150", "delay: -1"))
    with pytest.raises(ScenarioError) as e:
        parse_scenario(path)
    assert e.value.field == "channels.downlink.delay"
    assert e.value.line == line_of(mutate("delay: 0.150", "delay: -1"), "delay: -1")


@pytest.mark.parametrize("file", ["../../x.png", "/tmp/x.png", "sub/x.png", "x.txt", 123, "x", ".png", "a" * 300 + ".png"])
def test_plot_files_stay_in_the_run_folder(tmp_path, capsys, file):
    """A plot file is a plain name with a figure extension, checked before the run (issue 13)."""
    text = mutate("file: x_M.png}", f"file: {file!r}}}" if isinstance(file, str) else f"file: {file}}}")
    path, err = error_of(tmp_path, text, capsys)
    assert "plots[0].file" in err and "plain file name" in err
    assert f":{line_of(text, 'Device position')}:" in err


def test_plot_file_formats_accepted(tmp_path, capsys):
    for file in ("x_M.svg", "x-M.v2.pdf"):
        assert main(["validate", str(write(tmp_path, mutate("file: x_M.png}", f"file: {file}}}")))]) == 0


BAD_VALUES = [
    # (what, (old text, new text), fragment of the field, fragment of the message)
    ("NaN in a signal field", ("frequency: 8.0, start: 10.0", "frequency: .nan, start: 10.0"), "frequency", "finite"),
    ("Inf base step", ("seed: 42\n", "seed: 42\nbase_step: .inf\n"), "base_step", "finite number"),
    ("YAML 1.1 exponent", ("duration: 20.0", "duration: 1e3"), "duration", "write it with a decimal point"),
    ("a tiny base step", ("seed: 42\n", "seed: 42\nbase_step: 1.0e-12\n"), "base_step", "at least 1e-09"),
    ("a tiny rate", ("    step: 0.001\n    parameters:\n      M: 0.3", "    rate: 1.0e-7\n    parameters:\n      M: 0.3"),
     "units.master.rate", "a rate between"),
    ("fewer than one tick", ("duration: 20.0", "duration: 0.0004"), "duration", "at least one base tick"),
    ("a duration beyond the tick grid", ("duration: 20.0", "duration: 1.0e+12"), "duration", "at most"),
    ("a 300-character name", ("name: haptic_loop", "name: " + "n" * 300), "name", "at most 100"),
    ("a non-ASCII unit name", ("  operator:\n    fmu: Operator", "  opérateur:\n    fmu: Operator"), "units",
     "ASCII identifier"),
    ("an integer beyond int32", ("      enabled: true\n", "      enabled: true\n    start: {packet_count: 4294967297}\n"),
     "packet_count", "(fmi2Integer)"),
    ("an infinite integer", ("      enabled: true\n", "      enabled: true\n    start: {packet_count: .inf}\n"),
     "packet_count", "finite"),
]


@pytest.mark.parametrize("what, change, field, message", BAD_VALUES, ids=[c[0] for c in BAD_VALUES])
def test_values_that_would_break_the_run_are_bad_input(tmp_path, capsys, what, change, field, message):
    old, new = change
    assert old in HAPTIC, old
    path, err = error_of(tmp_path, HAPTIC.replace(old, new, 1), capsys)
    assert field in err and message in err, err


def test_a_long_value_is_not_echoed_whole(tmp_path, capsys):
    text = mutate("frequency: 8.0, start: 10.0", "frequency: [" + ", ".join(["1.0"] * 100_000) + "], start: 10.0")
    path, err = error_of(tmp_path, text, capsys)
    assert len(err) < 1000 and "characters)" in err


def test_a_signal_recorded_twice_is_refused(tmp_path, capsys):
    text = HAPTIC.replace("  signals: [master.x_M, master.v_M,", "  signals: [master.x_M, master.v_M, master.x_M,", 1)
    path, err = error_of(tmp_path, text, capsys)
    assert "record.signals[2]" in err and "each signal once" in err


def test_an_inherited_bad_connection_names_the_file_it_is_in(tmp_path, capsys):
    parent = write(tmp_path, mutate("  - master.x_M -> operator.x_M", "  - master.x_MX -> operator.x_M"), "parent.yaml")
    path, err = error_of(tmp_path, "extends: parent.yaml\nduration: 1.0\n", capsys)
    assert f"{parent}:{line_of(parent.read_text(encoding='utf-8'), 'x_MX')}: connections[1].from" in err


@pytest.mark.parametrize("old, new, field", [
    ("      M: 0.3 ", "      M: -0.3 ", "units.master.parameters.M"),
    ("      B_M: 2.0              # N", "      B_M: -2.0              # N", "units.master.parameters.B_M"),
    ("      E_min: 0.0", "      E_min: -1.0", "units.pspm.parameters.E_min"),
    ("      K_h: 200.0 ", "      K_h: -200.0 ", "units.operator.parameters.K_h"),
    ("      letgo_scale: 0.01", "      letgo_scale: 1.5", "units.operator.parameters.letgo_scale"),
])
def test_physically_impossible_parameters_are_refused_at_validate(tmp_path, capsys, old, new, field):
    """Declared min/max (unit.yaml -> modelDescription) checked before the run: exit 2, not a failed run."""
    path, err = error_of(tmp_path, mutate(old, new), capsys)
    assert field in err and "the range" in err and "declares" in err


@pytest.mark.parametrize("old, new, words", [
    ("  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]",
     "  passivity: [master.work_human, master.kinetic_energy, master.spring_energy]", "a list of 4 recorded signals"),
    ("  passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]",
     "  shared_control: {f: pspm.y}", "missing: H, p_WG"),
])
def test_a_summary_gives_its_analysis_what_it_reads(tmp_path, capsys, old, new, words):
    """Found before the run, not as an 'error' entry of the summary after it (issue 13)."""
    path, err = error_of(tmp_path, mutate(old, new), capsys)
    assert "summary." in err and words in err
