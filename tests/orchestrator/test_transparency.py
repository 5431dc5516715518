"""The transparency metrics (orchestrator/post/analysis.py: transparency; docs/stability.md, "Transparency metrics")
on signals whose answer is known, the wall scenario through PSPM, and the layer-neutral parameter checks
(orchestrator/post/stability_checks.py: layer_warnings)."""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import yaml

from telecosim.errors import ScenarioError
from telecosim.orchestrator.core.loading import load_scenario, run_in_memory
from telecosim.orchestrator.core.yamlsource import Replace
from telecosim.orchestrator.post.analysis import delayed_rows, summarize, transparency
from telecosim.orchestrator.post.plots import _passivity_panel
from telecosim.orchestrator.post.stability_checks import layer_warnings, passivity_layers

LAYERS = Path(__file__).resolve().parents[2] / "scenarios" / "stability" / "layers"
H = 0.001
T = np.arange(2000) * H                       # 2 s at 1 ms


def recording(**signals):
    """(columns, data) of a recording: time, then each named (N, 4) or (N,) signal."""
    columns, blocks = ["time"], [T[:, None]]
    for label, values in signals.items():
        values = np.asarray(values, dtype=float).reshape(len(T), -1)
        columns += [f"{label}[{i + 1}]" for i in range(values.shape[1])] if values.shape[1] > 1 else [label]
        blocks.append(values)
    return columns, np.hstack(blocks)


def cue_signal():
    """A 4-axis cue that is zero for the first 0.5 s, then steps and sines of different sizes per axis."""
    c = np.column_stack([np.sin(2 * np.pi * 1.5 * T), 0.5 * np.cos(2 * np.pi * 3 * T), -2.0 + 0 * T,
                         np.sign(np.sin(2 * np.pi * T))])
    c[T < 0.5] = 0.0
    return c


def metrics(cue, rendered, **options):
    columns, data = recording(**{"layer.f": cue, "layer.cue_rendered": rendered})
    return transparency(columns, data, {"cue": "layer.f", "cue_rendered": "layer.cue_rendered", **options})


def test_a_perfect_rendering_delivers_all_the_cue_without_error():
    c = cue_signal()
    out = metrics(c, c.copy())
    assert out["cue_delivered_fraction"] == 1.0 and out["cue_error_rms_N"] == 0.0 and out["cue_error_ratio"] == 0.0
    assert out["cue_samples"] == int(np.sum(T >= 0.5))


def test_half_the_cue_is_half_delivered_and_half_the_rms_missed():
    c = cue_signal()
    out = metrics(c, 0.5 * c)
    assert out["cue_delivered_fraction"] == pytest.approx(0.5, rel=1e-12)
    assert out["cue_error_ratio"] == pytest.approx(0.5, rel=1e-12)
    assert out["cue_rms_N"] == pytest.approx(np.sqrt(np.mean(np.sum(c ** 2, axis=1))), rel=1e-12)


def test_a_reversed_cue_is_all_delivered_but_twice_missed():
    """The share is of magnitudes (‖·‖₁); the error sees the sign: |−c − c| = 2|c|."""
    c = cue_signal()
    out = metrics(c, -c)
    assert out["cue_delivered_fraction"] == pytest.approx(1.0, rel=1e-12)
    assert out["cue_error_ratio"] == pytest.approx(2.0, rel=1e-12)


def test_the_share_counts_only_the_samples_with_a_cue():
    """What the device renders while no cue was sent is not counted as delivered (it would give > 1)."""
    c = cue_signal()
    rendered = c.copy()
    rendered[T < 0.5] = 3.0
    assert metrics(c, rendered)["cue_delivered_fraction"] == 1.0
    assert metrics(c, rendered)["cue_error_ratio"] > 0.5          # but it is an error


def test_the_error_compares_with_the_cue_sent_one_delay_earlier():
    """c_r(t) = c(t − 50 ms): no error with cue_delay 0.05, a clear one without the shift."""
    c = cue_signal()
    shift = 50
    rendered = np.vstack([np.zeros((shift, 4)), c[:-shift]])
    shifted = metrics(c, rendered, cue_delay=0.05)
    assert shifted["cue_error_rms_N"] == 0.0 and shifted["cue_delivered_fraction"] == 1.0
    assert metrics(c, rendered)["cue_error_ratio"] > 0.3


def test_a_delay_between_samples_takes_the_sample_held_before():
    rows, earlier = delayed_rows(T, 0.0505)
    assert rows[0] == 51 and np.array_equal(earlier, rows - 51)
    rows, earlier = delayed_rows(T, 0.3)                     # a multiple of the interval: exact, despite rounding
    assert rows[0] == 300 and np.array_equal(earlier, rows - 300)
    with pytest.raises(ValueError, match="longer than the recording"):
        delayed_rows(T, 5.0)


