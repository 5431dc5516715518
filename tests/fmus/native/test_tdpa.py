"""TDPA (docs/design.md §3.10) through the FMI C interface: the observer's books, the controller's force,
and the defining property in closed loop with the MasterDevice (E_L >= E_min at every step and
d(KE + S + E_L) <= dW_h for random hands, cues, delays and losses), then the layer variant in the two base
scenarios of scenarios/stability/layers/ and its counterfactual (the controller off)."""
from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest

from native_harness import expect_error
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.yamlsource import Replace
from telecosim.orchestrator.post.analysis import passivity

H = 1e-3
K = np.array([50.0, 80.0, 120.0, 50.0])
B = np.array([2.0, 1.0, 4.0, 0.5])
LAYERS = Path(__file__).resolve().parents[3] / "scenarios" / "stability" / "layers"


def _tdpa(make_unit, **params):
    unit = make_unit("TDPA")
    params.setdefault("K_M", K)
    params.setdefault("B_M", B)
    unit.initialize(**params)
    return unit


def _worst_step_loss(force, b=B):
    """The controller's bound on the next step's loss of observed energy: sum h F^2 / (4 B)."""
    return float(np.sum(H * force * force / (4.0 * b)))


def _cue(unit, f, count):
    unit.set(f=f, packet_count=count)


# --------------------------------------------------------------------- the unit alone

def test_initial_outputs(make_unit):
    x0 = [0.01, -0.02, 0.0, 0.03]
    unit = _tdpa(make_unit, x0=x0, E_init=0.5)
    np.testing.assert_array_equal(unit["y_bar"], x0)
    np.testing.assert_array_equal(unit["force"], np.zeros(4))
    np.testing.assert_array_equal(unit["cue_rendered"], np.zeros(4))   # K_M (y_bar - x0) + force: the force
    assert unit["stored_energy"] == 0.5 and unit["alpha"] == 0.0 and unit["force_scale"] == 1.0


def test_observer_books_the_work_and_the_harvest(make_unit):
    """E_k = E_k-1 + sum B dx^2 / h - F_k-1 . dx, with F_k-1 the force of the previous step (E_init large:
    the controller inactive, F = f)."""
    unit = _tdpa(make_unit, E_init=10.0)
    f = np.array([1.0, -2.0, 0.5, 3.0])
    _cue(unit, f, 1)
    unit.step(0.0, H)                       # device still: nothing booked, the force is f from now on
    assert unit["stored_energy"] == 10.0
    np.testing.assert_array_equal(unit["force"], f)
    dx = np.array([1e-4, 2e-4, -3e-4, 0.0])
    unit.set(x_M=dx)
    unit.step(H, H)
    harvest = np.sum(B * dx * dx) / H
    assert unit["energy_harvested"] == pytest.approx(harvest, rel=1e-12)
    assert unit["work_layer"] == pytest.approx(f @ dx, rel=1e-12)
    assert unit["stored_energy"] == pytest.approx(10.0 + harvest - f @ dx, rel=1e-12)
    assert unit["energy_pc"] == 0.0         # nothing withheld while F = f


def test_controller_inactive_while_the_observer_covers_the_worst_step(make_unit):
    """F = f exactly (alpha 0) while E - E_min >= sum h f^2 / (4 B), the worst one-step loss of the cue;
    active just below it."""
    f = np.array([2.0, 0.0, -1.0, 0.5])
    need = _worst_step_loss(f)
    for margin, active in ((1.0001, False), (0.9999, True)):
        unit = _tdpa(make_unit, E_init=0.3 + margin * need, E_min=0.3)
        _cue(unit, f, 1)
        unit.set(v_M=[0.1, 0.2, -0.1, 0.3])
        unit.step(0.0, H)
        if active:
            assert unit["alpha"] > 0 and not np.array_equal(unit["force"], f)
        else:
            np.testing.assert_array_equal(unit["force"], f)          # exactly the cue
            np.testing.assert_array_equal(unit["cue_rendered"], f)   # K_M y_bar + force, x0 = 0
            assert unit["alpha"] == 0.0 and unit["force_scale"] == 1.0


