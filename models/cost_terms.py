"""The cue cost H(q_G) of eq. (10) as a weighted sum of terms (issue 18).

Eq. (10), ``f = -(J_G^-1 N)^T dH/dq``, works for any differentiable cost of the gripper arm's joints. The paper
uses one, the proximity to joint limits; its conclusion names manipulability, collision avoidance and the
quality of the visual reconstruction. Here H is ``sum_i w_i H_i(cfg)``, each term one object:

- ``name``: its key in :data:`TERMS` (and in the ForceCues unit: weight ``w_<name>``, output ``H_terms``);
- ``parameters``: the names of its constructor's keyword arguments, which are the ForceCues unit's FMI
  parameters of the same names (so a scenario declares a term by its weight and those parameters);
- ``value_and_gradient(cfg) -> (float, ndarray(6))``: H_i and dH_i/dq_G at a :class:`CellConfiguration`.

A :class:`CellConfiguration` is one instant of the cell: the joints of both arms and the shared
:class:`CellKinematics` (both arms from the same Pinocchio model, their bases, the table and the object, all
in the world frame of ``telecosim.models.cell``). The forward kinematics of each arm is computed at most once per
configuration, whichever term asks first, and kept with it (``cfg.gripper_jacobian()`` and the frame
placements are shared by the terms and by the cue itself).

:class:`CompositeCost` sums the terms with their weights; a term of weight 0 is not evaluated at all (its
value is 0 and it costs nothing), so the ForceCues unit's defaults (joint limits alone, weight 1) give
exactly the paper's H, bit for bit.

Adding a term: docs/extending.md, "Adding a cue term".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
import pinocchio as pin

from telecosim.models import poses
from telecosim.models.cell import CellConfig
from telecosim.models.collision import CollisionTerm
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.manipulability import ManipulabilityTerm
from telecosim.models.shared_control import joint_limit_cost_and_gradient
from telecosim.models.viper850 import CAMERA_FRAME, GRIPPER_FRAME, URDF_PATH
from telecosim.models.visual_quality import VisualQualityTerm


class CostTerm(Protocol):
    name: str
    parameters: tuple[str, ...]

    def value_and_gradient(self, cfg: "CellConfiguration") -> tuple[float, np.ndarray]: ...


# ------------------------------------------------------------------------------------- the cell's geometry


class _Arm:
    """Pinocchio model and data of one arm, its base pose in the world, and which q its data holds."""

    def __init__(self, urdf_path, T_world_base):
        kin = ArmKinematics(urdf_path, (GRIPPER_FRAME, CAMERA_FRAME))
        self.model, self.data = kin.model, kin.data
        self.frame_ids = {name: kin.frame_id(name) for name in (GRIPPER_FRAME, CAMERA_FRAME)}
        self.T_world_base = np.array(T_world_base, dtype=float)
        self.R_world_base = self.T_world_base[:3, :3].copy()
        self._q = None

    def update(self, q) -> None:
        """Joint placements, joint Jacobians and frame placements at q (skipped if the data already holds q)."""
        key = np.asarray(q, dtype=float).tolist()
        if key == self._q:
            return
        pin.computeJointJacobians(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)
        self._q = key


class CellKinematics:
    """What the terms need of the cell, built once: both Viper S850 arms (one Pinocchio model each, from the
    same URDF), their base poses, the object and the table, in the world frame of :class:`~telecosim.models.cell.CellConfig`
    (the SlaveCell unit's layout: the defaults)."""

    def __init__(self, cell_config: CellConfig = CellConfig(), urdf_path=URDF_PATH):
        self.cell_config = cell_config
        self.gripper = _Arm(urdf_path, cell_config.T_world_gripper_base())
        self.camera = _Arm(urdf_path, cell_config.T_world_camera_base())
        self.T_world_object = cell_config.T_world_object()
        self.object_size = float(cell_config.object_size)
        self.T_world_table = cell_config.T_world_table()
        self.table_size = tuple(float(v) for v in cell_config.table_size)
        self.urdf_path = str(urdf_path)

    def configuration(self, q_G, q_C) -> "CellConfiguration":
        return CellConfiguration(np.array(q_G, dtype=float), np.array(q_C, dtype=float), self)


@dataclass(frozen=True, eq=False)
class CellConfiguration:
    """One instant of the cell: ``q_G`` (gripper arm) and ``q_C`` (camera arm) joints [rad] and the shared
    kinematics. Derived quantities are computed on first use and kept in ``cache`` (terms may keep their own
    there too, under their name)."""

    q_G: np.ndarray
    q_C: np.ndarray
    kinematics: CellKinematics
    cache: dict = field(default_factory=dict, repr=False)

    def gripper_arm(self) -> _Arm:
        """The gripper arm with its Pinocchio data at q_G (joint placements ``data.oMi``, joint Jacobians,
        frame placements ``data.oMf``; all in the arm base frame)."""
        arm = self.kinematics.gripper
        arm.update(self.q_G)
        return arm

    def camera_arm(self) -> _Arm:
        """The camera arm with its Pinocchio data at q_C (as :meth:`gripper_arm`)."""
        arm = self.kinematics.camera
        arm.update(self.q_C)
        return arm

    def gripper_jacobian(self) -> np.ndarray:
        """J_G of eq. (10): the LOCAL 6x6 Jacobian of ``gripper_tcp`` (rows [v; omega] in F_G)."""
        J = self.cache.get("J_G")
        if J is None:
            arm = self.gripper_arm()
            J = self.cache["J_G"] = pin.getFrameJacobian(arm.model, arm.data, arm.frame_ids[GRIPPER_FRAME],
                                                         pin.LOCAL)
        return J

    def T_world_gripper(self) -> np.ndarray:
        """World pose of F_G (``gripper_tcp``)."""
        return self._world_pose("T_world_G", self.gripper_arm, GRIPPER_FRAME)

    def T_world_camera(self) -> np.ndarray:
        """World pose of F_C (``camera_optical`` of the camera arm)."""
        return self._world_pose("T_world_C", self.camera_arm, CAMERA_FRAME)

    def _world_pose(self, key, arm_of, frame) -> np.ndarray:
        T = self.cache.get(key)
        if T is None:
            arm = arm_of()
            T = self.cache[key] = arm.T_world_base @ arm.data.oMf[arm.frame_ids[frame]].homogeneous
        return T

    def object_in_gripper(self) -> np.ndarray:
        """^G P_O, the object centre in F_G (the P of eq. (2), from the true poses)."""
        T = self.T_world_gripper()
        return T[:3, :3].T @ (self.kinematics.T_world_object[:3, 3] - T[:3, 3])


def object_direction_and_distance(cfg: CellConfiguration) -> tuple[np.ndarray, float]:
    """s and d of eq. (2) from the true poses of a configuration."""
    P = cfg.object_in_gripper()
    d = poses.norm(P)
    return P / d, d


# ----------------------------------------------------------------------------------------------- terms


class JointLimitTerm:
    """The paper's cost (Sect. IV): ``k_H sum_i h_i``, quadratic outside [q_min + q_th, q_max - q_th]
    (:func:`telecosim.models.shared_control.joint_limit_cost_and_gradient`, the one implementation)."""

    name = "joint_limits"
    parameters = ("q_min", "q_max", "q_th", "k_H")

    def __init__(self, q_min, q_max, q_th, k_H):
        self.q_min, self.q_max = np.array(q_min, dtype=float), np.array(q_max, dtype=float)
        self.q_th, self.k_H = float(q_th), float(k_H)
        if not self.q_th >= 0:
            raise ValueError(f"q_th must be >= 0, got {self.q_th}")
        if not np.all(self.q_max - self.q_min > 2 * self.q_th):
            raise ValueError("q_th: each joint range q_max - q_min must exceed 2 q_th")
        if not self.k_H >= 0:
            raise ValueError(f"k_H must be >= 0, got {self.k_H}")

    def value_and_gradient(self, cfg: CellConfiguration) -> tuple[float, np.ndarray]:
        return joint_limit_cost_and_gradient(cfg.q_G, self.q_min, self.q_max, self.q_th, self.k_H)


class CostEvaluation(NamedTuple):
    value: float
    """H = sum of ``term_values``."""
    gradient: np.ndarray
    """dH/dq_G (6,)."""
    term_values: np.ndarray
    """w_i H_i per term, in the order of the terms (0 for a term of weight 0)."""


class CompositeCost:
    """``H = sum_i w_i H_i``; a term of weight 0 is skipped (not evaluated)."""

    def __init__(self, terms, weights):
        self.terms, self.weights = tuple(terms), tuple(float(w) for w in weights)
        if len(self.terms) != len(self.weights):
            raise ValueError(f"{len(self.terms)} terms but {len(self.weights)} weights")
        for term, w in zip(self.terms, self.weights):
            if not w >= 0:
                raise ValueError(f"weight of {term.name!r} must be >= 0, got {w}")
        self.names = tuple(term.name for term in self.terms)

    def evaluate(self, cfg: CellConfiguration) -> CostEvaluation:
        values = np.zeros(len(self.terms))
        H, grad = None, None
        for i, (term, w) in enumerate(zip(self.terms, self.weights)):
            if w == 0.0:
                continue
            h, g = term.value_and_gradient(cfg)
            if w != 1.0:
                h, g = w * h, w * np.asarray(g)
            values[i] = h
            H, grad = (h, np.asarray(g, dtype=float)) if H is None else (H + h, grad + g)
        if H is None:
            return CostEvaluation(0.0, np.zeros(6), values)
        return CostEvaluation(float(H), grad, values)

    def value_and_gradient(self, cfg: CellConfiguration) -> tuple[float, np.ndarray]:
        e = self.evaluate(cfg)
        return e.value, e.gradient


def _registry() -> dict:
    return {"joint_limits": JointLimitTerm, "manipulability": ManipulabilityTerm, "collision": CollisionTerm,
            "visual_quality": VisualQualityTerm}


TERMS: dict[str, type] = _registry()
"""Every known term by name, in the order of the ForceCues unit's ``H_terms`` output."""


def build_cost(weights: dict, parameters: dict) -> CompositeCost:
    """The cost of :data:`TERMS` with ``weights[name]`` (a missing name weighs 0); each term of nonzero weight
    is built from ``parameters`` (its :attr:`parameters` names looked up there). Unknown names are an error."""
    unknown = sorted(set(weights) - set(TERMS))
    if unknown:
        raise KeyError(f"unknown cue term(s) {unknown}; known: {list(TERMS)}")
    terms, ws = [], []
    for name, cls in TERMS.items():
        w = float(weights.get(name, 0.0))
        missing = [p for p in cls.parameters if p not in parameters]
        if w != 0.0 and missing:
            raise KeyError(f"cue term {name!r} needs parameter(s) {missing}")
        terms.append(cls(**{p: parameters[p] for p in cls.parameters}) if w != 0.0 else _Off(name))
        ws.append(w)
    return CompositeCost(terms, ws)


class _Off:
    """Placeholder of a term of weight 0 (never evaluated)."""

    parameters = ()

    def __init__(self, name):
        self.name = name

    def value_and_gradient(self, cfg):
        raise AssertionError(f"term {self.name!r} has weight 0 and is not evaluated")
