"""The visual-quality index: how well the camera sees the markers of the gripper and of the object, and its
gradients with respect to the camera's and the gripper's motion (numpy only, plus the arms' Jacobians).

The paper's conclusion names "indicators reflecting the quality of the gripper/object visual reconstruction
given the current pose of the camera" as a next cue, and its footnote 4 the camera arm's null space as the
place to optimise such a criterion. This module is that indicator, built from the camera model the Vision
unit uses (:mod:`telecosim.models.camera` intrinsics, :mod:`telecosim.models.markers` layouts; the same rules as
:func:`telecosim.models.vision.marker_visibility`).

Per marker m (camera frame: centre P_m, outward normal n_m, corners P_mk), three features and their
deficits beyond a threshold, each scaled so that 1 is where the Vision unit loses the marker:

- image size: the apparent side ``sigma = f L / Z_m`` [px] (f = (p_x + p_y) / 2, Z_m the centre's depth),
  ``e_size = max(0, sigma_th - sigma) / (sigma_th - sigma_lost)``;
- incidence: ``cos theta = -n_m . P_m / |P_m|`` (1 facing the camera, 0 edge-on),
  ``e_view = max(0, cos theta_th - cos theta) / (cos theta_th - cos theta_lost)`` (theta_lost = 80 deg, the
  Vision unit's ``max_view_angle``);
- border: per corner k and per image side, the distance b of (u_k, v_k) to that side [px],
  ``e_border = max(0, b_th - b) / (b_th - b_lost)`` (b_lost = 4 px, the Vision unit's margin; b < 0 outside).

The marker's cost is ``c_m = e_size^2 + e_view^2 + sum_{k, side} e_border^2`` (quadratic in the deficit,
as the joint-limit cost), its quality ``g_m = exp(-c_m)`` in (0, 1]: 1 while every feature is inside its
threshold, e^-1 where one of them reaches the detector's own limit, -> 0 as the marker is lost.

**Combining markers: a soft count.** ``n_eff = sum_m g_m`` counts the markers that are well seen. Per body,

    H_b = k_V max(0, n_seen - n_eff)^2,      H = H_G + H_O

(quadratic in the deficit of the count, again as the joint-limit cost). Why a soft count and not a min or a
best-k: the pose is estimated from all the markers seen (PnP), and it gets better with each one (two squares
remove the planar ambiguity of one), so losing one marker must cost something; but one marker suffices for a
pose, so losing one of two must not be a cliff. With ``n_seen`` = 1.4 (default): two markers well seen cost
nothing, one costs 0.16 k_V, none 1.96 k_V, and every step in between is smooth (each g_m is). (1.4, not
1.5: at the experiments' start the gripper shows one marker square and one at 0.49, n_eff = 1.49.) A best-k
sum would charge a view with one face square to the camera (its neighbours edge-on) as much as losing the
view, and a soft-min would not notice the loss of the second marker at all. At most two of the gripper's
four side markers can face the camera at once, so n_seen < 2 is what can be reached.

A marker with a corner at depth Z <= ``near`` is lost (g_m = 0, no gradient), as the Vision unit's
``behind``. Occlusion between the bodies and by the arms is not modelled (the Vision unit's projected mode
models the first, the rendered mode both).

**Gradients** with respect to twists ``[v; omega]`` (linear first), each in its own frame (docs/design.md §2):
the camera's ``xi_C`` in F_C moves every camera-frame point as ``P_dot = -v_C - omega_C x P`` and every normal
as ``n_dot = -omega_C x n``; the gripper's ``xi_G`` in F_G moves its markers as
``P_dot = cR_G (v_G + omega_G x p)`` and ``n_dot = cR_G (omega_G x n)`` (p, n in F_G). Chain rule through the
LOCAL Jacobians ``xi = J q_dot`` (:mod:`telecosim.models.kinematics`): ``dH/dq_G = J_G^T dH/dxi_G``,
``dH/dq_C = J_C^T dH/dxi_C``. The object is static and carries no q: it contributes to H and to dH/dxi_C only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from telecosim.models.camera import CameraIntrinsics
from telecosim.models.markers import (MAX_VIEW_ANGLE_DEG, NEAR, VISIBLE_MARGIN_PX, MarkerLayout, gripper_layout,
                                      object_layout)
from telecosim.models.poses import inverse
from telecosim.models.shared_control import camera_interaction_matrix, pseudo_inverse
from telecosim.models.viper850 import CAMERA_FRAME

__all__ = ["VisualQualityParams", "MarkerArrays", "BodyQuality", "VisualQuality", "marker_arrays",
           "body_quality", "visual_quality", "joint_gradients", "VisualQualityTerm", "camera_jacobian",
           "gripper_gradient_with_camera_following"]


@dataclass(frozen=True)
class VisualQualityParams:
    """Thresholds of the index (see the module docstring); ``*_lost`` are the Vision unit's own limits."""

    k_V: float = 10.0
    """Scale of H [J]: H = k_V (n_seen - n_eff)^2 per body."""
    n_seen: float = 1.4
    """Soft count of well-seen markers below which a body costs."""
    size_th_px: float = 20.0
    size_lost_px: float = 8.0
    """6 x 6 cells of about 1.3 px: the ArUco bits are no longer resolved."""
    view_th_deg: float = 60.0
    view_lost_deg: float = MAX_VIEW_ANGLE_DEG
    """``telecosim.models.vision.marker_visibility``'s max_view_angle."""
    border_th_px: float = 30.0
    border_lost_px: float = VISIBLE_MARGIN_PX
    """``telecosim.models.vision.marker_visibility``'s margin_px."""
    near: float = NEAR
    """A marker with a corner at depth <= near [m] is lost (the Vision unit's ``behind``)."""

    def __post_init__(self):
        for name, hi, lo in (("size", self.size_th_px, self.size_lost_px),
                             ("border", self.border_th_px, self.border_lost_px),
                             ("view", self.view_lost_deg, self.view_th_deg)):
            if not hi > lo:
                raise ValueError(f"VisualQualityParams: {name} threshold must lie before its lost value "
                                 f"({name}_th and {name}_lost: got {self.__dict__})")
        if not 0.0 < self.view_lost_deg < 90.0:
            raise ValueError(f"VisualQualityParams.view_lost_deg must be in (0, 90), got {self.view_lost_deg}")
        if not self.k_V >= 0.0 or not self.n_seen > 0.0:
            raise ValueError(f"VisualQualityParams: k_V must be >= 0 and n_seen > 0, got {self.k_V}, {self.n_seen}")