def test_controller_damps_when_the_cue_pushes_along_the_motion(make_unit):
    """Short of energy, f . v > 0: the least damping alpha >= 0 with F = f - alpha v on the boundary of the
    one-step-safe set (its loss exactly the budget); any smaller alpha would leave it."""
    f = np.array([2.0, 1.0, 0.0, 0.0])
    v = np.array([0.05, 0.0, 0.0, 0.0])
    budget = 0.5 * _worst_step_loss(f)
    unit = _tdpa(make_unit, E_init=budget)
    _cue(unit, f, 1)
    unit.set(v_M=v)
    unit.step(0.0, H)
    alpha, force = unit["alpha"], unit["force"]
    assert alpha > 0 and unit["force_scale"] == 1.0
    np.testing.assert_allclose(force, f - alpha * v, rtol=1e-14)
    assert _worst_step_loss(force) == pytest.approx(budget, rel=1e-12)
    assert _worst_step_loss(f - 0.99 * alpha * v) > budget


def test_controller_scales_when_damping_cannot(make_unit):
    """Short of energy with the device still (a damper has no grip): F = beta f, the loss exactly the
    budget; with no energy at all, no force."""
    f = np.array([1.0, -1.0, 2.0, 0.5])
    budget = 0.25 * _worst_step_loss(f)
    unit = _tdpa(make_unit, E_init=budget)
    _cue(unit, f, 1)
    unit.step(0.0, H)
    assert unit["alpha"] == 0.0
    assert unit["force_scale"] == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(unit["force"], 0.5 * f, rtol=1e-12)
    empty = _tdpa(make_unit, E_init=0.0)
    _cue(empty, f, 1)
    empty.step(0.0, H)
    np.testing.assert_array_equal(empty["force"], np.zeros(4))


def test_a_lost_packet_holds_the_cue(make_unit):
    unit = _tdpa(make_unit, E_init=10.0)
    f = np.array([1.0, 2.0, 3.0, 4.0])
    _cue(unit, f, 1)
    unit.step(0.0, H)
    unit.set(f=[-9.0, -9.0, -9.0, -9.0])     # same packet_count: no new packet, the value is not read
    for k in range(1, 5):
        unit.step(k * H, H)
        np.testing.assert_array_equal(unit["cue"], f)
        np.testing.assert_array_equal(unit["force"], f)
    unit.set(packet_count=3)                  # counts may jump
    unit.step(5 * H, H)
    np.testing.assert_array_equal(unit["force"], np.full(4, -9.0))
    assert unit["packets_received"] == 2


def test_invalid_parameters(make_unit):
    unit = make_unit("TDPA")
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(B_M=[2.0, 0.0, 2.0, 2.0], E_min=0.5, E_init=0.1, E_max=0.05)
    expect_error(unit.fmu.exitInitializationMode)
    errors = "\n".join(unit.errors())
    assert "B_M[2] = 0 must be > 0" in errors
    assert "E_init = 0.1 must be >= E_min = 0.5" in errors
    assert "E_max = 0.05 must be >= E_init = 0.1" in errors


# --------------------------------------------------------------------- with the device, random cases

class Link:
    """One-way link: delay + uniform jitter, Bernoulli or Gilbert-Elliott loss (bad state: all lost); the
    receiver keeps the newest packet by send order (an older late one is dropped)."""

    def __init__(self, rng, delay, jitter, loss):
        self.rng, self.delay, self.jitter, self.loss = rng, delay, jitter, loss
        self.queue, self.seq, self.newest, self.count, self.value, self.bad = [], 0, -1, 0, None, False

    def _lost(self):
        if self.loss[0] == "bernoulli":
            return self.rng.random() < self.loss[1]
        _, p_gb, p_bg = self.loss
        self.bad = self.rng.random() < (1.0 - p_bg if self.bad else p_gb)
        return self.bad

    def send(self, t, payload):
        self.seq += 1
        if not self._lost():
            heapq.heappush(self.queue, (t + self.delay + self.rng.uniform(0.0, self.jitter), self.seq, payload))

    def receive(self, t):
        while self.queue and self.queue[0][0] <= t + 1e-12:
            _, seq, payload = heapq.heappop(self.queue)
            if seq > self.newest:
                self.newest, self.value, self.count = seq, payload, self.count + 1


