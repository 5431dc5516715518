"""The wave-variable pair (docs/design.md §3.11): WaveVariables (the master side, a passivity layer) and
WaveRemote (the robot side). The transformation and its power, the impedance match, the exact books, the
channel's passivity for a constant delay, and the energy check under loss and jitter (its counterfactual off)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_driver import FmuDriver
from telecosim.fmus.builder import build_unit
from telecosim.fmus.contracts import contract_violations
from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.campaign.cases import random_cue, random_network
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.yamlsource import Replace
from telecosim.orchestrator.post.analysis import passivity

H = 1e-3
B_WAVE = np.array([2.0, 1.0, 4.0, 0.5])
LAYERS = Path(__file__).resolve().parents[3] / "scenarios" / "stability" / "layers"
PASSIVITY = ["master.work_human", "master.kinetic_energy", "master.spring_energy", "layer.stored_energy"]
BOOKS = ["layer.wave_energy", "remote.wave_energy", "layer.energy_harvested",
         "master.work_layer", "remote.energy_delivered"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("wave")
    return {name: build_unit(project_spec(name), out).path for name in ("WaveVariables", "WaveRemote")}


@pytest.fixture
def unit(fmus):
    drivers = []

    def make(name):
        drivers.append(FmuDriver(fmus[name], instance_name=f"{name}_test"))
        return drivers[-1]
    yield make
    for driver in drivers:
        driver.close()


# ----------------------------------------------------------------------------- the declarations

def test_the_layer_meets_the_contract():
    spec = project_spec("WaveVariables")
    assert "passivity_layer" in spec.implements
    assert contract_violations("passivity_layer", spec.variables) == []


@pytest.mark.parametrize("name", ["WaveVariables", "WaveRemote"])
def test_a_zero_impedance_is_refused_by_name(unit, name):
    driver = unit(name)
    with pytest.raises(FMICallException):
        driver.initialize(b=[2.0, 0.0, 2.0, 2.0])
    assert any("b[2]" in message for message in driver.errors()), driver.errors()


# ----------------------------------------------------------------------------- the transformation

def test_the_layer_transforms_with_the_power_into_the_channel(unit):
    """Check off: force = sqrt(2b) v - b v_M, u = sqrt(2b) v_M - v, and v_M F = u^2/2 - v^2/2 with F = -force."""
    layer = unit("WaveVariables")
    layer.initialize(b=B_WAVE, enabled=False)
    v_in, v_M = np.array([0.3, -0.7, 1.1, 0.05]), np.array([0.2, 0.1, -0.4, 0.9])
    layer.set(f=v_in, packet_count=1, v_M=v_M)
    layer.step(0.0, H)
    force, u = layer["force"], layer["u"]
    np.testing.assert_allclose(force, np.sqrt(2 * B_WAVE) * v_in - B_WAVE * v_M, rtol=1e-14)
    np.testing.assert_allclose(u, np.sqrt(2 * B_WAVE) * v_M - v_in, rtol=1e-14)
    np.testing.assert_allclose(v_M * -force, 0.5 * u ** 2 - 0.5 * v_in ** 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(layer["cue_rendered"], force)        # K_M y_bar = K_M x0 = 0
    np.testing.assert_array_equal(layer["y_bar"], [0.0] * 4)
    assert layer["wave_energy"] == pytest.approx(H * np.sum(0.5 * u ** 2 - 0.5 * v_in ** 2), rel=1e-12)
    assert layer["packets_received"] == 1


@pytest.mark.parametrize("c_over_b", [1.0, 0.25, 3.0, 0.0])
def test_the_remote_is_impedance_matched(unit, c_over_b):
    """A remote damper F_s = c xdot_s reflects v_s = u (b - c)/(b + c): nothing when c = b, all of it
    (v_s = u) in free space, and the power it takes is u^2/2 - v_s^2/2."""
    remote = unit("WaveRemote")
    remote.initialize(b=B_WAVE, match_impedance=False)   # the bare transformation against an outside damper
    u = np.array([0.5, -1.2, 0.8, 2.0])
    c = c_over_b * B_WAVE
    f_s = c * np.sqrt(2 * B_WAVE) * u / (B_WAVE + c)      # F_s = c xdot_s with xdot_s = (sqrt(2b) u - F_s)/b
    remote.set(u=u, F_s=f_s, packet_count=1)
    remote.step(0.0, 0.002)
    xdot, v_s = remote["xdot_s"], remote["v_s"]
    np.testing.assert_allclose(f_s, c * xdot, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(v_s, u * (B_WAVE - c) / (B_WAVE + c), rtol=1e-13, atol=1e-15)
    if c_over_b == 1.0:
        np.testing.assert_allclose(v_s, 0.0, atol=1e-15)
    assert remote["power"] == pytest.approx(np.sum(0.5 * u ** 2 - 0.5 * v_s ** 2), rel=1e-12)
    assert remote["energy_delivered"] == pytest.approx(remote["wave_energy"], rel=1e-12)
    assert remote["energy_delivered"] == pytest.approx(0.002 * np.sum(c * xdot ** 2), rel=1e-12)


def test_the_matched_remote_absorbs_every_incoming_wave(unit):
    """With match_impedance (the default) the remote is terminated by the wave impedance: whatever wave u comes
    in, the wave going back is the cue's alone, v_s = cue / sqrt(2b) (no reflection), and the books agree."""
    remote = unit("WaveRemote")
    remote.initialize(b=B_WAVE)
    cue = np.array([0.5, -1.0, 0.0, 1.5])
    for u in (np.zeros(4), np.array([0.5, -1.2, 0.8, 2.0]), np.array([-3.0, 0.1, 2.2, -0.4])):
        remote.set(u=u, cue=cue, packet_count=1)
        remote.step(0.0, 0.002)
        np.testing.assert_allclose(remote["v_s"], cue / np.sqrt(2 * B_WAVE), rtol=1e-13, atol=1e-15)
        assert remote["power"] == pytest.approx(np.sum(0.5 * u ** 2 - 0.5 * remote["v_s"] ** 2), rel=1e-12, abs=1e-15)