@dataclass(frozen=True, eq=False)
class MarkerArrays:
    """A layout's markers stacked in its body frame: centres (M, 3), normals (M, 3), corners (M, 4, 3),
    sides (M,)."""

    centres: np.ndarray
    normals: np.ndarray
    corners: np.ndarray
    sizes: np.ndarray


def marker_arrays(layout: MarkerLayout) -> MarkerArrays:
    ms = layout.markers
    return MarkerArrays(np.array([m.T_body_marker[:3, 3] for m in ms]), np.array([m.normal_body for m in ms]),
                        np.array([m.corners_body for m in ms]), np.array([m.size for m in ms]))


@dataclass(frozen=True, eq=False)
class BodyQuality:
    """One body's index: H_b, the soft count, each marker's cost and quality, and dH_b/dxi of the camera
    twist (F_C) and of the body's own twist (body frame), both (6,)."""

    H: float
    n_eff: float
    costs: np.ndarray
    qualities: np.ndarray
    grad_camera: np.ndarray
    grad_body: np.ndarray


@dataclass(frozen=True, eq=False)
class VisualQuality:
    """H = H_G + H_O with dH/dxi_C (both bodies) and dH/dxi_G (the gripper's only: the object is static)."""

    gripper: BodyQuality
    object: BodyQuality

    @property
    def H(self) -> float:
        return self.gripper.H + self.object.H

    @property
    def grad_camera(self) -> np.ndarray:
        return self.gripper.grad_camera + self.object.grad_camera

    @property
    def grad_gripper(self) -> np.ndarray:
        return self.gripper.grad_body