def _random_case(seed):
    rng = np.random.default_rng(seed)
    stationary = rng.uniform(0.0, 0.3)
    if seed % 2:
        p_bg = rng.uniform(0.1, 0.5)
        loss = ("gilbert_elliott", stationary * p_bg / (1.0 - stationary), p_bg)
    else:
        loss = ("bernoulli", stationary)
    delay = rng.uniform(0.0, 0.5)
    e_init = 0.0 if seed % 3 == 0 else rng.uniform(0.0, 0.01)
    return {"rng": rng, "M": rng.uniform(0.1, 2.0, 4), "B_M": rng.uniform(0.2, 10.0, 4),
            "K_M": rng.uniform(0.0, 400.0, 4), "x0": rng.normal(0.0, 0.02, 4), "v0": rng.normal(0.0, 0.1, 4),
            "E_init": e_init, "E_min": rng.uniform(0.0, e_init), "E_max": float(rng.choice([1e9, e_init + 0.01])),
            "delay": delay, "jitter": rng.uniform(0.0, 0.5 - delay), "loss": loss,
            "period": int(rng.choice([1, 2, 5, 20])), "cue": CUES[seed % len(CUES)],
            "hand": HANDS[(seed // len(CUES)) % len(HANDS)], "gain": rng.uniform(0.5, 3.0),
            "levels": rng.normal(0.0, 2.0, (64, 4)), "hold": rng.uniform(0.05, 0.5)}


def _cue_value(case, t, history, v):
    """What the robot side sends (N): steps, a chirp, or active feedback of the delayed device (a spring
    to its position, a negative damper on its velocity)."""
    kind, g = case["cue"], case["gain"]
    if kind == "steps":
        return case["levels"][int(t / case["hold"]) % 64]
    if kind == "chirp":
        return 2.0 * np.sin(2 * np.pi * (0.5 * t + 5.0 * t * t) + np.arange(4))
    if kind == "spring":
        return g * case["K_M"] * history[-1]
    return g * 10.0 * v                                     # "push": along the motion


CUES = ("steps", "chirp", "spring", "push")


def _hand(case, t, x, v, force):
    """The human's force for the next step (unknown to the layer)."""
    kind, rng = case["hand"], case["rng"]
    if kind == "spring":                                    # a hand tracking a moving target
        return 200.0 * (0.03 * np.sin(3.0 * t + np.arange(4)) - x) - 5.0 * v
    if kind == "grip":                                      # a stiff grip: the device nearly still
        return 3000.0 * (case["x0"] - x) - 30.0 * v
    if kind == "yield":                                     # helps the layer's force do work (bounded)
        return 3.0 * np.tanh(force)
    return rng.normal(0.0, 3.0, 4)                          # "noise"


HANDS = ("spring", "grip", "yield", "noise")


class DeviceLoop:
    """MasterDevice then TDPA each tick (the scenarios' Gauss-Seidel order), the hand's force computed
    after the layer from the device's state; reused across cases through fmi2Reset."""

    def __init__(self, make_unit):
        self.master = make_unit("MasterDevice", "master")
        self.layer = make_unit("TDPA", "layer")

    def run(self, case, enabled, steps):
        m, p = self.master, self.layer
        m.reset()
        p.reset()
        m.initialize(M=case["M"], B_M=case["B_M"], K_M=case["K_M"], x0=case["x0"], v0=case["v0"], y_bar=case["x0"])
        p.initialize(K_M=case["K_M"], B_M=case["B_M"], x0=case["x0"], E_init=case["E_init"], E_min=case["E_min"],
                     E_max=case["E_max"], enabled=enabled)
        m_in = m.real_writer("tau_h", "y_bar", "f_layer")
        m_out = m.real_reader("x_M", "v_M", "work_human", "kinetic_energy", "spring_energy", "work_layer")
        p_in, p_f = p.real_writer("x_M", "v_M"), p.real_writer("f")
        p_out = p.real_reader("y_bar", "force", "stored_energy", "work_layer")
        count_vr = [p.vr["packet_count"]]
        link = Link(case["rng"], case["delay"], case["jitter"], case["loss"])
        out = m_out()
        x, v, energy = out[:4], out[4:8], out[9] + out[10] + case["E_init"]
        h0, w_prev, tau_h, y_bar, force = energy, 0.0, np.zeros(4), case["x0"].copy(), np.zeros(4)
        history, count = [x.copy()], 0
        worst = {"margin": math.inf, "E_L": math.inf, "step_excess": -math.inf, "books": 0.0, "forced": 0.0}
        for k in range(steps):
            t = (k + 1) * H
            m_in(np.concatenate([tau_h, y_bar, force]))
            m.step(k * H, H)
            out = m_out()
            x, v, w_h = out[:4], out[4:8], out[8]
            history.append(x.copy())
            if k % case["period"] == 0:
                link.send(t, _cue_value(case, t, history, v))
            link.receive(t)
            if link.count != count:
                count = link.count
                p_f(link.value)
                p.fmu.setInteger(count_vr, [count])
            p_in(np.concatenate([x, v]))
            p.step(k * H, H)
            pout = p_out()
            y_bar, force, e_l = pout[:4], pout[4:8], pout[8]
            energy_now = out[9] + out[10] + e_l
            worst["step_excess"] = max(worst["step_excess"], (energy_now - energy) - (w_h - w_prev))
            worst["E_L"] = min(worst["E_L"], e_l - case["E_min"])
            worst["margin"] = min(worst["margin"], w_h + h0)
            worst["books"] = max(worst["books"], abs(pout[9] - out[11]))
            if link.value is not None:   # how far the force is from the held cue (0: the cue exactly)
                worst["forced"] = max(worst["forced"], float(np.max(np.abs(force - link.value))))
            energy, w_prev = energy_now, w_h
            tau_h = _hand(case, t, x, v, force)
            if not np.all(np.isfinite(x)) or abs(w_h) > 1e6:
                break
        return {**worst, "k": k, "packets": count}


def test_without_the_controller_the_observer_goes_negative_on_an_active_cue(make_unit):
    """A cue pushing along the device's (delayed) motion, a negative damper, generates energy: with the
    controller off the force is the cue and the observer goes negative; on, it stays >= E_min."""
    loop = DeviceLoop(make_unit)
    case = {**_random_case(3), "delay": 0.05, "jitter": 0.0, "loss": ("bernoulli", 0.1), "E_init": 0.0,
            "E_min": 0.0, "gain": 3.0}
    assert case["cue"] == "push"
    off = loop.run(case, False, 2000)
    assert off["E_L"] < -1e-3 and off["forced"] == 0.0, off
    on = loop.run({**case, "rng": np.random.default_rng(3)}, True, 2000)
    assert on["E_L"] >= -1e-12 and on["forced"] > 0.0, on


N_CASES = 48
DURATION = 2.0


def test_passivity_of_device_and_layer_randomized(make_unit):
    """With the controller on, at every step E_L >= E_min and d(KE + S + E_L) <= dW_h (to round-off), so the
    bound W_h >= -H(0) holds: random M, B, K, cues (active ones included), hands (one helping the layer's
    force), delays 0-0.5 s with jitter, Bernoulli and Gilbert-Elliott loss 0-30 %, update periods. The observer
    books exactly the device's work_layer. The same cases with the controller off mostly break the bound."""
    loop = DeviceLoop(make_unit)
    steps = int(DURATION / H)
    violated_off, worst, excess, floor = [], None, -math.inf, math.inf
    for seed in range(N_CASES):
        case = _random_case(seed)
        r = loop.run(case, True, steps)
        assert r["k"] == steps - 1, f"seed {seed}: diverged"
        assert r["E_L"] >= -1e-12, (seed, case["cue"], case["hand"], r)
        assert r["step_excess"] <= 1e-12, (seed, case["cue"], case["hand"], r)
        assert r["margin"] >= -1e-9, (seed, r)
        assert r["books"] <= 1e-12 * max(1.0, abs(r["margin"])), (seed, r)
        worst = r if worst is None or r["margin"] < worst["margin"] else worst
        excess, floor = max(excess, r["step_excess"]), min(floor, r["E_L"])
        off = loop.run(_random_case(seed), False, steps)
        if off["margin"] < -1e-9:
            violated_off.append(seed)
    print(f"\n{N_CASES} cases: worst margin {worst['margin']:.3e} J, E_L - E_min >= {floor:.3e} J, "
          f"d(KE + S + E_L) - dW_h <= {excess:.3e} J; controller off: "
          f"{len(violated_off)}/{N_CASES} violate the bound")
    assert len(violated_off) >= N_CASES // 3


# --------------------------------------------------------------------- the layer variant in the scenarios

def _with_tdpa(base, tmp_path, enabled=True, **overlay):
    """The base scenario with the tdpa.yaml overlay (and `overlay` merged on top), loaded in memory."""
    variant = tmp_path / f"{base}_tdpa.yaml"
    variant.write_text(f"extends: {LAYERS / (base + '.yaml')}\n" + (LAYERS / "tdpa.yaml").read_text(encoding="utf-8"),
                       encoding="utf-8")
    mapping = {"extends": str(variant), **overlay}
    if not enabled:
        mapping["units"] = {"layer": {"parameters": {"enabled": False}}}
    return run_in_memory(load_scenario(mapping, origin=tmp_path))


def _bound(run):
    assert run.summary["completed"], run.summary
    return passivity(run.columns, run.data, ["master.work_human", "master.kinetic_energy", "master.spring_energy",
                                             "layer.stored_energy"])


@pytest.mark.parametrize("base", ["haptic_loop", "position_loop"])
def test_the_variant_keeps_both_base_scenarios_passive(base, tmp_path):
    run = _with_tdpa(base, tmp_path)
    assert run.scenario.units["layer"].fmu == "TDPA"
    result = _bound(run)
    assert result["holds"], result
    stored = run.data[:, run.columns.index("layer.stored_energy")]
    assert stored.min() >= -1e-12


def test_the_position_loop_without_the_controller_breaks_the_bound(tmp_path):
    """The counterfactual: the active delayed spring with the observer only (enabled: false)."""
    result = _bound(_with_tdpa("position_loop", tmp_path, enabled=False))
    assert not result["holds"] and result["min_margin_J"] < -1.0, result


def _random_network(seed):
    rng = np.random.default_rng(seed)
    stationary = rng.uniform(0.0, 0.3)
    if seed % 2:
        p_bg = rng.uniform(0.1, 0.5)
        loss = {"model": "gilbert_elliott", "p_good_to_bad": stationary * p_bg / (1 - stationary),
                "p_bad_to_good": p_bg, "loss_good": 0.0, "loss_bad": 1.0}
    else:
        loss = {"model": "bernoulli", "p": stationary}
    delay = float(rng.uniform(0.0, 0.5))
    return int(rng.integers(0, 2**31)), delay, float(rng.uniform(0.0, min(delay, 0.5 - delay))), loss


@pytest.mark.parametrize("seed", range(8))
def test_the_variant_is_passive_over_random_networks(seed, tmp_path):
    """Both base scenarios with random delays (0-0.5 s, jitter), Bernoulli or Gilbert-Elliott loss 0-30 %
    and run seeds: the bound holds with the controller on."""
    run_seed, delay, jitter, loss = _random_network(seed)
    haptic = {"seed": run_seed, "channels": {"downlink": {"delay": delay, "jitter": jitter, "loss": Replace(loss)}}}
    position = {"seed": run_seed, "channels": {"uplink": {"delay": delay, "jitter": jitter},
                                               "downlink": {"loss": Replace(loss)}}}
    for base, overlay in (("haptic_loop", haptic), ("position_loop", position)):
        result = _bound(_with_tdpa(base, tmp_path, **overlay))
        assert result["holds"], (base, seed, delay, loss, result)


def test_with_the_controllers_off_tdpa_and_pspm_drive_the_same_device(tmp_path):
    """A force f and a spring to y_bar = f / K_M (x0 = 0) are the same device input: the counterfactuals of
    the two layers give the same run (to round-off), so the layers' comparison starts from one baseline."""
    tdpa = _with_tdpa("position_loop", tmp_path, enabled=False)
    pspm = run_in_memory(load_scenario({"extends": str(LAYERS / "position_loop.yaml"),
                                        "units": {"layer": {"parameters": {"enabled": False}}}}, origin=tmp_path))
    column = tdpa.columns.index("master.x_M[1]")
    np.testing.assert_allclose(tdpa.data[:, column], pspm.data[:, column], rtol=1e-9, atol=1e-12)
    assert _bound(tdpa)["min_margin_J"] == pytest.approx(_bound(pspm)["min_margin_J"], rel=1e-9)


def test_the_observer_is_capped(make_unit):
    unit = _tdpa(make_unit, E_init=0.01, E_max=0.01)
    unit.set(x_M=[1e-3, 0.0, 0.0, 0.0])       # a harvest of B dx^2 / h = 2e-3 J, above the cap
    unit.step(0.0, H)
    assert unit["stored_energy"] == 0.01 and unit["energy_harvested"] == pytest.approx(2e-3, rel=1e-12)
