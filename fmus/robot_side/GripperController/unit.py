"""Adapter of eq. (4)-(5) (telecosim.models.shared_control) to an FMU. No maths here."""
import numpy as np

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit
from telecosim.models.kinematics import ArmKinematics
from telecosim.models.native import GripperStep, arm_or_warn
from telecosim.models.poses import is_orientation, matrix_from_quat
from telecosim.models.shared_control import (direction_and_distance, direction_error, gripper_primary_twist,
                                             gripper_twist_from, joint_velocities, null_space_basis,
                                             relative_position, uniform_speed_scale)


class GripperController(PyUnit):
    def setup(self):
        if not self.k_G >= 0:
            raise ParameterError("k_G", f"must be >= 0 (0: primary task off), got {self.k_G}")
        if abs(np.linalg.norm(self.s_d) - 1.0) > 1e-6:
            raise ParameterError("s_d", f"must be a unit vector, got norm {np.linalg.norm(self.s_d):.6g}")
        if not np.all(self.qd_limit > 0):
            raise ParameterError("qd_limit", "must be > 0")
        self._arm = ArmKinematics()
        self._native = self._native_step() if self.native_maths else None
        self._estimates = None   # the bytes of the pose estimates that _pose_terms was computed from
        if not self._measured():
            self._hold()            # no measurement yet (a master initializing with zeros): command nothing
            return
        self.step(0.0, 0.0)

    def _native_step(self) -> GripperStep | None:
        """The per-step maths in one native call (models/native) on this unit's arrays; None where the library
        is unavailable (said in a warning: the Python path runs)."""
        arm = arm_or_warn(self._arm, "gripper_tcp", self.log_warning)
        return arm and GripperStep(arm, self.q_G, getattr(self, "lambda"), self.qd_limit, self.qd_G, self.v_G, self.w_G)

    def _measured(self) -> bool:
        """Pose estimates that name a scene: not the zeros of a master before its first exchange."""
        return is_orientation(self.cam_q_G) and bool(np.any(self.cam_p_O != self.cam_p_G))

    def _hold(self):
        self.qd_G[:], self.v_G[:], self.w_G[:] = 0.0, 0.0, 0.0
        self.holding = True

    def _pose_terms(self):
        """s, d, the task error, k_G L_s^+ s_d and N of eq. (2)-(5): functions of the pose estimates alone,
        which change at the camera's rate; computed again only when their bits change."""
        estimates = self.cam_q_G.tobytes() + self.cam_p_G.tobytes() + self.cam_p_O.tobytes()
        if estimates != self._estimates:
            self._estimates = estimates
            if not self._measured():
                self._terms = None
                return None
            gP_O = relative_position(matrix_from_quat(self.cam_q_G), self.cam_p_G, self.cam_p_O)  # gR_O: not needed
            s, d = direction_and_distance(gP_O)
            self._terms = (s, d, direction_error(s, self.s_d), gripper_primary_twist(s, d, self.s_d, self.k_G),
                           null_space_basis(s, d))
            if self._native is not None:
                self._native.set_terms(*self._terms[3:])
        return self._terms

    def step(self, t, h):
        terms = self._pose_terms()
        if terms is None:           # no measurement (a master that steps before its first exchange)
            self._hold()
            return
        s, d, task_error, primary, N = terms
        if self._native is not None:
            scale = self._native()          # writes qd_G, v_G, w_G
        else:
            twist = gripper_twist_from(primary, N, getattr(self, "lambda"))   # 'lambda' is a Python keyword
            qd = joint_velocities(self._arm.jacobian_local(self.q_G, "gripper_tcp"), twist)
            scale = uniform_speed_scale(qd, self.qd_limit)
            if scale != 1.0:
                qd, twist = scale * qd, scale * twist
            # outputs: vectors are written into their fixed arrays (what `self.qd_G = ...` does, less overhead)
            self.qd_G[:] = qd
            self.v_G[:], self.w_G[:] = twist[:3], twist[3:]
        self.s[:], self.d, self.speed_scale = s, d, scale
        self.task_error = task_error
        self.holding = max(self.age_G, self.age_O) > self.max_age
        if self.holding:
            self.qd_G[:], self.v_G[:], self.w_G[:] = 0.0, 0.0, 0.0
