"""Property 5: LTI passivity with python-control (cvxopt), against the time domain.

The device admittance s / (M s² + B s + K) is passive. With the spring anchored to a delayed copy
of the device position (y = x(t − T), no PSPM) the port impedance is
Z(jω) = jωM + B + K (1 − e^{−jωT}) / (jω), Re Z = B + K sin(ωT)/ω, so the loop is passive exactly
while T ≤ T* = B / (0.2172 K) (the minimum of sin u / u is −0.2172 at u = 4.493).
ispassive on a Padé approximation finds the same T*; the orchestrator, driving the device with a
force at ω = 4.493/T, measures a mean port power that changes sign there and equals ½F² Re Y(jω).
"""
import math

import control as ct
import numpy as np
import pytest

from telecosim.orchestrator import campaign

SETS = campaign.PARAM_SETS    # haptic_loop: M 0.3, B 2, K 50; experiment1: M 0.3, B 5, K 200


@pytest.mark.parametrize("name", SETS)
def test_device_admittance_is_passive(name):
    M, B, K = SETS[name]
    assert ct.ispassive(ct.tf([1.0, 0.0], [M, B, K]))
    assert not ct.ispassive(ct.tf([1.0, 0.0], [M, -0.5, K])), "negative damping must fail the check"


@pytest.mark.parametrize("name", SETS)
def test_pade_threshold_matches_the_analytic_delay(name):
    M, B, K = SETS[name]
    analytic = B / (campaign.SINC_MIN * K)
    assert math.isclose(analytic, {"haptic_loop": 0.18414, "experiment1": 0.11508}[name], rel_tol=1e-4)
    pade = campaign.lti_threshold(M, B, K, order=6)
    assert abs(pade - analytic) < 1e-4, (pade, analytic)
    assert campaign.lti_ispassive(M, B, K, 0.95 * analytic) and not campaign.lti_ispassive(M, B, K, 1.05 * analytic)
    # the frequency sweep with the exact delay agrees
    w = np.logspace(-1, 3.5, 20000)
    assert np.min(campaign.re_admittance(M, B, K, 0.99 * analytic, w)) > -1e-12
    assert np.min(campaign.re_admittance(M, B, K, 1.01 * analytic, w)) < 0


@pytest.mark.parametrize("name", SETS)
def test_time_domain_power_changes_sign_at_the_threshold(stability_work, name):
    res = campaign.Results()
    campaign.prop5_lti(res, stability_work, full=False, sets={name: SETS[name]})
    below, above = sorted(res.rows["p5_time"], key=lambda r: r["delay_s"])
    analytic = res.rows["p5"][0]["analytic_threshold_s"]
    assert below["delay_s"] < analytic < above["delay_s"]
    assert below["mean_power_W"] > 0 > above["mean_power_W"], (below, above)
    for r in (below, above):
        assert abs(r["mean_power_W"] - r["lti_mean_power_W"]) < 0.05 * abs(r["lti_mean_power_W"]), r
