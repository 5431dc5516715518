"""The cue cost of terms (models/cost_terms.py, manipulability.py, collision.py): each term's gradient against
central finite differences where it is active, and the property eq. (10) is for: commanding lambda along
the cue, through the real null-space map (q_dot = J_G^-1 N lambda), lowers H; against the cue it raises H."""

import numpy as np
import pytest

from telecosim.models import collision, manipulability
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.cost_terms import (TERMS, CellKinematics, CompositeCost, JointLimitTerm, build_cost,
                                         object_direction_and_distance)
from telecosim.models.shared_control import (damped_inverse, force_cues, joint_limit_cost_and_gradient,
                                             null_space_basis)
from telecosim.models.viper850 import JOINT_LIMITS_DEG

Q_MIN, Q_MAX = np.deg2rad(JOINT_LIMITS_DEG)
START = initial_state(CellConfig())


@pytest.fixture(scope="module")
def kin():
    return CellKinematics()


# configurations where each term is active (found along the pushes of experiment 1, docs/experiments.md)
Q_NEAR_ELBOW = np.deg2rad([0.0, -55.0, 115.0, 5.0, 95.0, 3.0])       # lambda_3- toward the stretched arm
Q_NEAR_WRIST = np.deg2rad([2.0, -128.0, 238.0, 3.0, 6.0, 1.0])       # lambda_3+ toward q5 = 0
Q_NEAR_TABLE = np.deg2rad([0.0, -75.0, 200.0, 0.0, 20.0, 0.0])       # the fingers a few cm above the table


def terms():
    return {
        "joint_limits": JointLimitTerm(Q_MIN, Q_MAX, np.deg2rad(30.0), 10.0),
        "manipulability": manipulability.ManipulabilityTerm(0.1, 1000.0),
        "collision": collision.CollisionTerm(0.05, 1000.0),
    }


ACTIVE_AT = {"joint_limits": [np.deg2rad([0.0, -100.0, 240.0, 0.0, 100.0, 0.0])],
             "manipulability": [Q_NEAR_ELBOW, Q_NEAR_WRIST],
             "collision": [Q_NEAR_TABLE]}


def finite_difference(term, kin, q, q_C, step=1e-6):
    return np.array([(term.value_and_gradient(kin.configuration(q + step * e, q_C))[0]
                      - term.value_and_gradient(kin.configuration(q - step * e, q_C))[0]) / (2 * step)
                     for e in np.eye(6)])


@pytest.mark.parametrize("name", list(ACTIVE_AT))
def test_gradient_matches_finite_differences(kin, name):
    term = terms()[name]
    for q in ACTIVE_AT[name]:
        value, grad = term.value_and_gradient(kin.configuration(q, START.q_C))
        assert value > 0.0, f"{name} inactive at {np.rad2deg(q).round(1)}"
        fd = finite_difference(term, kin, q, START.q_C)
        assert np.abs(grad - fd).max() <= 1e-5 * max(1.0, np.abs(fd).max()), (grad, fd)


def cue_and_rate(kin, term, q):
    """The cues of eq. (10) at q and dH/dq . J_G^-1 N (the rate of H per unit lambda)."""
    cfg = kin.configuration(q, START.q_C)
    _, grad = term.value_and_gradient(cfg)
    s, d = object_direction_and_distance(cfg)
    J, N = cfg.gripper_jacobian(), null_space_basis(s, d)
    return force_cues(grad, J, N), damped_inverse(J) @ N


@pytest.mark.parametrize("name", list(ACTIVE_AT))
def test_commanding_along_the_cue_lowers_H(kin, name):
    term = terms()[name]
    for q in ACTIVE_AT[name]:
        f, joint_motions = cue_and_rate(kin, term, q)
        assert np.abs(f).max() > 0.0
        H0 = term.value_and_gradient(kin.configuration(q, START.q_C))[0]
        dt = 1e-3 / np.abs(f).max()
        for sign in (1.0, -1.0):
            q1 = q + dt * joint_motions @ (sign * f)      # lambda = +-f for one short step
            H1 = term.value_and_gradient(kin.configuration(q1, START.q_C))[0]
            assert (H1 < H0) if sign > 0 else (H1 > H0), (name, sign, H0, H1)


def test_terms_are_inactive_at_the_start_configuration(kin):
    cfg = kin.configuration(START.q_G, START.q_C)
    for name, term in terms().items():
        value, grad = term.value_and_gradient(cfg)
        assert value == 0.0 and not grad.any(), name


def test_joint_limit_term_is_the_papers_cost_bit_for_bit(kin):
    rng = np.random.default_rng(3)
    cost = build_cost({"joint_limits": 1.0}, {"q_min": Q_MIN, "q_max": Q_MAX, "q_th": 0.5236, "k_H": 10.0})
    for _ in range(50):
        q = rng.uniform(Q_MIN, Q_MAX)
        e = cost.evaluate(kin.configuration(q, START.q_C))
        H, g = joint_limit_cost_and_gradient(q, Q_MIN, Q_MAX, 0.5236, 10.0)
        assert e.value == H and np.array_equal(e.gradient, g) and e.term_values[0] == H
        assert not e.term_values[1:].any()


def test_composite_is_the_weighted_sum(kin):
    t = terms()
    cost = CompositeCost(t.values(), (0.5, 2.0, 3.0))
    for q in (Q_NEAR_ELBOW, Q_NEAR_TABLE):
        cfg = kin.configuration(q, START.q_C)
        e = cost.evaluate(cfg)
        parts = [term.value_and_gradient(cfg) for term in t.values()]
        assert e.term_values == pytest.approx([w * h for w, (h, _) in zip((0.5, 2.0, 3.0), parts)])
        assert e.value == pytest.approx(sum(e.term_values))
        assert e.gradient == pytest.approx(sum(w * g for w, (_, g) in zip((0.5, 2.0, 3.0), parts)))