def test_the_check_keeps_the_worst_next_step_affordable(unit):
    """Check on: the force is the received one scaled by alpha = sqrt((E_L - E_min) / cost), cost =
    sum f^2 h / (4 B), and the wave used is w0 + alpha (v - w0), w0 = sqrt(b/2) v_M (zero force)."""
    layer = unit("WaveVariables")
    B = np.array([2.0, 2.0, 1.0, 3.0])
    layer.initialize(b=B_WAVE, B_M=B, E_init=2e-4, E_min=1e-4)
    v_in, v_M = np.array([1.0, -0.5, 0.7, 0.2]), np.array([0.0, 0.1, 0.0, -0.2])
    layer.set(f=v_in, packet_count=1, v_M=v_M)
    layer.step(0.0, H)
    raw = np.sqrt(2 * B_WAVE) * v_in - B_WAVE * v_M
    alpha = math.sqrt(1e-4 / np.sum(raw ** 2 * H / (4 * B)))
    assert 0 < alpha < 1 and layer["scale"] == pytest.approx(alpha, rel=1e-12)
    np.testing.assert_allclose(layer["force"], alpha * raw, rtol=1e-12)
    w0 = np.sqrt(B_WAVE / 2) * v_M
    np.testing.assert_allclose(layer["v_used"], w0 + alpha * (v_in - w0), rtol=1e-12)
    np.testing.assert_allclose(layer["u"], np.sqrt(2 * B_WAVE) * v_M - layer["v_used"], rtol=1e-12, atol=1e-15)
    # the worst displacement dx = f h / (2B) of the next step takes E_L down to E_min exactly
    dx = layer["force"] * H / (2 * B)
    layer.set(x_M=dx)
    layer.step(H, H)
    assert layer["stored_energy"] == pytest.approx(1e-4, rel=1e-9)


def test_an_axis_without_damping_gets_no_force_under_the_check(unit):
    layer = unit("WaveVariables")
    layer.initialize(b=B_WAVE, B_M=[2.0, 0.0, 2.0, 2.0], E_init=10.0)
    layer.set(f=[0.0, 0.1, 0.0, 0.0], packet_count=1)
    layer.step(0.0, H)
    assert layer["scale"] == 0.0
    np.testing.assert_array_equal(layer["force"], [0.0] * 4)


# ----------------------------------------------------------------------------- in the loops

