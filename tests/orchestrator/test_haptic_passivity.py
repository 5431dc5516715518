"""PSPM passivity end to end through the orchestrator (docs/design.md §3).

∫₀ᵗ τ_h·ẋ dt ≥ −(½ẋ₀ᵀMẋ₀ + ½‖x₀−ȳ₀‖²_K + E₀) at every recorded instant, whatever
the delay, jitter, reordering, loss or cue — and its counter-example with PSPM off.
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.campaign.cases import LOSS_PARAMETER_DRAWS
from telecosim.orchestrator.core.network import LOSS_KINDS
from telecosim.orchestrator.post.analysis import passivity
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PASSIVITY = ["master.work_human", "master.kinetic_energy", "master.spring_energy", "pspm.reservoir_energy"]
CUES = {
    "steps": lambda rng: {"type": "steps", "times": [0.3, 1.0], "values": [rng.uniform(-3, 3, 4).tolist(),
                                                                           rng.uniform(-3, 3, 4).tolist()]},
    "chirp": lambda rng: {"type": "chirp", "amplitude": float(rng.uniform(0.5, 4)), "f0": 0.5, "f1": 30.0,
                          "duration": 2.0},
    "noise": lambda rng: {"type": "noise", "std": float(rng.uniform(0.5, 4))},
    "flip": lambda rng: {"type": "alternating", "amplitude": float(rng.uniform(0.5, 4))},
    "sine": lambda rng: {"type": "sine", "amplitude": float(rng.uniform(0.5, 4)), "frequency": float(rng.uniform(1, 20))},
}


def random_case(seed):
    """A haptic-loop scenario with a random network and cue, as a dict."""
    rng = np.random.default_rng(seed)
    base = yaml.safe_load((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"))
    base.update(name=f"case{seed}", duration=2.5, seed=seed)
    delay = float(rng.choice([0.0, rng.uniform(0, 1.0)]))
    loss_kind = str(rng.choice(list(LOSS_KINDS)))           # every model of the catalogue, as the campaign
    loss = {"model": loss_kind, **LOSS_PARAMETER_DRAWS[loss_kind](rng)}     # draws its parameters
    base["channels"]["downlink"] = {"delay": delay, "jitter": float(rng.uniform(0, delay)),
                                    "order": str(rng.choice(["fifo", "reorder"])), "loss": loss}
    cue = str(rng.choice(sorted(CUES)))
    base["inputs"][0]["signal"] = CUES[cue](rng)
    base["inputs"][0]["rate"] = float(rng.choice([0.001, 0.002, 0.01]))
    base["units"]["pspm"]["parameters"]["E_init"] = float(rng.choice([0.0, 0.01]))
    base["units"]["operator"]["script"] = [
        {"t": 0.2, "axis": int(rng.integers(1, 5)), "move": float(rng.uniform(-0.06, 0.06)), "duration": 0.3},
        {"t": float(rng.uniform(0.6, 1.5)), "axis": "all", "letgo": True}]
    base["record"] = {"every": 0.001, "signals": PASSIVITY}
    base["plots"] = []
    base["summary"] = {}
    return base, f"delay={delay:.3f} loss={loss} cue={cue}"


def run_case(tmp_path, case, enabled=True):
    case["units"]["pspm"]["parameters"]["enabled"] = enabled
    result = run_in_memory(load_scenario(case, origin=tmp_path / f"{case['name']}.yaml"))
    assert result.summary["completed"], result.summary["error"]
    return passivity(result.columns, result.data, PASSIVITY)


@pytest.mark.parametrize("seed", range(50))
def test_pspm_passive_for_random_networks_and_cues(tmp_path, project_fmus, seed):
    case, label = random_case(seed)
    result = run_case(tmp_path, case)
    assert result["min_margin_J"] >= -1e-9, f"seed {seed} ({label}): {result}"


def test_without_pspm_the_same_loop_generates_energy(tmp_path, project_fmus):
    """The counter-example: the shipped haptic loop with PSPM off violates the bound."""
    case = yaml.safe_load((SCENARIOS / "haptic_loop_pspm_off.yaml").read_text(encoding="utf-8"))
    case["record"]["signals"] = PASSIVITY
    case["plots"], case["summary"] = [], {}
    off = run_case(tmp_path, case, enabled=False)
    on = run_case(tmp_path, case, enabled=True)
    assert off["min_margin_J"] < -0.05, off      # the device pushed the hand: energy came from nowhere
    assert on["min_margin_J"] >= -1e-9, on


def test_the_cases_cover_every_loss_model_of_the_catalogue(monkeypatch):
    """The loss models come from network.LOSS_KINDS: a new one is drawn without editing this file."""
    from telecosim.orchestrator.core import network
    monkeypatch.setitem(network.LOSS_KINDS, "fake", network.LossKind("fake", 99))
    monkeypatch.setitem(LOSS_PARAMETER_DRAWS, "fake", lambda rng: {})
    drawn = {random_case(seed)[0]["channels"]["downlink"]["loss"]["model"] for seed in range(50)}
    assert drawn == set(network.LOSS_KINDS)
