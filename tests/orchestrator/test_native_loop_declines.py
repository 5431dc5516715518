"""The native loop declines what group_loop.c does not implement and the run goes on in Python.

A channel model added by docs/extending.md's checklist (a LOSS_KINDS entry, its branch in
Link._lost) but not yet in group_loop.c's link_lost must not crash a default run nor run in C
as if it had no loss: the master steps it in Python and the summary says why (issue 26)."""
import copy
import ctypes
import types
from pathlib import Path

import pytest
import yaml

from telecosim.orchestrator.core import native_loop, network
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PERIODIC = network.LossKind("periodic", 99, (network.LossParameter("p", "p", required=True),), draws=1)


def haptic(tmp_path, loss, order="fifo"):
    doc = yaml.safe_load((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"))
    doc.update(duration=0.3, plots=[], summary={})
    doc["channels"]["downlink"].update(loss=loss, order=order)
    return load_scenario(doc, origin=tmp_path / "declines.yaml")


@pytest.fixture
def periodic(monkeypatch):
    """A test-only loss kind: every packet whose draw is below p is lost (Python's Link only)."""
    monkeypatch.setitem(network.LOSS_KINDS, PERIODIC.name, PERIODIC)
    plain = network.Link._lost

    def lost(link):
        if link.config.loss.model == PERIODIC.name:
            return link.rng.random() < link.config.loss.p
        return plain(link)
    monkeypatch.setattr(network.Link, "_lost", lost)


def test_an_unknown_loss_kind_runs_in_python_with_the_reason(tmp_path, project_fmus, periodic):
    result = run_in_memory(haptic(tmp_path, {"model": "periodic", "p": 0.5}))
    assert result.summary["completed"], result.summary["error"]
    used = result.summary["native_loop"]
    assert used["used"] is False
    assert used["reason"] == ("link 'downlink.pspm.f': loss model 'periodic' is not in group_loop.c "
                              "(its branch in link_lost, docs/extending.md)")
    assert 0 < result.summary["channels"]["downlink.pspm.f"]["lost"] < result.summary["channels"]["downlink.pspm.f"]["sent"]


def test_the_implemented_kinds_are_the_catalogue(project_fmus):
    """Every loss kind and order of network.py is implemented by the built C loop (else it declines them)."""
    lib = native_loop.load_library()
    assert not isinstance(lib, str), lib
    assert native_loop.unimplemented(lib) == []


def test_what_c_declines_is_named(project_fmus, monkeypatch):
    lib = native_loop.load_library()
    monkeypatch.setitem(network.LOSS_KINDS, PERIODIC.name, PERIODIC)
    monkeypatch.setitem(network.ORDERS, "newest_only", 7)
    assert native_loop.unimplemented(lib) == ["loss model 'periodic' (code 99)", "order 'newest_only' (code 7)"]


def test_a_unit_with_values_c_cannot_pass_is_stepped_in_python(tmp_path, project_fmus, monkeypatch):
    """A unit whose block holds values that are neither double nor int (TYPE_REAL, TYPE_INT) stays out of the group."""
    judge = native_loop.group_member

    def member(rt, python_units=True):          # pspm as if it had an 8-bit input block
        if rt.config.name == "pspm":
            rt = copy.copy(rt)
            rt.inputs = [types.SimpleNamespace(block=types.SimpleNamespace(type="Int8", buf=(ctypes.c_int8 * 1)()))]
        return judge(rt, python_units)
    monkeypatch.setattr(native_loop, "group_member", member)
    result = run_in_memory(haptic(tmp_path, {"model": "none"}))
    assert result.summary["completed"], result.summary["error"]
    assert result.summary["native_loop"]["outside"] == {
        "pspm": "has Int8 variables the C loop cannot pass (it passes double and int)"}