def _variant(tmp_path, base, overlay):
    """The overlay file merged onto its base, as the variant sweeps do (a file extending the base)."""
    path = tmp_path / f"{Path(overlay).stem}_on_{Path(base).stem}.yaml"
    path.write_text(f"extends: {LAYERS / base}\n" + (LAYERS / overlay).read_text(encoding="utf-8"), encoding="utf-8")
    return path


def _run(tmp_path, base, overlay, changes=None, enabled=True, signals=()):
    case = {"extends": str(_variant(tmp_path, base, overlay)), **(changes or {})}
    layer = case.setdefault("units", {}).setdefault("layer", {})
    layer.setdefault("parameters", {})["enabled"] = enabled
    case["record"] = {"every": 0.001, "signals": PASSIVITY + BOOKS + list(signals)}
    case["plots"], case["summary"] = [], Replace()      # the analyses of the file read signals not recorded here
    run = run_in_memory(load_scenario(case, origin=tmp_path / "case.yaml"))
    assert run.summary["completed"], run.summary["error"]
    return run


def _column(run, name):
    return run.data[:, run.columns.index(name)]


def _margin(run):
    return passivity(run.columns, run.data, PASSIVITY)["min_margin_J"]


def _lossless(delay, remote_step=0.001, cue=None):
    """Both links with a constant delay and no loss; the remote as fast as the layer."""
    no_loss = Replace(model="none")
    changes = {"duration": 4.0,
               "channels": {"downlink": Replace(delay=delay, loss=no_loss), "uplink": Replace(delay=delay)},
               "units": {"remote": {"step": remote_step}}}
    if cue is not None:
        changes["inputs"] = [{"to": "remote.cue", "rate": remote_step, "signal": cue}]
    return changes


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.3])
def test_the_channel_is_passive_for_a_constant_delay(tmp_path, project_fmus, delay):
    """Check off, no loss: the channel stores sum h (u_m^2/2 - v_m^2/2) - sum h (u_s^2/2 - v_s^2/2) >= 0 (the
    waves in flight), whatever the remote does (here the scripted cue, an active remote)."""
    run = _run(tmp_path, "haptic_loop.yaml", "wave.yaml", _lossless(delay), enabled=False)
    sent = _column(run, "layer.wave_energy")
    stored = sent - _column(run, "remote.wave_energy")
    assert stored.min() >= -1e-12 * (1 + abs(sent).max()), stored.min()      # to rounding of the sums
    assert stored.max() > 1e-4          # waves in flight hold energy (a tick at least: the remote answers next tick)


def test_the_layer_books_the_exact_work_and_the_port_power(tmp_path, project_fmus):
    """E_L = E_init - the work of the force on the device (MasterDevice.work_layer) + the harvest, to
    rounding; and the exact work agrees with the sampled wave power at the port to O(h)."""
    run = _run(tmp_path, "haptic_loop.yaml", "wave.yaml", _lossless(0.1), enabled=False)
    e_l, harvested = _column(run, "layer.stored_energy"), _column(run, "layer.energy_harvested")
    np.testing.assert_allclose(e_l, -_column(run, "master.work_layer") + harvested, rtol=0, atol=1e-12)
    port = e_l - harvested
    wave = _column(run, "layer.wave_energy")
    assert abs(port - wave).max() < 0.02 * abs(wave).max(), (abs(port - wave).max(), abs(wave).max())


def test_a_passive_remote_over_a_constant_delay_keeps_the_port_passive_without_the_check(tmp_path, project_fmus):
    """Free space at the remote (F_s = 0, which reflects every wave) over 0.3 s: passive with the check off."""
    quiet = {"type": "constant", "value": 0.0}
    run = _run(tmp_path, "haptic_loop.yaml", "wave.yaml", _lossless(0.3, cue=quiet), enabled=False)
    assert _margin(run) >= -1e-9
    assert abs(_column(run, "master.work_layer")).max() > 1e-4       # the channel did act on the device


