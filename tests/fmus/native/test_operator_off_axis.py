"""Operator off_axis_scale: while a push pushes or holds, the hand's impedance on the axes the push does not
command is scaled (a hand that keeps commanding its push and yields to the cues elsewhere); 1, the default,
is the hand as before, bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

from native_harness import expect_error

H = 1e-3
K_H, B_H = 300.0, 5.0
X_M, V_M = [0.004, 0.01, 0.002, -0.006], [0.02, -0.03, 0.01, 0.05]     # a device displaced on every axis


def _pushing_unit(make_unit, name, **extra):
    """A push of axis 3 to 3 cm at 0.5 s (ramp 0.5 s), a timed move of axis 1 to 1 cm at script time 0.2 s
    before it; the device held at X_M, V_M."""
    unit = make_unit("Operator", name)
    segments = {"seg_count": 2, "seg_t0": np.full(64, 0.5), "seg_kind": np.zeros(64, dtype=int),
                "seg_axis": np.zeros(64, dtype=int), "seg_target": np.zeros(64), "seg_duration": np.zeros(64)}
    segments["seg_t0"][0], segments["seg_axis"][:2], segments["seg_target"][:2] = 0.2, [1, 3], [0.01, 0.03]
    segments["seg_duration"][1] = 0.5
    unit.initialize(K_h=[K_H] * 4, B_h=[B_H] * 4, push_axes=[0, 0, 1, 0], K_cue=[200.0] * 4,
                    cue_threshold=5.0, cue_off=0.5, push_hold=0.5, push_back=1.0, push_rest=0.5,
                    push_timeout=20.0, **segments, **extra)
    return unit


def _run(unit, y_bar_of_t, until):
    rows, k = [], 0
    while k * H < until - 1e-12:
        unit.set(y_bar=y_bar_of_t((k + 1) * H), x_M=X_M, v_M=V_M)
        unit.step(k * H, H)
        k += 1
        rows.append(((k) * H, unit["push_stage"], *unit["x_d"], *unit["tau_h"]))
    return np.array(rows)


CUE_AT_2S = lambda t: [0.0, 0.0, -0.03 if 2.0 <= t < 2.6 else 0.0, 0.0]    # -6 N against the push: hold at 2 s


def _hand(x_d, scale):
    return scale * (K_H * (x_d - np.array(X_M)) - B_H * np.array(V_M))


def test_off_axis_impedance_is_scaled_while_pushing_and_holding_only(make_unit):
    """tau_h = s (K_h (x_d - x_M) - B_h v_M) with s = off_axis_scale on axes 1, 2, 4 from the push's start
    to its back-off, 1 on axis 3 throughout, and 1 everywhere before the push and from the back-off on."""
    scale = 0.1
    rows = _run(_pushing_unit(make_unit, "op", off_axis_scale=scale), CUE_AT_2S, 4.0)
    t, stage, x_d, tau = rows[:, 0], rows[:, 1], rows[:, 2:6], rows[:, 6:10]
    pushing = (stage == 1) | (stage == 2)
    assert pushing.any() and (stage == 4).any(), "the push holds on the cue and backs off in the window"
    expected = np.where(pushing[:, None] & (np.arange(4) != 2), _hand(x_d, scale), _hand(x_d, 1.0))
    assert tau == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert x_d[pushing, 0] == pytest.approx(0.01), "the off axis keeps its intended position: only the hand yields"
    assert t[pushing][0] == pytest.approx(0.5) and stage[t < 0.5 - 1e-9].max() == 0


def test_off_axis_scale_one_is_the_hand_as_before_bit_for_bit(make_unit):
    """The default (1) and no parameter give the same outputs, bit for bit, through a push; a smaller scale
    changes only the off axes' forces while the push runs."""
    default = _run(_pushing_unit(make_unit, "a"), CUE_AT_2S, 4.0)
    one = _run(_pushing_unit(make_unit, "b", off_axis_scale=1.0), CUE_AT_2S, 4.0)
    soft = _run(_pushing_unit(make_unit, "c", off_axis_scale=0.0), CUE_AT_2S, 4.0)
    assert np.array_equal(default, one)
    assert np.array_equal(soft[:, :6], default[:, :6]), "stages and x_d do not depend on it (the device is held)"
    pushing = np.isin(default[:, 1], (1, 2))
    assert np.all(soft[pushing][:, [6, 7, 9]] == 0.0) and np.array_equal(soft[pushing][:, 8], default[pushing][:, 8])
    assert np.array_equal(soft[~pushing][:, 6:], default[~pushing][:, 6:])


@pytest.mark.parametrize("value", [-0.1, 1.5])
def test_off_axis_scale_outside_0_1_is_rejected(make_unit, value):
    unit = make_unit("Operator", "op")
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(off_axis_scale=value)
    expect_error(unit.fmu.exitInitializationMode)
    assert any(f"off_axis_scale = {value:g} must be in [0, 1]" in e for e in unit.errors()), unit.errors()