def _deficit(value, threshold, lost):
    """Scaled deficit ``max(0, threshold - value) / (threshold - lost)`` and its derivative w.r.t. value."""
    scale = 1.0 / (threshold - lost)
    e = np.maximum(threshold - value, 0.0) * scale
    return e, np.where(e > 0.0, -scale, 0.0)


def _marker_costs(K: CameraIntrinsics, P_c, n_c, P_k, sizes, prm: VisualQualityParams):
    """Per marker: cost c (M,) and its derivatives w.r.t. the centre (M, 3), the normal (M, 3) and the corners
    (M, 4, 3), all camera frame."""
    f = 0.5 * (K.px + K.py)
    Z = P_c[:, 2]
    e_size, de = _deficit(f * sizes / Z, prm.size_th_px, prm.size_lost_px)
    dc_dP = np.zeros_like(P_c)
    dc_dP[:, 2] = 2.0 * e_size * de * (-f * sizes / Z**2)

    dist = np.linalg.norm(P_c, axis=1)
    r = P_c / dist[:, None]
    cos_view = -np.einsum("ij,ij->i", n_c, r)
    e_view, dv = _deficit(cos_view, math.cos(math.radians(prm.view_th_deg)), math.cos(math.radians(prm.view_lost_deg)))
    w = 2.0 * e_view * dv
    dc_dn = w[:, None] * -r
    # d cos / dP = -(n - (n.r) r) / |P|
    dc_dP += w[:, None] * -(n_c + cos_view[:, None] * r) / dist[:, None]

    X, Y, Zk = P_k[..., 0], P_k[..., 1], P_k[..., 2]
    u, v = K.px * X / Zk + K.u0, K.py * Y / Zk + K.v0
    zero = np.zeros_like(Zk)
    du = np.stack([K.px / Zk, zero, -K.px * X / Zk**2], axis=-1)
    dv_ = np.stack([zero, K.py / Zk, -K.py * Y / Zk**2], axis=-1)
    # the four image sides at once: distances (M, 4 corners, 4 sides) and their pixel derivatives
    border = np.stack([u + 0.5, K.width - 0.5 - u, v + 0.5, K.height - 0.5 - v], axis=-1)
    e, de = _deficit(border, prm.border_th_px, prm.border_lost_px)
    cost = e_size**2 + e_view**2 + (e**2).sum(axis=(1, 2))
    w_b = 2.0 * e * de                                     # dc / d(distance), per corner and side
    dc_dk = (w_b[..., 0] - w_b[..., 1])[..., None] * du + (w_b[..., 2] - w_b[..., 3])[..., None] * dv_
    return cost, dc_dP, dc_dn, dc_dk