def test_at_rest_the_device_feels_the_cue_as_with_the_other_layers(tmp_path, project_fmus):
    """The remote's `cue` is the force the device should feel (the f PSPM and TDPA receive): with the device held
    by a stiff hand, lossless links and the check off, the layer's force settles on the cue, sign included."""
    cue = [0.5, -1.0, 0.0, 1.5]
    changes = _lossless(0.05, cue={"type": "constant", "value": cue})
    changes["units"]["operator"] = {"parameters": {"K_h": 2000.0, "B_h": 50.0}, "script": []}
    run = _run(tmp_path, "haptic_loop.yaml", "wave.yaml", changes, enabled=False, signals=["layer.force"])
    force = run.data[:, [run.columns.index(f"layer.force[{k}]") for k in range(1, 5)]]
    np.testing.assert_allclose(force[-1], cue, atol=0.02)


@pytest.mark.parametrize("base,overlay", [("haptic_loop.yaml", "wave.yaml"),
                                          ("position_loop.yaml", "wave_position.yaml")])
def test_the_shipped_variants_hold_the_bound_and_the_bare_waves_do_not(tmp_path, project_fmus, base, overlay):
    """Over the bases' lossy (and, in the haptic loop, jittery) links with an active remote (the scripted cue,
    the echo): the check keeps the bound; the bare waves (no check, no matched termination) generate energy."""
    on = _run(tmp_path, base, overlay)
    bare = _run(tmp_path, base, overlay, {"units": {"remote": {"parameters": {"match_impedance": False}}}},
                enabled=False)
    assert _margin(on) >= -1e-9, _margin(on)
    assert _margin(bare) < -0.05, _margin(bare)


def test_without_the_check_the_matched_waves_violate_the_bound_against_the_active_cue(tmp_path, project_fmus):
    """The check is what holds the bound in the haptic base: the matched termination alone does not (the scripted
    cue is active). In the position base it does, up to 0.5 s: the layer's own −b ẋ damps the echo loop
    (docs/design.md §3.11)."""
    assert _margin(_run(tmp_path, "haptic_loop.yaml", "wave.yaml", enabled=False)) < -0.05
    assert _margin(_run(tmp_path, "position_loop.yaml", "wave_position.yaml", enabled=False)) >= -1e-9

@pytest.mark.parametrize("seed", range(12))
def test_the_check_holds_the_bound_for_random_networks_cues_and_impedances(tmp_path, project_fmus, seed):
    rng = np.random.default_rng([seed, 27])
    downlink, _ = random_network(rng, (seed, "wave", "downlink"))
    uplink, _ = random_network(rng, (seed, "wave", "uplink"))
    cue, _ = random_cue(rng, 2.5)
    b = float(rng.choice([0.2, 2.0, 20.0]))
    rate = float(rng.choice([0.001, 0.002]))
    changes = {"duration": 2.5, "seed": seed,
               "channels": {"downlink": Replace(downlink), "uplink": Replace(uplink)},
               "units": {"layer": {"parameters": {"b": b, "E_init": float(rng.choice([0.0, 0.01]))}},
                         "remote": {"step": rate, "parameters": {"b": b}},
                         "operator": {"script": [
                             {"t": 0.2, "axis": int(rng.integers(1, 5)), "move": float(rng.uniform(-0.06, 0.06)),
                              "duration": 0.3},
                             {"t": float(rng.uniform(0.6, 1.5)), "axis": "all", "letgo": True}]}},
               "inputs": [{"to": "remote.cue", "rate": rate, "signal": cue}]}
    run = _run(tmp_path, "haptic_loop.yaml", "wave.yaml", changes)
    assert _margin(run) >= -1e-9, (seed, downlink, uplink, cue, b)
    assert _column(run, "layer.stored_energy").min() >= -1e-12


@pytest.mark.parametrize("seed", range(4))
def test_the_check_holds_the_bound_in_random_position_loops(tmp_path, project_fmus, seed):
    rng = np.random.default_rng([seed, 28])
    downlink, _ = random_network(rng, (seed, "wave_position", "downlink"))
    uplink = {"delay": float(rng.uniform(0.0, 0.6))}      # the echo's position and the wave share it
    changes = {"duration": 4.0, "seed": seed,
               "channels": {"downlink": Replace(downlink), "uplink": Replace(uplink)}}
    run = _run(tmp_path, "position_loop.yaml", "wave_position.yaml", changes)
    assert _margin(run) >= -1e-9, (seed, downlink, uplink)