def drift_metrics(x_M, x_remote, **options):
    columns, data = recording(**{"layer.f": cue_signal(), "layer.cue_rendered": cue_signal(), "master.x_M": x_M,
                                 "remote.x": x_remote})
    return transparency(columns, data, {"cue": "layer.f", "cue_rendered": "layer.cue_rendered", "x_M": "master.x_M",
                                        "x_remote": "remote.x", **options})


def test_the_drift_of_a_delayed_copy_is_zero_and_an_offset_is_measured():
    x_M = 0.02 * np.column_stack([np.sin(2 * np.pi * T), np.cos(3 * T), T, 0 * T])
    copy = np.vstack([np.repeat(x_M[:1], 100, axis=0), x_M[:-100]])          # x_M(t − 0.1 s)
    out = drift_metrics(x_M, copy, position_delay=0.1)
    assert out["position_drift_max_m"] == 0.0 and out["position_drift_final_m"] == 0.0
    assert drift_metrics(x_M, copy)["position_drift_max_m"] > 0.01           # without the shift: the motion
    off = copy.copy()
    off[T > 1.5, 1] += 0.003                                                 # the copy drifts 3 mm on axis 2
    out = drift_metrics(x_M, off, position_delay=0.1)
    assert out["position_drift_final_m"] == pytest.approx(0.003, rel=1e-9)
    assert out["position_drift_max_m"] == pytest.approx(0.003, rel=1e-9)


def wall_recording(K=300.0, x_w=0.01, axis=2, gain=1.0):
    """The device moves through x_w on `axis` and back; the rendered cue is −gain·K·p in contact and an
    arbitrary pull outside it (which a felt stiffness must ignore), other axes carry noise-free junk."""
    x_M = np.zeros((len(T), 4))
    x_M[:, axis - 1] = 0.03 * np.sin(np.pi * T / 2)                  # 0 → 30 mm → 0
    x_M[:, 3 if axis != 4 else 0] = 0.01 * T
    p = x_M[:, axis - 1] - x_w
    rendered = np.column_stack([np.cos(T), np.sin(T), T, -T])
    rendered[:, axis - 1] = np.where(p > 0, -gain * K * p, 5.0)
    return x_M, rendered


def wall_metrics(x_M, rendered, **wall):
    columns, data = recording(**{"layer.f": rendered, "layer.cue_rendered": rendered, "master.x_M": x_M,
                                 "wall.K_w": np.full(len(T), 300.0), "wall.x_w": np.full(len(T), 0.01),
                                 "wall.axis": np.full(len(T), 2.0)})
    spec = {"cue": "layer.f", "cue_rendered": "layer.cue_rendered", "x_M": "master.x_M",
            **{"wall_stiffness": "wall.K_w", "wall_position": "wall.x_w", "wall_axis": "wall.axis", **wall}}
    return transparency(columns, data, spec)


def test_a_wall_of_stiffness_K_is_felt_with_slope_K():
    out = wall_metrics(*wall_recording())
    assert out["wall_stiffness_felt_N_per_m"] == pytest.approx(300.0, rel=1e-12)
    assert out["wall_stiffness_rendered_N_per_m"] == 300.0 and out["wall_stiffness_ratio"] == pytest.approx(1.0)
    assert out["wall_contact_samples"] == int(np.sum(0.03 * np.sin(np.pi * T / 2) > 0.01))
    assert out["wall_penetration_max_m"] == pytest.approx(0.02, rel=1e-3)
    numbers = wall_metrics(*wall_recording(), wall_stiffness=300.0, wall_position=0.01, wall_axis=2)
    assert numbers == out, "the wall given as numbers or as recorded parameters"


def test_a_softened_or_pulling_wall_changes_the_felt_stiffness():
    assert wall_metrics(*wall_recording(gain=0.5))["wall_stiffness_ratio"] == pytest.approx(0.5, rel=1e-12)
    x_M, rendered = wall_recording()
    rendered[:, 1] = np.where(x_M[:, 1] > 0.01, -rendered[:, 1], rendered[:, 1])    # the wall pulls
    assert wall_metrics(x_M, rendered)["wall_stiffness_felt_N_per_m"] == pytest.approx(-300.0, rel=1e-12)


@pytest.mark.parametrize("spec, message", [
    ({"wall_stiffness": 1.0}, "needs x_M, wall_position, wall_axis"),
    ({"x_remote": "layer.f"}, "needs x_M as well"),
    ({"delay": 0.1}, "unknown role 'delay'"),
    ({"x_M": "layer.f", "wall_stiffness": 1.0, "wall_position": 10.0, "wall_axis": 1}, "no contact"),
    ({"x_M": "layer.f", "wall_stiffness": 1.0, "wall_position": 0.0, "wall_axis": 5}, "wall_axis must be in 1..4"),
    ({"cue_delay": -0.1}, "must be >= 0"),
])
def test_a_wrong_spec_is_refused_with_what_to_give(spec, message):
    c = cue_signal()
    with pytest.raises(ValueError, match=message):
        metrics(c, c, **spec)


