"""Property 6: robot-side stability under the network, on short experiment-1 variants.

Primary task regulated (true angle(s, s_d) max < 12°, p95 < 5°), the camera keeps both bodies in
view (vision.valid_G and valid_O never false), joint limits never crossed, the controllers never
blind, nothing non-finite, and passivity at the operator port — over random networks (the robot
cases of property 1) and the delay {0, 0.05, 0.1, 0.2, 0.4} s × loss {0, 10, 30 %} grid on both
links (--full adds one-way delays of 0.6, 0.8 and 1 s to find where it stops holding). The
property is claimed for round trips up to 1 s; beyond, failures are expected failures (xfail) with
their numbers. Quick: the grid corner (0.4 s, 30 %) and the 2 quick robot cases; --full: the grid
and 25 random cases. docs/stability.md gives the map.
"""
import pytest

from telecosim.orchestrator import campaign

GRID = [(d, l) for l in campaign.GRID_LOSSES for d in campaign.GRID_DELAYS + campaign.GRID_DELAYS_BEYOND]


def check_robot(case, row):
    """Everywhere: the run completes, nothing is non-finite, no joint crosses its limit, the
    operator port is passive. Within the claim (round trip ≤ campaign.ROBOT_CLAIM_RT_S): the whole
    property. Beyond it a failure is reported as an expected failure (xfail), not hidden."""
    info = f"\n{row}\n{case.describe()}"
    assert row["completed"] and row["finite"], f"run failed: {row['error']}{info}"
    assert row["limits_respected"], f"joint limit crossed by {row['joint_limit_excess_rad']:.3g} rad{info}"
    assert row["min_margin_J"] >= -campaign.TOL_J, f"passivity margin {row['min_margin_J']:.3g} J{info}"
    if not campaign.in_claim(case) and not row["robot_ok"]:
        pytest.xfail(f"round trip {case.info['round_trip_s']:.2f} s > {campaign.ROBOT_CLAIM_RT_S} s: "
                     f"task max {row['task_angle_max_deg']:.1f}°, in view {row['both_in_view']}, "
                     f"time at a joint limit {row['time_at_limit_fraction']:.0%} (docs/stability.md, property 6)")
    assert row["task_regulated"], f"primary task: max {row['task_angle_max_deg']:.2f}°, p95 {row['task_angle_p95_deg']:.2f}°{info}"
    assert row["both_in_view"], f"a body left the camera image (seen {row['seen_fraction']:.3f}){info}"
    assert row["never_blind"], f"a controller held still for lack of vision{info}"


@pytest.mark.parametrize("delay,loss", campaign.QUICK_GRID)
def test_robot_stable_on_the_grid_corner(robot_runs, delay, loss):
    check_robot(*robot_runs(campaign.grid_case(delay, loss)))


@pytest.mark.slow
@pytest.mark.parametrize("delay,loss", [g for g in GRID if g not in campaign.QUICK_GRID])
def test_robot_stable_on_the_grid(robot_runs, delay, loss):
    check_robot(*robot_runs(campaign.grid_case(delay, loss)))


@pytest.mark.parametrize("seed", range(0, campaign.QUICK["robot"]))
def test_robot_stable_random_network(robot_runs, seed):
    check_robot(*robot_runs(campaign.robot_case(seed)))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(campaign.QUICK["robot"], campaign.FULL["robot"]))
def test_robot_stable_random_network_full(robot_runs, seed):
    check_robot(*robot_runs(campaign.robot_case(seed)))
