"""Adapter of the marker-based pose measurement (models.vision) to an FMU."""
import math

import numpy as np

from fmus.pyunit import ParameterError, PyUnit
from models.poses import inverse, pose_vector, transform_from_pose
from models.vision import ProjectedCornerVision


class Vision(PyUnit):
    def setup(self):
        if not (math.isfinite(self.noise_px) and self.noise_px >= 0):
            raise ParameterError("noise_px", f"must be >= 0, got {self.noise_px}")
        self._vision = ProjectedCornerVision(noise_px=self.noise_px, seed=self.seed, occlusion=self.occlusion)
        # A model-based tracker is initialised on the scene before the run: prime it with the true
        # poses, then take the first frame.
        T_CG, T_CO = self._true_poses()
        self._vision.gripper_estimator.set_estimate(T_CG, 0.0)
        self._vision.object_estimator.set_estimate(T_CO, 0.0)
        self.step(0.0, 0.0)

    def _true_poses(self):
        T_WC_inv = inverse(transform_from_pose(self.p_WC, self.q_WC))
        return (T_WC_inv @ transform_from_pose(self.p_WG, self.q_WG),
                T_WC_inv @ transform_from_pose(self.p_WO, self.q_WO))

    def step(self, t, h):
        T_CG, T_CO = self._true_poses()
        self.true_cam_p_G, self.true_cam_p_O = T_CG[:3, 3], T_CO[:3, 3]
        gripper, obj = self._vision.measure(T_CG, T_CO, t)
        for suffix, m in (("G", gripper), ("O", obj)):
            pose = pose_vector(m.T_cam_body)
            setattr(self, f"cam_p_{suffix}", pose[:3])
            setattr(self, f"cam_q_{suffix}", pose[3:])
            setattr(self, f"valid_{suffix}", bool(m.valid))
            setattr(self, f"age_{suffix}", float(m.age) if np.isfinite(m.age) else 1e9)
            setattr(self, f"markers_{suffix}", int(m.n_markers))
            setattr(self, f"reprojection_{suffix}", float(m.reprojection_error_px)
                    if np.isfinite(m.reprojection_error_px) else 0.0)
