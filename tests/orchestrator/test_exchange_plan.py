"""The exchange described once: the delay rule, the plan every executor runs (orchestrator/core/exchange.py).

The NetworkChannel FMU is C for foreign masters and rounds its delays itself; its ``steps_of_delay``
is compiled here and must agree with ``network.delay_ticks`` (the master's only rule) everywhere on a
grid of delays and steps, the values at the 1e-9 edge included.
"""
from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.core.network import DELAY_EPS, delay_ticks

ROOT = Path(__file__).resolve().parents[2]
CHANNEL_C = ROOT / "fmus" / "network" / "NetworkChannel" / "model.c"


def _delay_grid() -> tuple[np.ndarray, np.ndarray]:
    steps = np.array([1e-4, 2.5e-4, 1e-3, 0.001, 2e-3, 1 / 3, 5e-3, 0.01, 0.0125])
    multiples = np.arange(0, 400) / 4                                   # exact and fractional multiples
    delays, hs = [], []
    for h in steps:
        exact = multiples * h
        edge = (np.floor(multiples) + DELAY_EPS) * h                    # at the tolerance itself
        around = np.concatenate([exact, np.nextafter(exact, np.inf), np.nextafter(exact, -np.inf), edge,
                                 edge * (1 + 1e-12), edge * (1 - 1e-12), [0.0, -h, 1e-12, 3 * h + 2e-9 * h]])
        delays.append(around)
        hs.append(np.full(len(around), h))
    return np.concatenate(delays), np.concatenate(hs)