def body_quality(K: CameraIntrinsics, T_cam_body, arrays: MarkerArrays, prm: VisualQualityParams) -> BodyQuality:
    """The index of one body at camera-frame pose ``T_cam_body`` (see the module docstring)."""
    R, t = np.asarray(T_cam_body, dtype=float)[:3, :3], np.asarray(T_cam_body, dtype=float)[:3, 3]
    P_c = arrays.centres @ R.T + t
    n_c = arrays.normals @ R.T
    P_k = arrays.corners @ R.T + t
    seen = np.all(P_k[..., 2] > prm.near, axis=1)
    costs = np.full(len(P_c), np.inf)
    dP, dn, dk = np.zeros_like(P_c), np.zeros_like(n_c), np.zeros_like(P_k)
    if seen.any():
        c, a, b, k = _marker_costs(K, P_c[seen], n_c[seen], P_k[seen], arrays.sizes[seen], prm)
        costs[seen], dP[seen], dn[seen], dk[seen] = c, a, b, k
    g = np.exp(-costs)
    n_eff = float(g.sum())
    deficit = max(prm.n_seen - n_eff, 0.0)
    # dH/dc_m = 2 k_V deficit g_m (dn_eff/dc_m = -g_m)
    if deficit == 0.0:                                     # enough markers well seen: no cost, no gradient
        return BodyQuality(0.0, n_eff, costs, g, np.zeros(6), np.zeros(6))
    w = 2.0 * prm.k_V * deficit * g
    gP, gn, gk = w[:, None] * dP, w[:, None] * dn, w[:, None, None] * dk
    return BodyQuality(prm.k_V * deficit**2, n_eff, costs, g,
                       _camera_twist_gradient(gP, P_c, gn, n_c, gk, P_k),
                       _body_twist_gradient(R, gP, arrays.centres, gn, arrays.normals, gk, arrays.corners))


def _camera_twist_gradient(gP, P, gn, n, gk, Pk) -> np.ndarray:
    """dH/dxi_C from dH/d(points, normals) in F_C: ``P_dot = -v - omega x P``, ``n_dot = -omega x n``, so the
    linear part is -sum g (points only) and the angular part sum g x P (points and normals)."""
    G, X = np.concatenate([gP, gk.reshape(-1, 3), gn]), np.concatenate([P, Pk.reshape(-1, 3), n])
    linear = -G[: len(G) - len(gn)].sum(axis=0)
    return np.concatenate([linear, _sum_of_crosses(G, X)])


def _body_twist_gradient(R, gP, p_b, gn, n_b, gk, pk_b) -> np.ndarray:
    """dH/dxi_B (body twist in the body frame) from dH/d(points, normals) in F_C: ``P_dot = R (v + omega x p)``,
    ``n_dot = R (omega x n)``, so with a = R^T g the linear part is sum a (points only) and the angular part
    sum p x a (points and normals)."""
    A = np.concatenate([gP, gk.reshape(-1, 3), gn]) @ R
    X = np.concatenate([p_b, pk_b.reshape(-1, 3), n_b])
    linear = A[: len(A) - len(gn)].sum(axis=0)
    return np.concatenate([linear, -_sum_of_crosses(A, X)])


def _sum_of_crosses(G, X) -> np.ndarray:
    """``sum_i G_i x X_i`` of (N, 3) rows, from the one 3x3 product M = G^T X (the cross product is the
    antisymmetric part of the outer product): ``(M_12 - M_21, M_20 - M_02, M_01 - M_10)``."""
    M = G.T @ X
    return np.array([M[1, 2] - M[2, 1], M[2, 0] - M[0, 2], M[0, 1] - M[1, 0]])


_GRIPPER = marker_arrays(gripper_layout())
_OBJECT = marker_arrays(object_layout())


def visual_quality(T_cam_G, T_cam_O, prm: VisualQualityParams = VisualQualityParams(),
                   K: CameraIntrinsics = CameraIntrinsics()) -> VisualQuality:
    """The index of both bodies from their camera-frame poses (true or estimated)."""
    return VisualQuality(body_quality(K, T_cam_G, _GRIPPER, prm), body_quality(K, T_cam_O, _OBJECT, prm))


def joint_gradients(vq: VisualQuality, J_G, J_C) -> tuple[np.ndarray, np.ndarray]:
    """(dH/dq_G, dH/dq_C) by the chain rule through the LOCAL Jacobians ``xi_G = J_G q_dot_G`` (gripper_tcp)
    and ``xi_C = J_C q_dot_C`` (camera_optical)."""
    return np.asarray(J_G).T @ vq.grad_gripper, np.asarray(J_C).T @ vq.grad_camera