def wall_variant(**overlay):
    return load_scenario({"extends": str(LAYERS / "wall.yaml"), **overlay}, origin=LAYERS / "wall_test.yaml")


@pytest.fixture(scope="module")
def wall_runs():
    """The wall through PSPM, and the same with PSPM passing the cue through (none.yaml's counterfactual)."""
    pspm = wall_variant()
    none = wall_variant(units={"layer": {"parameters": {"enabled": False}}})
    return {name: summarize(sc, (run := run_in_memory(sc)).columns, run.data) for name, sc in
            (("pspm", pspm), ("none", none))}


def test_the_wall_through_pspm_is_passive_and_felt_softer(wall_runs):
    """PSPM keeps the port passive by rendering less of the wall than the robot side computes; passing the cue
    through renders it exactly (error 0) but the delayed wall is active: the passivity bound fails."""
    pspm, none = wall_runs["pspm"], wall_runs["none"]
    assert pspm["passivity"]["holds"] and not none["passivity"]["holds"]
    tp, tn = pspm["transparency"], none["transparency"]
    assert tn["cue_error_rms_N"] == pytest.approx(0.0, abs=1e-12) and tn["cue_delivered_fraction"] == pytest.approx(1.0)
    assert tp["cue_delivered_fraction"] < 0.5 and tp["cue_error_ratio"] > 0.5
    assert tp["wall_stiffness_rendered_N_per_m"] == 200.0 == tn["wall_stiffness_rendered_N_per_m"]
    assert 0 < tp["wall_stiffness_felt_N_per_m"] < tn["wall_stiffness_felt_N_per_m"] < 200.0
    assert tp["wall_contact_samples"] > 1000, "the hand holds the device inside the wall"
    # the wall receives the device position over a delay-only uplink of 0.1 s: its copy is exact
    assert tp["position_drift_max_m"] == 0.0 == tn["position_drift_max_m"]


def test_the_transparency_spec_needs_the_cue_before_the_run():
    with pytest.raises(ScenarioError, match="transparency"):
        wall_variant(summary={"transparency": Replace({"cue_rendered": "layer.cue_rendered"})})


# --- the layer-neutral checks (item 1) --------------------------------------------------------------------

def base_doc(name):
    return {"extends": str(LAYERS / name)}


@pytest.mark.parametrize("base", ["haptic_loop.yaml", "position_loop.yaml", "wall.yaml"])
@pytest.mark.parametrize("variant", ["pspm.yaml", "none.yaml"])
def test_the_shipped_layers_scenarios_have_no_warning(base, variant):
    overlay = yaml.safe_load((LAYERS / variant).read_text(encoding="utf-8")) or {}
    scenario = load_scenario({**base_doc(base), **overlay}, origin=LAYERS / "check.yaml")
    assert passivity_layers(scenario) == [("layer", "master")]
    assert layer_warnings(scenario) == []


def test_a_mis_set_layer_is_warned_about_naming_both_units():
    scenario = load_scenario({**base_doc("position_loop.yaml"),
                              "units": {"layer": {"parameters": {"K_M": [50.0, 60.0, 50.0, 50.0], "x0": 0.01}}}},
                             origin=LAYERS / "check.yaml")
    warnings = layer_warnings(scenario)
    assert len(warnings) == 5, warnings                        # K_M[2] and x0[1..4]
    assert warnings[0] == ("unit 'layer': K_M[2] = 60 must equal unit 'master' K_M[2] = 50: "
                           "the layer's passivity guarantee does not hold")
    assert all("unit 'layer'" in w and "unit 'master'" in w and "x0[" in w for w in warnings[1:])


def test_a_layer_driving_the_device_by_its_force_only_is_checked():
    """A force layer leaves y_bar alone: wired by force -> f_layer alone, its B_M is still checked; the
    echo MasterDevice driven by master.x_M is no layer (MasterDevice implements no contract)."""
    doc = yaml.safe_load((LAYERS / "position_loop.yaml").read_text(encoding="utf-8"))
    doc["connections"] = [c for c in doc["connections"] if c != "layer.y_bar -> master.y_bar"]
    doc["units"]["layer"]["parameters"]["B_M"] = 2.5
    warnings = layer_warnings(load_scenario(doc, origin=LAYERS / "check.yaml"))
    assert len(warnings) == 4 and all("B_M[" in w and "must be at most unit 'master'" in w for w in warnings)


def test_the_passivity_panel_names_the_layer_energy():
    columns, data = recording(**{"master.work_human": T, "master.kinetic_energy": 0 * T,
                                 "master.spring_energy": 0 * T + 0.1, "layer.stored_energy": 0.5 * T})
    fig, ax = plt.subplots()
    try:
        _passivity_panel(ax, columns, data, ["master.work_human", "master.kinetic_energy", "master.spring_energy",
                                             "layer.stored_energy"])
        labels = [line.get_label() for line in ax.get_lines()]
    finally:
        plt.close(fig)
    assert "layer energy E_L (layer.stored_energy)" in labels
    assert not any("PSPM" in label for label in labels)
