"""Property 2: without PSPM the same loops generate energy (the bound is violated, the device
state grows); with PSPM on they do not."""
import pytest

from telecosim.orchestrator import campaign


@pytest.fixture(scope="module")
def counterexample(stability_work):
    res = campaign.Results()
    campaign.prop2_counterexample(res, stability_work)
    return {(r["loop"], r["pspm"]): r for r in res.rows["p2"]}


def test_delayed_position_loop_generates_energy_without_pspm(counterexample):
    """y = x_M(t − 0.3 s), the hand let go: the oscillation grows at the rate of the LTI loop's
    rightmost root and the device pushes joules into the hand."""
    off = counterexample[("delayed_position", "off")]
    assert off["min_margin_J"] < -1.0, off
    assert off["max_abs_x_last_2s_m"] > 5 * off["max_abs_x_first_2s_m"], off
    assert off["growth_rate_per_s"] > 0.3, off
    assert abs(off["growth_rate_per_s"] - off["lti_growth_rate_per_s"]) < 0.1 * off["lti_growth_rate_per_s"], off
    on = counterexample[("delayed_position", "on")]
    assert on["holds"], on
    assert on["max_abs_x_last_2s_m"] < 2 * on["max_abs_x_first_2s_m"], on


def test_shipped_haptic_loop_pspm_off_violates(counterexample):
    off, on = counterexample[("haptic_loop", "off")], counterexample[("haptic_loop", "on")]
    assert off["min_margin_J"] < -0.1, off
    assert on["holds"], on


def test_energy_books_close_even_without_pspm(counterexample):
    """The bookkeeping is independent of the modulation: the would-be reservoir shows the deficit."""
    for row in counterexample.values():
        assert row["max_closure_J"] < campaign.TOL_J * row["energy_scale_J"], row
    assert counterexample[("delayed_position", "off")]["min_reservoir_J"] < -1.0
