"""Property 1: PSPM passivity at the operator port, end to end through the orchestrator.

∫τ_h·ẋ_M dt ≥ −E₀ (E₀ = ½ẋ(0)ᵀMẋ(0) + ½‖x(0) − ȳ(0)‖²_K + E(0)) at every recorded instant, for
seeded random cases: delay 0–1 s, jitter, reordering, Bernoulli and burst loss up to ~90 %, cues
from steps to a sign flip at every packet, random device, hand and script (haptic-only), and the
robot cell's own cues over random networks on both links (robot). With it, in every case: the
energy books of MasterDevice and PSPM close to rounding, PSPM never harvests more than the true
damping loss, the work rebuilt from the recorded samples is the device's, and the
Hannaford–Ryu observer agrees with the exact check up to its own discretization error.
Quick subset by default (30 haptic + 2 robot); --full runs 200 haptic + 25 robot.
Each failure prints the case, its overrides and `python -m telecosim.orchestrator.campaign --case KIND:SEED`.
"""
import pytest

from telecosim.orchestrator import campaign
from telecosim.orchestrator.campaign import TOL_J

QUICK_HAPTIC = range(0, campaign.QUICK["haptic"])
FULL_HAPTIC = range(campaign.QUICK["haptic"], campaign.FULL["haptic"])
QUICK_ROBOT = range(0, campaign.QUICK["robot"])
FULL_ROBOT = range(campaign.QUICK["robot"], campaign.FULL["robot"])


def _message(case, row, what):
    numbers = ", ".join(f"{k} = {row[k]:.6g}" for k in ("min_margin_J", "bound_J", "min_gap_J", "max_closure_J",
                                                          "obs_error_J", "rebuilt_error_J") if k in row)
    return f"{what}\n{numbers}\n{case.describe()}"


def check_passivity(case, row):
    assert row["completed"], _message(case, row, f"run failed: {row['error']}")
    scale = row["energy_scale_J"]
    assert row["min_margin_J"] >= -TOL_J, _message(case, row, "the human's work went below the passivity bound")
    assert row["min_gap_J"] >= -TOL_J * scale, _message(case, row, "PSPM harvested more than the true damping loss")
    assert row["max_closure_J"] <= TOL_J * scale, _message(case, row, "the energy books of MasterDevice and PSPM disagree")
    if "rebuilt_ok" in row:
        assert row["rebuilt_ok"], _message(case, row, "Σ τ_h(k)·Δx(k) from the recorded samples is not the device's work")
        assert row["obs_consistent"], _message(case, row, "the passivity observer contradicts the exact check "
                                                          "beyond its discretization error")


def haptic(seed, work):
    case = campaign.haptic_case(seed)
    row, _ = campaign.passivity_row(case, campaign.run_case(case, work))
    check_passivity(case, row)


@pytest.mark.parametrize("seed", QUICK_HAPTIC)
def test_pspm_passive_haptic(stability_work, seed):
    haptic(seed, stability_work)


@pytest.mark.slow
@pytest.mark.parametrize("seed", FULL_HAPTIC)
def test_pspm_passive_haptic_full(stability_work, seed):
    haptic(seed, stability_work)


@pytest.mark.parametrize("seed", QUICK_ROBOT)
def test_pspm_passive_robot(robot_runs, seed):
    check_passivity(*robot_runs(campaign.robot_case(seed)))


@pytest.mark.slow
@pytest.mark.parametrize("seed", FULL_ROBOT)
def test_pspm_passive_robot_full(robot_runs, seed):
    check_passivity(*robot_runs(campaign.robot_case(seed)))


def test_the_check_catches_a_broken_pspm(stability_work):
    """The same check on the same cases fails when PSPM is off or harvests 3× the device damping
    (the property is not vacuous: these cases do drive the loop to generate energy)."""
    caught = {"off": [], "over": []}
    for seed in range(12):
        case = campaign.haptic_case(seed)
        for key, tweak in (("off", {"enabled": False}), ("over", {"B_M": [3 * case.info["B_M"]] * 4})):
            run = campaign.run_case(case, stability_work, {"units": {"pspm": {"parameters": tweak}}}, f"_{key}")
            row, _ = campaign.passivity_row(case, run, pspm_enabled=False)
            if row["min_margin_J"] < -TOL_J:
                caught[key].append(seed)
    assert len(caught["off"]) >= 4, caught
    assert len(caught["over"]) >= 4, caught


def test_residuals_shrink_with_the_step(stability_work):
    """haptic_loop.yaml at 2, 1, 0.5 ms: the harvest gap (PSPM's conservatism) shrinks ~h², the
    observer's rectangle-rule error ~h; the energy closure stays at rounding level."""
    res = campaign.Results()
    campaign.step_scaling(res, stability_work)
    rows = sorted(res.rows["steps"], key=lambda r: -r["step_s"])
    for r in rows:
        assert r["min_margin_J"] >= -TOL_J, r
        assert r["max_closure_J"] < 1e-12, r
    for coarse, fine in zip(rows, rows[1:]):
        assert coarse["final_gap_J"] / fine["final_gap_J"] > 3.0, (coarse, fine)          # ~4 (second order)
        assert coarse["observer_error_J"] / fine["observer_error_J"] > 1.7, (coarse, fine)  # ~2 (first order)
        assert coarse["trapezoid_error_J"] / fine["trapezoid_error_J"] > 3.0, (coarse, fine)
        assert coarse["gap_relative"] > fine["gap_relative"]
    assert rows[-1]["gap_relative"] < 1e-4, rows[-1]
