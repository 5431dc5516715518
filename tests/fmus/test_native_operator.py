"""Operator: hand impedance, scripted segments (move / let go / grab), timing, validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from native_harness import expect_error

H = 1e-3


def _script(*segments):
    """segments: (t0, kind, axis, target, duration) -> Operator parameters."""
    n = len(segments)
    p = {"seg_count": n, "seg_t0": np.zeros(64), "seg_kind": np.zeros(64, dtype=int),
         "seg_axis": np.zeros(64, dtype=int), "seg_target": np.zeros(64), "seg_duration": np.zeros(64)}
    for j, (t0, kind, axis, target, duration) in enumerate(segments):
        p["seg_t0"][j], p["seg_kind"][j], p["seg_axis"][j] = t0, kind, axis
        p["seg_target"][j], p["seg_duration"][j] = target, duration
    if n:
        p["seg_t0"][n:] = p["seg_t0"][n - 1]
    return p


def _coupled(make_unit, master_params, operator_params, y_bar, steps, record=("x_M",)):
    """Master then Operator each tick (the Operator sees x(t + h)); returns t and records."""
    master = make_unit("MasterDevice", "master")
    operator = make_unit("Operator", "operator")
    master.initialize(**master_params, y_bar=y_bar)
    operator.initialize(**operator_params, x_M=master["x_M"], v_M=master["v_M"])
    m_in, m_out = master.real_writer("tau_h"), master.real_reader("x_M", "v_M")
    o_in = operator.real_writer("x_M", "v_M")
    o_out = operator.real_reader("tau_h", "x_d", "stiffness_scale")
    tau = o_out()[:4]
    ts, xs, ops = [], [], []
    for k in range(steps):
        m_in(tau)
        master.step(k * H, H)
        state = m_out()
        o_in(state)
        operator.step(k * H, H)
        out = o_out()
        tau = out[:4]
        ts.append((k + 1) * H)
        xs.append(state[:4])
        ops.append(out)
    return np.array(ts), np.array(xs), np.array(ops)


def test_outputs_at_end_of_step(make_unit):
    unit = make_unit("Operator")
    unit.initialize(K_h=[200.0] * 4, B_h=[5.0] * 4, **_script((0.5, 0, 1, 0.1, 0.0)))
    unit.set(x_M=[0.01, 0.0, 0.0, 0.0], v_M=[0.2, 0.0, 0.0, 0.0])
    assert unit["tau_h"][0] == pytest.approx(200 * -0.01 - 5 * 0.2)   # refreshed from the inputs
    for k in range(499):
        unit.step(k * H, H)
        assert unit["x_d"][0] == 0.0
    unit.step(499 * H, H)                  # this step ends at t0 = 0.5: the step target applies
    assert unit["x_d"][0] == 0.1
    assert unit["tau_h"][0] == pytest.approx(200 * (0.1 - 0.01) - 5 * 0.2, rel=1e-14)
    assert unit["power"] == pytest.approx(unit["tau_h"][0] * 0.2, rel=1e-14)


def test_move_starts_from_value_at_t0_independent_of_step(make_unit):
    segs = _script((0.0, 0, 0, 1.0, 1.0), (0.5005, 0, 2, 0.0, 0.5))
    results = []
    for h in (1e-3, 3.7e-3):
        unit = make_unit("Operator", f"op_{h}")
        unit.initialize(**segs)
        t, xd = 0.0, []
        while t < 1.2:
            unit.step(t, h)
            t += h
            xd.append((t, unit["x_d"]))
        results.append(xd)
    for t, x in results[0] + results[1]:
        expect1 = min(t, 1.0)                                   # axis 1: the first ramp
        expect2 = expect1 if t < 0.5005 else 0.5005 * (1 - min((t - 0.5005) / 0.5, 1.0))
        assert x[0] == pytest.approx(expect1, abs=1e-12)
        assert x[1] == pytest.approx(expect2, abs=1e-9 * (1 + t))


def test_segments_apply_at_initialization(make_unit):
    unit = make_unit("Operator")
    unit.initialize(start_time=1.0, x_d0=[0.01] * 4, **_script((0.5, 0, 3, 0.2, 0.0)))
    np.testing.assert_array_equal(unit["x_d"], [0.01, 0.01, 0.2, 0.01])


def test_tracks_ramp(make_unit):
    """Closed loop with the MasterDevice (y_bar = 0). Linear closed loop
    M x'' + (B_M + B_h) x' + (K_M + K_h) x = K_h x_d: along the ramp x_d = r (t - t0) the
    response tends to a (t - t0) + c, a = K_h r / K, c = -B a / K (K = K_M + K_h, B = B_M + B_h).
    The error starts at (e, e') = (-c, -a) (device at rest at 0) and decays like an underdamped
    oscillator: |e| <= exp(-sigma t) sqrt(e0^2 + ((e0' + sigma e0) / w_d)^2), sigma = B / (2 M),
    w_d = sqrt(K / M - sigma^2); the same with (c, a) after the ramp ends. The hand acts on
    the device through a one-step delay (sampled x(t + h), held over the next step), which
    costs up to K_h h of damping (cf. Colgate's b > K T / 2): sigma = (B - K_h h) / (2 M) in the
    envelope, plus a tracking offset of 2 a h."""
    m, b_m, k_m, k_h, b_h = 0.5, 2.0, 50.0, 400.0, 5.0
    t0, dur, target = 0.5, 2.0, 0.1
    r = target / dur
    ktot, btot = k_m + k_h, b_m + b_h
    a, c = k_h * r / ktot, -btot * (k_h * r / ktot) / ktot
    sigma = (btot - k_h * H) / (2 * m)
    w_d = math.sqrt(ktot / m - sigma ** 2)
    amp = math.hypot(c, (a + sigma * c) / w_d)
    t, xs, ops = _coupled(make_unit, {"M": [m] * 4, "B_M": [b_m] * 4, "K_M": [k_m] * 4},
                          {"K_h": [k_h] * 4, "B_h": [b_h] * 4, **_script((t0, 0, 0, target, dur))},
                          [0.0] * 4, 5000)
    x = xs[:, 0]
    np.testing.assert_allclose(ops[:, 4], np.clip((t - t0) / dur, 0, 1) * target, atol=1e-12)
    on_ramp = (t >= t0 + 0.05) & (t <= t0 + dur)
    tol = amp * np.exp(-sigma * (t - t0)) + 2 * a * H
    err = np.abs(x - (a * (t - t0) + c))
    assert np.all(err[on_ramp] <= tol[on_ramp]), err[on_ramp].max()
    after = t >= t0 + dur + 0.05
    x_final = k_h * target / ktot
    tol_after = (amp + 2 * a * H) * np.exp(-sigma * (t - t0 - dur)) + amp * math.exp(-sigma * dur) + 1e-12
    err_after = np.abs(x - x_final)
    bad = np.nonzero(after & (err_after > tol_after))[0]
    assert bad.size == 0, (t[bad[:3]], err_after[bad[:3]], tol_after[bad[:3]])
    print(f"\nramp tracking: max |x - x_ramp| {err[on_ramp & (t > t0 + 1)].max():.2e} m "
          f"(lag c = {c:.2e} m), final error {err_after[-1]:.2e} m")
    # all axes alike
    np.testing.assert_allclose(xs[:, 3], x, rtol=0, atol=1e-15)


def test_let_go_then_grab(make_unit):
    """Holding x_d = 0 against the feedback spring towards y_bar; let go: the device follows
    the spring (Experiment 2); grab: the hand holds the device where it was grabbed."""
    k_m, k_h, b_h, y_bar, s = 100.0, 500.0, 5.0, 0.05, 0.01
    held = k_m * y_bar / (k_m + k_h)
    free = k_m * y_bar / (k_m + s * k_h)
    t, xs, ops = _coupled(
        make_unit, {"M": [0.5] * 4, "B_M": [2.0] * 4, "K_M": [k_m] * 4, "x0": [held] * 4},
        {"K_h": [k_h] * 4, "B_h": [b_h] * 4, "letgo_scale": s,
         **_script((1.0, 1, 0, 0.0, 0.0), (5.0, 2, 1, 0.0, 0.0))},
        [y_bar] * 4, 8000)
    i1, i3 = np.searchsorted(t, 1.0 - 1e-9), np.searchsorted(t, 5.0 - 1e-9)
    assert xs[i1 - 1, 0] == pytest.approx(held, rel=1e-4)
    assert np.all(ops[:i1, 8:12] == 1.0) and np.all(ops[i1:, 9:12] == s)   # stiffness_scale
    assert xs[i3 - 1, 0] == pytest.approx(free, rel=1e-3)
    assert xs[-1, 1] == pytest.approx(free, rel=1e-3)                       # axis 2 stays let go
    # grab (axis 1 only) at the first step ending at or after 5 s
    grabbed = xs[i3, 0]
    assert ops[i3, 4] == grabbed and ops[i3, 8] == 1.0
    assert np.all(ops[i3:, 4] == grabbed)
    # static pull of the spring, and at most as much again of overshoot
    drift = abs(k_m * (y_bar - grabbed)) / (k_m + k_h)
    assert np.all(np.abs(xs[i3:, 0] - grabbed) <= 2 * drift + 1e-6)
    # the hand's force while let go is the scaled impedance
    j = i1 + 500
    expect = s * (k_h * (ops[j, 5] - xs[j, 1]))
    assert abs(ops[j, 1] - expect) <= s * b_h * 1.0   # damping term bounded by |v| <= 1 m/s


@pytest.mark.parametrize("segments, message", [
    (((0.5, 0, 0, 0.1, 0.0), (0.2, 0, 0, 0.0, 0.0)), "segment 2: seg_t0[2] = 0.2 is before seg_t0[1] = 0.5"),
    (((0.5, 3, 0, 0.1, 0.0),), "segment 1: seg_kind[1] = 3 must be 0 (move), 1 (let go) or 2 (grab)"),
    (((0.1, 0, 0, 0.1, 0.0), (0.5, 0, 5, 0.1, 0.0)), "segment 2: seg_axis[2] = 5 must be 0 (all axes) or 1..4"),
    (((0.1, 0, -1, 0.1, 0.0),), "segment 1: seg_axis[1] = -1"),
    (((0.1, 0, 0, 0.1, -1.0),), "segment 1: seg_duration[1] = -1 must be >= 0"),
])
def test_invalid_segments_rejected(make_unit, segments, message):
    unit = make_unit("Operator", "op")
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(**_script(*segments))
    expect_error(unit.fmu.exitInitializationMode)
    assert any(message in e and "op: fmi2ExitInitializationMode" in e for e in unit.errors()), unit.errors()
    unit.reset()
    unit.initialize()


@pytest.mark.parametrize("count", [-1, 65])
def test_invalid_segment_count(make_unit, count):
    unit = make_unit("Operator")
    unit.fmu.setupExperiment(startTime=0.0)
    unit.fmu.enterInitializationMode()
    unit.set(seg_count=count)
    expect_error(unit.fmu.getReal, [unit.vr["tau_h[1]"]])    # outputs are computed on demand
    expect_error(unit.fmu.exitInitializationMode)
    assert any(f"seg_count = {count} must be in [0, 64]" in e for e in unit.errors())