def test_a_term_of_weight_zero_is_not_evaluated(kin):
    class Exploding:
        name, parameters = "exploding", ()

        def value_and_gradient(self, cfg):
            raise AssertionError("evaluated")

    e = CompositeCost([Exploding()], [0.0]).evaluate(kin.configuration(Q_NEAR_TABLE, START.q_C))
    assert e.value == 0.0 and not e.gradient.any()


def test_build_cost_rejects_unknown_terms_and_missing_parameters():
    with pytest.raises(KeyError, match="unknown cue term"):
        build_cost({"joint_limit": 1.0}, {})
    with pytest.raises(KeyError, match="d_safe"):
        build_cost({"collision": 1.0}, {"k_collision": 1.0})
    assert list(TERMS)[:3] == ["joint_limits", "manipulability", "collision"]


def test_smallest_singular_value_gradient_matches_finite_differences(kin):
    for q in (Q_NEAR_ELBOW, Q_NEAR_WRIST, START.q_G):
        sigma, grad = manipulability.smallest_singular_value_gradient(kin.configuration(q, START.q_C))
        fd = np.array([(manipulability.smallest_singular_value(kin.configuration(q + 1e-6 * e, START.q_C).gripper_jacobian())[0]
                        - manipulability.smallest_singular_value(kin.configuration(q - 1e-6 * e, START.q_C).gripper_jacobian())[0]) / 2e-6
                       for e in np.eye(6)])
        assert np.abs(grad - fd).max() < 1e-6


def test_singular_value_collapses_at_the_singularities(kin):
    def sigma(q):
        return manipulability.smallest_singular_value(kin.configuration(q, START.q_C).gripper_jacobian())[0]
    assert sigma(START.q_G) > 0.15
    assert sigma(np.deg2rad([0.0, -40.0, 102.5, 0.0, 60.0, 0.0])) < 0.002     # stretched elbow (q3 = 90 + atan(a3 / d4))
    assert sigma(np.deg2rad([0.0, -120.0, 220.0, 0.0, 0.0, 0.0])) < 1e-9      # wrist, q5 = 0


def test_collision_distances_against_hand_computed_geometry(kin):
    geometry = collision.CellGeometry(kin)
    cfg = kin.configuration(Q_NEAR_TABLE, START.q_C)     # the fingers above the table's inside (x > 0.6 m)
    tcp = cfg.T_world_gripper()
    # the fingers: the cylinder about Z_G holding the 2 x 8 x 6 cm box, from 6 cm behind the TCP to the TCP;
    # its lowest point is on an end rim, r sqrt(1 - a_z^2) below the rim's centre; the table top is z = 0.25
    r, axis = 0.5 * np.hypot(0.02, 0.08), tcp[:3, 2]
    rims = [(tcp @ np.array([0.0, 0.0, z, 1.0]))[2] - r * np.sqrt(1.0 - axis[2] ** 2) for z in (-0.06, 0.0)]
    assert collision.minimum_distance(cfg, geometry, "table") == pytest.approx(min(rims) - 0.25, abs=1e-9)
    # overlap is a negative distance
    assert collision.minimum_distance(kin.configuration(np.deg2rad([0.0, -40.0, 200.0, 0.0, 40.0, 0.0]), START.q_C),
                                      geometry, "table") < 0.0


def test_a_roll_of_the_tool_does_not_change_the_distance_to_the_table(kin):
    """Joint 6 turns the tool about Z_G; every body it moves is round about that axis, so the collision cue
    has no roll component to chatter on (boxes would swap their lowest corners)."""
    geometry = collision.CellGeometry(kin)
    q = Q_NEAR_TABLE.copy()
    d0 = collision.minimum_distance(kin.configuration(q, START.q_C), geometry, "table")
    for roll in (0.3, 1.0, 2.0):
        q[5] = Q_NEAR_TABLE[5] + roll
        assert collision.minimum_distance(kin.configuration(q, START.q_C), geometry, "table") == pytest.approx(d0, abs=1e-9)


def test_broad_phase_prunes_only_pairs_beyond_d_safe(kin):
    geometry = collision.CellGeometry(kin)
    for q in (START.q_G, Q_NEAR_TABLE, Q_NEAR_ELBOW):
        cfg = kin.configuration(q, START.q_C)
        every = {(p.gripper_body, p.other_body): p.distance for p in collision.pair_distances(cfg, geometry)}
        near = {(p.gripper_body, p.other_body) for p in collision.pair_distances(cfg, geometry, within=0.05)}
        assert {k for k, d in every.items() if d < 0.05} <= near
        assert len(near) < len(every)


def test_fingers_do_not_count_against_the_object(kin):
    geometry = collision.CellGeometry(kin)
    pairs = {(p.gripper_body, p.other_body) for p in collision.pair_distances(kin.configuration(START.q_G, START.q_C), geometry)}
    assert ("fingers", "table") in pairs and ("housing", "object") in pairs and ("fingers", "object") not in pairs


@pytest.mark.parametrize("cls, bad", [(JointLimitTerm, dict(q_min=Q_MIN, q_max=Q_MAX, q_th=-1.0, k_H=1.0)),
                                      (manipulability.ManipulabilityTerm, dict(sigma_th=0.0, k_sigma=1.0)),
                                      (collision.CollisionTerm, dict(d_safe=-0.1, k_collision=1.0))])
def test_bad_parameters_name_themselves(cls, bad):
    name = next(k for k, v in bad.items() if np.ndim(v) == 0 and v <= 0.0)
    with pytest.raises(ValueError, match=name):
        cls(**bad)
