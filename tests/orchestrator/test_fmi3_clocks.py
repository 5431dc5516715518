"""FMI 3.0 time-based Clocks (issue 29): a unit whose periodic input Clocks the scenario uses runs in Event Mode, its
steps end at every tick, each tick is an event (fmi3SetClock, the clocked inputs, fmi3UpdateDiscreteStates until
settled, the clocked outputs), and its clocked variables are recorded and connected as values held between ticks.

The FMU is hand-written in C (tests/fixtures/units/Clocked3), standing for a sampled-data controller from another
tool: a constant input clock ``fast`` (0.1 + 0.3 k s), a fixed input clock ``slow`` (its interval the scenario's,
else the FMU's parameter slow_period), a triggered input clock ``lazy`` telecosim never activates, an output
clock ``alarm`` the FMU raises itself (0.2 + 0.5 k s), and continuous outputs. It
logs every call (``TELECOSIM_CALL_LOG``) and flags as ILLEGAL what its state machine forbids, including a clock
activated off its tick, a tick stepped over and a clocked value exchanged outside its tick.

fmpy cannot be the reference here: its simulate_fmu (fmpy 0.3.32, simulation.py simulateCS) enters Event Mode only
for input events and the FMU's eventHandlingNeeded and never calls fmi3SetClock, so no input Clock of the FMU ever
ticks under it. The rows are compared with the fixture's equations instead, computed here from exact tick times.
"""
import importlib.util
import json
import textwrap
import zipfile
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.core.exchange import ClockSchedule
from telecosim.orchestrator.core.loading import run_in_memory
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.cli import main
from telecosim.orchestrator.front.runner import load_scenario

HERE = Path(__file__).resolve().parent
UNITS = HERE.parent / "fixtures" / "units"
_spec = importlib.util.spec_from_file_location("fmi3_import_helpers", HERE / "test_fmi3_import.py")
_helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_helpers)
scenario = _helpers.scenario         # the scenario text with the FMUs' paths in place of their upper-case names
FAST_SHIFT, FAST_INTERVAL = Fraction(1, 10), Fraction(3, 10)
ALARM_SHIFT, ALARM_INTERVAL = Fraction(2, 10), Fraction(5, 10)
U_SLOPE = 10.0                       # the scripted input u = 10 t


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    work = tmp_path_factory.mktemp("fmi3_clocks")
    sources = [UNITS / "Clocked3" / "clocked3.c", UNITS / "Clocked3" / "stubs.c"]
    description = UNITS / "Clocked3" / "modelDescription.xml"
    clocked = _helpers._fmu(work, "Clocked3", sources, description, "x86_64-linux")
    no_events = work / "NoEvents3.fmu"           # the same FMU declaring no Event Mode
    with zipfile.ZipFile(clocked) as src, zipfile.ZipFile(no_events, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b'hasEventMode="true"', b'hasEventMode="false"')
            dst.writestr(info, data)
    return {"CLOCKED3": clocked, "NOEVENTS3": no_events}


@pytest.fixture
def call_log(tmp_path, monkeypatch):
    path = tmp_path / "calls.log"
    monkeypatch.setenv("TELECOSIM_CALL_LOG", str(path))
    return lambda: path.read_text(encoding="utf-8").splitlines() if path.exists() else []


def run(tmp_path, fmus, body, name="clocks", ramp=False):
    text = textwrap.dedent(body) + (textwrap.dedent(RAMP) if ramp else "")
    result = run_in_memory(load_scenario(scenario(tmp_path, fmus, text, name), build=False))
    assert result.summary["completed"], result.summary["error"]
    return result


def col(result, label: str) -> np.ndarray:
    """One recorded column (a scalar signal's)."""
    return result.get(label)[:, 0]


def ticks_until(t_end: Fraction, shift: Fraction, interval: Fraction) -> list[Fraction]:
    return [shift + k * interval for k in range(int((t_end - shift) / interval) + 1)] if t_end >= shift else []