@pytest.fixture(scope="module")
def fmu_rule(tmp_path_factory):
    """The FMU's steps_of_delay, cut out of model.c and compiled alone."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    text = CHANNEL_C.read_text(encoding="utf-8")
    match = re.search(r"static long long steps_of_delay\(.*?\n}\n", text, re.S)
    assert match, f"{CHANNEL_C}: no steps_of_delay function (the test binds it to network.delay_ticks)"
    folder = tmp_path_factory.mktemp("rule")
    source = folder / "rule.c"
    source.write_text("#include <math.h>\n" + match.group(0).replace("static ", "", 1), encoding="utf-8")
    library = folder / "librule.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", str(source), "-o", str(library), "-lm"], check=True)
    fn = ctypes.CDLL(str(library)).steps_of_delay
    fn.argtypes, fn.restype = [ctypes.c_double, ctypes.c_double], ctypes.c_longlong
    return fn


def test_the_network_channel_fmu_rounds_delays_as_the_master(fmu_rule):
    delays, hs = _delay_grid()
    for d, h in zip(delays, hs):
        assert fmu_rule(float(d), float(h)) == delay_ticks(float(d), float(h)), (d, h)


def test_delay_ticks_of_an_array_is_that_of_each_float():
    delays, hs = _delay_grid()
    for h in np.unique(hs):
        chosen = delays[hs == h]
        assert delay_ticks(chosen, float(h)).tolist() == [delay_ticks(float(d), float(h)) for d in chosen]


def test_delay_ticks_rounds_up_and_forgives_float_noise():
    assert delay_ticks(0.003, 0.001) == 3            # 0.003 / 0.001 = 3.0000000000000004
    assert delay_ticks(0.0031, 0.001) == 4
    assert delay_ticks(-0.002, 0.001) == 0
    assert delay_ticks(0.0, 0.001) == 0


# ---------------------------------------------------------------- the native loop's draws

@pytest.mark.parametrize("jitter,loss", [(0.0, "bernoulli"), (0.0007, "none"), (0.0007, "bernoulli"),
                                         (0.0013, "gilbert_elliott")])
def test_draw_ahead_takes_what_the_sends_take(jitter, loss):
    """The draws the C loop is handed: the delays the Python sends compute, the generator left where they leave it."""
    from telecosim.orchestrator.core.network import ChannelConfig, Link, LossModel, link_rng
    model = LossModel(loss, p=0.3, p_good_to_bad=0.2, p_bad_to_good=0.4, loss_good=0.05, loss_bad=0.7)
    config = ChannelConfig("c", 0.003, jitter, "fifo", model)
    sending, ahead = (Link("l", config, 0.001, link_rng(7, "l"), np.zeros(1)) for _ in range(2))
    delays = []
    for _ in range(300):
        delays.append(sending._delay_ticks())
        sending._lost()
    drawn, _ = ahead.draw_ahead(300)
    assert (drawn.tolist() if drawn is not None else [ahead._delay_ticks()] * 300) == delays
    assert sending.rng.random() == ahead.rng.random()


def test_draw_ahead_of_a_link_without_randomness_draws_nothing():
    from telecosim.orchestrator.core.network import ChannelConfig, Link, link_rng
    link = Link("l", ChannelConfig("c", 0.002), 0.001, link_rng(7, "l"), np.zeros(1))
    before = link.rng.bit_generator.state
    assert link.draw_ahead(50) == (None, None) and link.rng.bit_generator.state == before


def test_the_c_loop_derives_no_schedule_and_rounds_no_delay():
    """group_loop.c executes the plan it is handed: no periods, no rounding, no generator of its own."""
    source = (ROOT / "orchestrator" / "core" / "native_loop" / "group_loop.c").read_text(encoding="utf-8")
    for derived in ("ceil(", "step_ticks", "rate_ticks", "record_ticks", "1e-9", "bitgen", " % "):
        assert derived not in source, derived


# ---------------------------------------------------------------- the plan

def _scenario(name):
    import yaml
    from telecosim.orchestrator.front.runner import load_scenario
    path = ROOT / "scenarios" / f"{name}.yaml"
    return load_scenario(yaml.safe_load(path.read_text(encoding="utf-8")), origin=path)


def test_the_plan_says_who_is_due_in_listed_order():
    from telecosim.orchestrator.core.exchange import ExchangePlan, is_due, next_due
    scenario = _scenario("experiment1")
    plan = ExchangePlan(scenario)
    steps = [u.step_ticks for u in scenario.units.values()]
    for n in range(0, 3 * max(steps)):
        assert plan.due(n) == [k for k, st in enumerate(steps) if n % st == 0]
        assert all(is_due(next_due(n, st), st) and next_due(n, st) - n < st for st in steps)
    table = plan.due_table(5, 40)
    assert table.shape == (35, len(steps))
    assert [np.flatnonzero(row).tolist() for row in table] == [plan.due(n) for n in range(5, 40)]


def test_the_plan_is_computed_per_tick_beyond_its_longest_period(monkeypatch):
    from telecosim.orchestrator.core import exchange
    scenario = _scenario("experiment1")
    tabled = exchange.ExchangePlan(scenario)
    monkeypatch.setattr(exchange, "MAX_SCHEDULE", 1)
    untabled = exchange.ExchangePlan(scenario)
    assert untabled.periods() is None
    assert [untabled.due(n) for n in range(200)] == [tabled.due(n) for n in range(200)]


@pytest.mark.parametrize("name", ["experiment1", "haptic_loop"])
def test_the_links_of_the_plan_are_those_of_the_run_and_of_the_split(name):
    """One list of links: the names and order Simulation creates, the ids and lookaheads of the split plan."""
    from telecosim.orchestrator.core.exchange import ExchangePlan
    from telecosim.orchestrator.core.execution import Simulation
    from telecosim.orchestrator.core.loading import in_run_folder
    from telecosim.orchestrator.split import plan_split
    scenario = in_run_folder(_scenario(name), None)     # no run folder: the Vision unit saves no frames (into cwd)
    plan = ExchangePlan(scenario)
    sim = Simulation(scenario)
    try:
        sim.load()
        assert [lk.name for lk in plan.links] == list(sim.links)
    finally:
        sim.close()
    split = plan_split(scenario, realtime=True)          # real time: a zero-delay crossing is allowed
    assert [(lk.id, lk.name, lk.lookahead) for lk in split.links] == [(lk.id, lk.name, lk.lookahead)
                                                                      for lk in plan.links]
    for lk in plan.links:
        ch = scenario.channels[lk.channel]
        assert lk.delay_ticks == (sim.links[lk.name]._delay_ticks() if ch.jitter == 0 else None)


def test_a_split_side_is_the_masters_simulation_through_its_hooks():
    """SideSimulation overrides hooks only: the load, the wiring and the stepping are the master's."""
    from telecosim.orchestrator.core.execution import Simulation
    from telecosim.orchestrator.split.side import SideSimulation
    own = {name for name, value in vars(SideSimulation).items() if callable(value) and not isinstance(value, type)}
    hooks = {"_open", "_here", "_plays", "_sender", "_received", "_before_initializing", "_hold_initial"}
    assert own - {"__init__", "load", "_wait_init"} == hooks
    assert hooks <= set(vars(Simulation))
    for inherited in ("_begin_unit", "_finish_unit", "_wire", "_wire_connection", "_wire_input", "_link", "step_tick"):
        assert getattr(SideSimulation, inherited) is getattr(Simulation, inherited)