def gripper_gradient_with_camera_following(vq: VisualQuality, T_cam_G, T_cam_O) -> np.ndarray:
    """dH/dxi_G when the camera arm follows the gripper as the camera law (6) does: a gripper twist xi_G moves
    the camera by the law's feed-forward ``xi_C = L^+ [0; L_v(p_G) cR_G v_G]`` (``telecosim.models.shared_control``:
    the twist that keeps p = [p_O; p_G] still), so the total derivative is

        dH/dxi_G + [cR_G^T L_v^T (L^+T dH/dxi_C)_G ; 0]

    (the index ``_G``: the two rows of the gripper point). Without it the cue would describe a gripper moving
    under a still camera, which is not what the cell does: along the visual orbit the camera's response undoes
    most of the change the gripper alone would make (docs/experiments.md)."""
    T_cam_G, T_cam_O = np.asarray(T_cam_G, dtype=float), np.asarray(T_cam_O, dtype=float)
    P_O, P_G = T_cam_O[:3, 3], T_cam_G[:3, 3]
    L = camera_interaction_matrix(np.concatenate([P_O[:2] / P_O[2], P_G[:2] / P_G[2]]), P_O[2], P_G[2])
    weights = pseudo_inverse(L).T @ vq.grad_camera        # dH per unit of each commanded feature rate
    linear = T_cam_G[:3, :3].T @ (L[2:, :3].T @ weights[2:])
    return vq.grad_gripper + np.concatenate([linear, np.zeros(3)])


class VisualQualityTerm:
    """The index as a cue term (the protocol of :mod:`telecosim.models.cost_terms`): ``value_and_gradient(cfg)`` is H and
    dH/dq_G at a :class:`telecosim.models.cost_terms.CellConfiguration`, from the true poses of the configuration (the
    arms' forward kinematics shared with the other terms, the object of the cell layout). Its thresholds are
    those of :class:`VisualQualityParams` (``parameters`` = (): none of them is a ForceCues parameter; the
    term's weight ``w_visual_quality`` scales H, i.e. k_V)."""

    name = "visual_quality"
    parameters = ()

    def __init__(self, camera_follows: bool = True, **params):
        self.camera_follows = bool(camera_follows)
        self.params = VisualQualityParams(**params)

    def poses(self, cfg) -> tuple[np.ndarray, np.ndarray]:
        """(cT_G, cT_O) of the configuration."""
        T_C_world = inverse(cfg.T_world_camera())
        return T_C_world @ cfg.T_world_gripper(), T_C_world @ cfg.kinematics.T_world_object

    def evaluate(self, cfg) -> tuple[VisualQuality, np.ndarray, np.ndarray]:
        """The index and (dH/dq_G, dH/dq_C); kept in ``cfg.cache`` under the term's name."""
        out = cfg.cache.get(self.name)
        if out is None:
            vq = visual_quality(*self.poses(cfg), self.params, cfg.kinematics.cell_config.camera)
            out = cfg.cache[self.name] = (vq, *joint_gradients(vq, cfg.gripper_jacobian(), camera_jacobian(cfg)))
        return out

    def value_and_gradient(self, cfg) -> tuple[float, np.ndarray]:
        """H and dH/dq_G; with ``camera_follows`` (default) the total derivative along the cell's motion, in
        which the camera arm follows the gripper (:func:`gripper_gradient_with_camera_following`)."""
        vq, grad_G, _ = self.evaluate(cfg)
        if self.camera_follows and vq.H > 0.0:
            grad_G = cfg.gripper_jacobian().T @ gripper_gradient_with_camera_following(vq, *self.poses(cfg))
        return vq.H, grad_G


def camera_jacobian(cfg) -> np.ndarray:
    """J_C: the LOCAL 6x6 Jacobian of the camera arm's ``camera_optical`` (rows [v; omega] in F_C)."""
    import pinocchio as pin   # lazy: only for the cue; the CameraController's measure needs no Pinocchio
    arm = cfg.camera_arm()
    return pin.getFrameJacobian(arm.model, arm.data, arm.frame_ids[CAMERA_FRAME], pin.LOCAL)
