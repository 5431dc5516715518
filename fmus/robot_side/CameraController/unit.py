"""Adapter of the corrected eq. (6) (telecosim.models.shared_control, image points by telecosim.models.camera) to an FMU."""
import numpy as np

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit
from telecosim.models.camera import project_point
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.native import CameraStep, arm_or_warn
from telecosim.models.poses import homogeneous, is_orientation, matrix_from_quat, norm
from telecosim.models.shared_control import (camera_interaction_matrix, camera_quality_twist, camera_rest_twist,
                                             camera_twist_from, camera_twist_printed_from, image_null_projector,
                                             joint_velocities, pseudo_inverse, uniform_speed_scale)
from telecosim.models.visual_quality import VisualQualityParams, visual_quality

QUALITY = VisualQualityParams()   # the index of models/visual_quality.py with its defaults
NULL_OBJECTIVES = {0: "joint centring (k_rest)", 1: "visual quality (k_quality, the paper's footnote 4)"}


class CameraController(PyUnit):
    def setup(self):
        if not self.k_C > 0:
            raise ParameterError("k_C", f"must be > 0, got {self.k_C}")
        if not self.k_rest >= 0:
            raise ParameterError("k_rest", f"must be >= 0, got {self.k_rest}")
        if self.null_objective not in NULL_OBJECTIVES:
            raise ParameterError("null_objective", f"must be one of {NULL_OBJECTIVES}, got {self.null_objective}")
        if not self.k_quality >= 0:
            raise ParameterError("k_quality", f"must be >= 0, got {self.k_quality}")
        self._arm = ArmKinematics()
        self._q_rest = self.q_C.copy()   # the configuration the cell starts in
        # the per-step maths natively: the joint-centring objective only (null_objective 1 runs in Python)
        self._native = self._native_step() if self.native_maths and self.null_objective == 0 else None
        self._estimates = None           # the bytes of the pose estimates that _pose_terms was computed from
        if not self._measured():
            self._hold()            # nothing seen yet (a master initializing with zeros): command nothing
            return
        self.step(0.0, 0.0)

    def _native_step(self) -> CameraStep | None:
        """The per-step maths in one native call (models/native) on this unit's arrays; None where the library
        is unavailable (said in a warning: the Python path runs)."""
        arm = arm_or_warn(self._arm, "camera_optical", self.log_warning)
        return arm and CameraStep(arm, self.q_C, self.v_G, self.p_d, self._q_rest, self.qd_limit, self.k_C, self.k_rest,
                          self.compensate_gripper, self.qd_C, self.v_C, self.w_C)

    def _measured(self) -> bool:
        """Pose estimates that name a scene in front of the camera: not a master's zeros before its first exchange."""
        return is_orientation(self.cam_q_G) and self.cam_p_O[2] > 0 and self.cam_p_G[2] > 0

    def _hold(self):
        self.qd_C[:], self.v_C[:], self.w_C[:] = 0.0, 0.0, 0.0
        self.holding = True

    def _pose_terms(self):
        """p, L, L^+, ^C R_G, the projector onto ker L, |p_d - p| (and the visual-quality index): functions
        of the pose estimates alone, which change at the camera's rate; computed again only when their
        bits change."""
        estimates = self.cam_p_O.tobytes() + self.cam_p_G.tobytes() + self.cam_q_G.tobytes()
        if self.null_objective == 1:
            estimates += self.cam_q_O.tobytes()
        if estimates != self._estimates:
            self._estimates = estimates
            if not self._measured():
                self._terms = None
                return None
            p_O, Z_O = project_point(self.cam_p_O)
            p_G, Z_G = project_point(self.cam_p_G)
            p = np.concatenate([p_O, p_G])
            cR_G = matrix_from_quat(self.cam_q_G)
            L = camera_interaction_matrix(p, Z_O, Z_G)
            L_pinv = pseudo_inverse(L)
            projector = image_null_projector(L, L_pinv) if self.null_objective != 1 and self.k_rest > 0 else None
            quality = self._visual_quality() if self.null_objective == 1 else None
            self._terms = (p, cR_G, L, L_pinv, projector, norm(self.p_d - p), quality)
            if self._native is not None:
                self._native.set_terms(cR_G, L, p, L_pinv, projector)
        return self._terms

    def step(self, t, h):
        terms = self._pose_terms()
        if terms is None:           # no measurement (a master that steps before its first exchange)
            self._hold()
            return
        p, cR_G, L, L_pinv, projector, image_error, quality = terms
        if self._native is not None:
            self._native()                  # writes qd_C, v_C, w_C
        else:
            self._python_step(p, cR_G, L, L_pinv, projector, quality)
        self.p[:] = p
        self.image_error = image_error
        self.holding = max(self.age_G, self.age_O) > self.max_age
        if self.holding:
            self.qd_C[:], self.v_C[:], self.w_C[:] = 0.0, 0.0, 0.0

    def _python_step(self, p, cR_G, L, L_pinv, projector, quality):
        c_v_G = cR_G @ self.v_G       # ^C v_G = ^C R_G v_G
        J_C = self._arm.jacobian_local(self.q_C, "camera_optical")
        law = camera_twist_from if self.compensate_gripper else camera_twist_printed_from
        twist = law(L, p, self.p_d, c_v_G, self.k_C, L_pinv)
        if self.null_objective == 1:
            self.quality_H = quality.H
            twist = twist + camera_quality_twist(L, J_C, J_C.T @ quality.grad_camera / QUALITY.k_V, self.k_quality)
        elif self.k_rest > 0:
            twist = twist + camera_rest_twist(L, J_C, self.q_C, self._q_rest, self.k_rest, L_pinv, projector)
        qd = joint_velocities(J_C, twist)
        scale = uniform_speed_scale(qd, self.qd_limit)
        if scale != 1.0:
            qd, twist = scale * qd, scale * twist
        # outputs: vectors are written into their fixed arrays (what `self.qd_C = ...` does, less overhead)
        self.qd_C[:] = qd
        self.v_C[:], self.w_C[:] = twist[:3], twist[3:]

    def _visual_quality(self):
        """Footnote 4's index of the measured poses (its value and gradient in the camera's coordinates)."""
        T_cam_G = homogeneous(matrix_from_quat(self.cam_q_G), self.cam_p_G)
        T_cam_O = homogeneous(matrix_from_quat(self.cam_q_O), self.cam_p_O)
        return visual_quality(T_cam_G, T_cam_O, QUALITY)