def fast_ticks(t_end: Fraction) -> list[Fraction]:
    return ticks_until(t_end, FAST_SHIFT, FAST_INTERVAL)


def last_tick(ticks: list[Fraction], t: Fraction):
    """(number of ticks at or before t, the last of them or None)."""
    done = [x for x in ticks if x <= t]
    return len(done), (done[-1] if done else None)


def fed_u(tick: Fraction, step: Fraction) -> float:
    """The u a unit stepping every ``step`` was fed at the start of the step that ends at or after ``tick``."""
    return U_SLOPE * float((-(-tick // step) - 1) * step)


def no_illegal(log):
    assert log and not [line for line in log if "ILLEGAL" in line], [line for line in log if "ILLEGAL" in line]


RAMP = """\
        inputs:
          - {to: c.u, signal: {type: table, times: [0, 100], values: [0, 1000]}}
        """                                  # u = 10 t, indented as the scenarios below


def test_periodic_clocks_tick_at_their_times_and_their_outputs_hold_between(tmp_path, fmus, call_log):
    """Steps of 0.1 s: fast ticks on the grid at 0.1 + 0.3 k, slow every 0.4 s (the FMU's slow_period, read with
    fmi3GetIntervalDecimal) from t = 0; every row against the fixture's equations."""
    r = run(tmp_path, fmus, """\
        duration: 3.0
        units:
          c: {fmu: CLOCKED3, step: 0.1, parameters: {slow_period: 0.4}, start: {k_in: 3}}
        record: {signals: [c.u, c.ramp, c.integral, c.fast_count, c.fast_held, c.fast_time, c.settled, c.k_sum,
                           c.slow_count, c.slow_time, c.alarm_count, c.alarm_time]}
        """, ramp=True)
    t = col(r, "time")
    assert len(t) == 31 and np.allclose(t, np.arange(31) * 0.1, rtol=0, atol=1e-12)
    u = U_SLOPE * t                                            # fed at the start of each step
    assert np.allclose(col(r, "c.u")[1:], u[:-1], rtol=1e-12)   # a row shows the input of the step that ended there
    ticks, slow = fast_ticks(Fraction(3)), ticks_until(Fraction(3), Fraction(0), Fraction(4, 10))
    alarms = ticks_until(Fraction(3), ALARM_SHIFT, ALARM_INTERVAL)
    for row in range(31):
        now = Fraction(row, 10)
        count, tick = last_tick(ticks, now)
        assert col(r, "c.fast_count")[row] == count == col(r, "c.settled")[row], row   # settled: the second update
        assert col(r, "c.k_sum")[row] == 3 * count, row
        assert col(r, "c.fast_time")[row] == pytest.approx(float(tick or 0), abs=1e-12), row
        # the value of u the unit was fed at the start of the step that ended at the tick (held over that step)
        assert col(r, "c.fast_held")[row] == pytest.approx(fed_u(tick, Fraction(1, 10)) if tick else 0.0, rel=1e-12), row
        slow_count, slow_tick = last_tick(slow, now)
        assert col(r, "c.slow_count")[row] == slow_count and col(r, "c.slow_time")[row] == pytest.approx(
            float(slow_tick), abs=1e-12), row
        alarm_count, alarm_tick = last_tick(alarms, now)
        assert col(r, "c.alarm_count")[row] == alarm_count and col(r, "c.alarm_time")[row] == pytest.approx(
            float(alarm_tick or 0), abs=1e-12), row
    assert np.allclose(col(r, "c.ramp"), t, rtol=0, atol=1e-12)
    assert np.allclose(col(r, "c.integral"), np.concatenate([[0], np.cumsum(u[:-1] * 0.1)]), rtol=1e-12, atol=1e-12)
    log = call_log()
    no_illegal(log)
    calls = [line.split()[1] for line in log]
    assert calls[0] == "fmi3InstantiateCoSimulation(eventModeUsed)"
    assert "fmi3GetIntervalDecimal" in calls and "fmi3SetIntervalDecimal" not in calls
    # one event per time at which clocks tick (several together: 0.4, 0.7, 1.2, 1.6, 2.2, 2.8): activating the
    # input clocks due (one fmi3SetClock), asking which output clocks the FMU raised (one fmi3GetClock)
    inputs, events = set(ticks) | set(slow), set(ticks) | set(slow) | set(alarms)
    assert len(events) == 18 and calls.count("fmi3SetClock") == len(inputs) == 15
    assert calls.count("fmi3EnterStepMode") == calls.count("fmi3GetClock") == len(events)
    assert calls.count("fmi3EnterEventMode") == len(events) - 1   # not at t = 0 (Event Mode after initialization)
    assert calls.count("fmi3DoStep") == 30                    # every tick on a communication point: no split
    first = calls.index("fmi3EnterEventMode")                 # t = 0.1: fast alone
    assert calls[first:first + 6] == ["fmi3EnterEventMode", "fmi3GetClock", "fmi3SetClock", "fmi3UpdateDiscreteStates",
                                      "fmi3UpdateDiscreteStates", "fmi3GetFloat64"]
    assert calls[-2:] == ["fmi3Terminate", "fmi3FreeInstance"]


def test_a_step_ends_at_each_tick_between_its_communication_points(tmp_path, fmus, call_log):
    """Steps of 0.25 s: fast ticks at 0.1, 0.4, 0.7 ..., slow every 0.6 s (set with fmi3SetIntervalDecimal) and the
    FMU's alarm at 0.2, 0.7, ... fall inside steps, which are split there; the rows at the communication points
    hold the last tick's values."""
    r = run(tmp_path, fmus, """\
        duration: 2.5
        units:
          c: {fmu: CLOCKED3, step: 0.25, clocks: {slow: 0.6}}
        record: {signals: [c.u, c.integral, c.fast_count, c.fast_held, c.fast_time, c.slow_count, c.slow_time,
                           c.alarm_count]}
        """, ramp=True)
    t = col(r, "time")
    assert np.allclose(t, np.arange(11) * 0.25, rtol=0, atol=1e-12)
    ticks = fast_ticks(Fraction(5, 2))
    slow = [Fraction(6, 10) * k for k in range(5)]
    alarms = ticks_until(Fraction(5, 2), ALARM_SHIFT, ALARM_INTERVAL)
    for row in range(11):
        count, tick = last_tick(ticks, Fraction(row, 4))
        assert col(r, "c.fast_count")[row] == count, row
        assert col(r, "c.fast_time")[row] == pytest.approx(float(tick or 0), abs=1e-12), row
        assert col(r, "c.fast_held")[row] == pytest.approx(fed_u(tick, Fraction(1, 4)) if tick else 0.0, rel=1e-12), row
        slow_count, slow_tick = last_tick(slow, Fraction(row, 4))
        assert col(r, "c.slow_count")[row] == slow_count, row
        assert col(r, "c.slow_time")[row] == pytest.approx(float(slow_tick), abs=1e-12), row
        assert col(r, "c.alarm_count")[row] == last_tick(alarms, Fraction(row, 4))[0], row
    # u is held over a whole step whatever its parts: the integral is the sum over the communication steps
    u = U_SLOPE * t
    assert np.allclose(col(r, "c.integral"), np.concatenate([[0], np.cumsum(u[:-1] * 0.25)]), rtol=1e-12, atol=1e-12)
    log = call_log()
    no_illegal(log)
    calls = [line.split()[1] for line in log]
    inside = [x for x in ticks + slow[1:] + alarms if x * 4 != int(x * 4)]    # ticks off the 0.25 s grid
    assert calls.count("fmi3DoStep") == 10 + len(set(inside))
    assert calls.index("fmi3SetIntervalDecimal") < calls.index("fmi3ExitInitializationMode")
    assert "fmi3GetIntervalDecimal" not in calls


def test_clocked_outputs_connect_to_plain_and_to_clocked_inputs(tmp_path, fmus, call_log):
    """a.fast_held (clocked) feeds b.u (plain): b integrates the held value; a.fast_count (clocked) feeds b.k_in
    (clocked by b's own fast clock): b sums what a held at the start of each step that ended at b's tick."""
    r = run(tmp_path, fmus, """\
        duration: 2.0
        units:
          a: {fmu: CLOCKED3, step: 0.1}
          b: {fmu: CLOCKED3, step: 0.1}
        connections:
          - a.fast_held -> b.u
          - a.fast_count -> b.k_in
        inputs:
          - {to: a.u, signal: {type: table, times: [0, 100], values: [0, 1000]}}
        record: {signals: [a.fast_held, a.fast_count, b.integral, b.k_sum, b.fast_count]}
        """)
    held, count = col(r, "a.fast_held"), col(r, "a.fast_count")
    # b is listed after a: fed at tick n with what a holds after its step from tick n, row n + 1's values
    assert np.allclose(col(r, "b.integral"), np.concatenate([[0], np.cumsum(held[1:] * 0.1)]), rtol=1e-12, atol=1e-12)
    assert held[1] == 0.0 and held[4] == pytest.approx(3.0) and held[-1] == pytest.approx(18.0)   # u at 0.3, 1.8
    ticks = [round(x * 10) for x in fast_ticks(Fraction(2))]              # the rows of b's ticks: 1, 4, ... 19
    expected = [sum(count[k] for k in ticks if k <= row) for row in range(21)]
    assert np.array_equal(col(r, "b.k_sum"), expected) and expected[-1] == sum(range(1, 8))
    assert np.array_equal(col(r, "b.fast_count"), count)
    log = call_log()
    no_illegal(log)
    b_calls = [line.split()[1] for line in log if line.startswith("b ")]
    first = b_calls.index("fmi3EnterEventMode")
    assert b_calls[first:first + 5] == ["fmi3EnterEventMode", "fmi3GetClock", "fmi3SetClock",
                                        "fmi3SetInt32", "fmi3UpdateDiscreteStates"]       # k_in at its tick


def test_the_fmus_request_to_stop_in_an_event_ends_the_run(tmp_path, fmus, call_log):
    path = scenario(tmp_path, fmus, """\
        duration: 5.0
        units:
          c: {fmu: CLOCKED3, step: 0.1, parameters: {stop_after: 3}}
        record: {signals: [c.fast_count, c.ramp]}
        """)
    code = main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet", "--no-plots"])
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text(encoding="utf-8"))
    assert code == 0 and meta["completed"] and meta["error"] is None
    assert meta["terminated"]["unit"] == "c" and meta["terminated"]["time"] == pytest.approx(0.7)
    assert "fmi3UpdateDiscreteStates" in meta["terminated"]["reason"]
    columns, data = load_signals(tmp_path / "run")
    assert data[-1, 0] == pytest.approx(0.7) and data[-1, columns.index("c.fast_count")] == 3
    log = call_log()
    no_illegal(log)
    assert [line.split()[1:] for line in log[-2:]] == [["fmi3Terminate", "EventMode"], ["fmi3FreeInstance", "Terminated"]]


def test_unused_clocks_leave_the_unit_out_of_event_mode(tmp_path, fmus, call_log):
    """Only ramp is used: no Event Mode, no clock ticks, and the clocked outputs are never read (before clocks were
    supported they were read in Step Mode at every step, which the FMU flags)."""
    r = run(tmp_path, fmus, """\
        duration: 1.0
        units:
          c: {fmu: CLOCKED3, step: 0.1}
        record: {signals: [c.ramp]}
        """)
    assert np.allclose(col(r, "c.ramp"), np.arange(11) * 0.1)
    log = call_log()
    no_illegal(log)
    calls = [line.split()[1] for line in log]
    assert calls[0] == "fmi3InstantiateCoSimulation" and "fmi3EnterEventMode" not in calls
    assert calls.count("fmi3GetInt32") == 0               # every Int32 output is clocked


def test_a_default_recording_uses_the_clocks_telecosim_activates_and_skips_the_others(tmp_path, fmus):
    sc = load_scenario(scenario(tmp_path, fmus, """\
        duration: 1.0
        units:
          c: {fmu: CLOCKED3, step: 0.1}
        """), build=False)
    recorded = {column for port in sc.record for column in port.columns}
    assert {"c.fast_count", "c.slow_time", "c.ramp"} <= recorded and "c.lazy_count" not in recorded
    assert [s["signal"] for s in sc.record_skipped] == ["c.lazy_count"] and "triggered" in sc.record_skipped[0]["reason"]
    assert sc.units["c"].uses_clocks
    r = run_in_memory(sc)
    assert r.summary["completed"] and col(r, "c.slow_count")[-1] == 3      # 0, 0.5, 1.0


@pytest.mark.parametrize("body, field, expected", [
    ("record: {signals: [c.fast]}", "record.signals[0]", "c.fast is a Clock"),
    ("connections: [c.fast -> d.fast]", "connections[0].from", "c.fast is a Clock"),
    ("record: {signals: [c.lazy_count]}", "record.signals[0]", "intervalVariability 'triggered'"),
    ("record: {signals: [c.k_in]}", "record.signals[0]", "clocked input"),
    ("connections: [c.k_sum -> d.fast_count]", "connections[0].to", "causality input"),
    ("record: {signals: [e.fast_count]}", "record.signals[0]", "no Event Mode"),
    ("units: {c: {fmu: CLOCKED3, step: 0.1, clocks: {fast: 0.5}}}", "units.c.clocks.fast", "intervalDecimal, 0.3"),
    ("units: {c: {fmu: CLOCKED3, step: 0.1, clocks: {slow: -1}}}", "units.c.clocks.slow", "a positive number"),
    ("units: {c: {fmu: CLOCKED3, step: 0.1, clocks: {ramp: 1}}}", "units.c.clocks.ramp", "a Clock of"),
    ("units: {c: {fmu: CLOCKED3, step: 0.1, clocks: {alarm: 1}}}", "units.c.clocks.alarm", "an output Clock"),
])
def test_a_clock_telecosim_does_not_carry_is_refused_at_validate(tmp_path, fmus, capsys, body, field, expected):
    units = "" if body.startswith("units") else """\
        units:
          c: {fmu: CLOCKED3, step: 0.1}
          d: {fmu: CLOCKED3, step: 0.1}
          e: {fmu: NOEVENTS3, step: 0.1}
        """
    path = scenario(tmp_path, fmus, "duration: 1.0\n" + units.replace("        ", "") + body + "\n", "refused")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path.name) in err and field in err and expected in err, err


def test_tick_times_are_exact_multiples_never_accumulated():
    """A hundred thousand ticks of 0.3 s from 0.1 s: each is the double nearest its exact time, and a tick on the base grid is
    the master's own m * base_step (accumulating 0.3 drifts by 5e-8 s over as many ticks)."""
    base = Fraction(1, 10)
    schedule = ClockSchedule([FAST_INTERVAL], [FAST_SHIFT], base)
    ticks = schedule.take(Fraction(30_000))
    assert len(ticks) == 100_000
    for k in (0, 1, 2, 99_999, 33_333, 77_777):
        exact = FAST_SHIFT + k * FAST_INTERVAL
        assert ticks[k][0] == round(exact * 10) * 0.1 and ticks[k][1] == [0]
    off_grid = ClockSchedule([Fraction(1, 3)], [Fraction(0)], base).take(Fraction(10_000))
    assert all(t == float(Fraction(k, 3)) if k % 3 else t == (k // 3) * 10 * 0.1 for k, (t, _) in
               enumerate(off_grid[:3000]))
    assert off_grid[-1][0] == 100_000 * 0.1
    with pytest.raises(ValueError, match="before the step"):
        ClockSchedule([FAST_INTERVAL], [FAST_SHIFT], base).take(Fraction(1), after=Fraction(1, 2))
