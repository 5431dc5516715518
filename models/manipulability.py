"""Manipulability cue term (issue 18): a barrier on the smallest singular value of J_G.

Measure: sigma_min of J_G, the LOCAL 6x6 Jacobian of ``gripper_tcp`` (rows [v; omega]), the very matrix the
gripper controller inverts (``telecosim.models.shared_control.damped_inverse`` starts damping below sigma_min = 0.02).
sigma_min -> 0 at the arm's singular configurations: the stretched elbow (the lambda_3- and lambda_4 pushes of
experiment 1 reach it) and the wrist (q5 = 0, the end of the lambda_3+ push). Yoshikawa's sqrt(det(J J^T)) is
the product of all six singular values and mixes the metre and radian rows multiplicatively; sigma_min says
how close the controller is to losing a direction, which is what the cue should warn of.

Cost, like the joint-limit cost zero far from the boundary and quadratic in the deficit::

    H = k_sigma max(sigma_th - sigma_min, 0)^2,    dH/dq_k = -2 k_sigma (sigma_th - sigma_min) d sigma_min / dq_k

with the derivative of a simple singular value ``d sigma_min / dq_k = u^T (dJ/dq_k) v`` (u, v its left and
right singular vectors). dJ/dq_k is the frame's LOCAL Jacobian derivative: Pinocchio's kinematic Hessian of
joint 6 (LOCAL) mapped by the constant frame offset, ``dJ_f/dq_k = Ad(f^-1 j) dJ_j/dq_k``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from telecosim.models.shared_control import svd

FRAME = "gripper_tcp"


def smallest_singular_value(J) -> tuple[float, np.ndarray, np.ndarray]:
    """sigma_min of J and its left and right singular vectors (u, v)."""
    U, sigma, Vt = svd(J)
    return float(sigma[-1]), U[:, -1], Vt[-1]


def jacobian_derivatives(cfg) -> np.ndarray:
    """dJ_G/dq_k for k = 0..5, shape (6, 6, 6) indexed [k, row, column], J_G the LOCAL Jacobian of
    ``gripper_tcp`` at cfg.q_G."""
    arm = cfg.gripper_arm()
    frame = arm.model.frames[arm.frame_ids[FRAME]]
    pin.computeJointKinematicHessians(arm.model, arm.data, np.asarray(cfg.q_G, dtype=float))
    hessian = np.asarray(pin.getJointKinematicHessian(arm.model, arm.data, frame.parentJoint, pin.LOCAL))
    # the binding returns the tensor with its indices reversed: hessian[k, column, row] = d J[row, column] / d q_k
    return frame.placement.inverse().action @ np.transpose(hessian, (0, 2, 1))


def smallest_singular_value_gradient(cfg) -> tuple[float, np.ndarray]:
    """sigma_min of J_G and d sigma_min / d q_G (6,)."""
    sigma, u, v = smallest_singular_value(cfg.gripper_jacobian())
    dJ = jacobian_derivatives(cfg)
    return sigma, np.einsum("i,kij,j->k", u, dJ, v)


class ManipulabilityTerm:
    """``k_sigma max(sigma_th - sigma_min(J_G), 0)^2``."""

    name = "manipulability"
    parameters = ("sigma_th", "k_sigma")

    def __init__(self, sigma_th, k_sigma):
        self.sigma_th, self.k = float(sigma_th), float(k_sigma)
        if not self.sigma_th > 0:
            raise ValueError(f"sigma_th must be > 0, got {self.sigma_th}")
        if not self.k >= 0:
            raise ValueError(f"k_sigma must be >= 0, got {self.k}")

    def value_and_gradient(self, cfg) -> tuple[float, np.ndarray]:
        sigma = smallest_singular_value(cfg.gripper_jacobian())[0]
        deficit = self.sigma_th - sigma
        if not deficit > 0.0:
            return 0.0, np.zeros(6)
        _, dsigma = smallest_singular_value_gradient(cfg)
        return self.k * deficit * deficit, -2.0 * self.k * deficit * dsigma
