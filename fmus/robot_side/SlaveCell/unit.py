"""Adapter of the DART cell (telecosim.models.cell) to an FMU."""
import dataclasses
import math

import numpy as np

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit
from telecosim.models.cell import CellConfig, CellSetupError, SlaveCellWorld
from telecosim.models.poses import pose_vector


class SlaveCell(PyUnit):
    def setup(self):
        if not self.physics_dt > 0:
            raise ParameterError("physics_dt", f"must be > 0, got {self.physics_dt}")
        if not np.all(self.q_max_G > self.q_min_G):
            raise ParameterError("q_max_G", "must exceed q_min_G for every joint")
        if not abs(self.start_tilt) < 0.5:
            raise ParameterError("start_tilt", f"must be in (-0.5, 0.5) rad, got {self.start_tilt}")
        limits = tuple(tuple(math.degrees(v) for v in row) for row in (self.q_min_G, self.q_max_G))
        config = dataclasses.replace(CellConfig(), physics_dt=self.physics_dt, gripper_joint_limits=limits,
                                     gripper_start_distance=self.start_distance,
                                     gripper_start_tilt=math.degrees(self.start_tilt))
        try:
            self._world = SlaveCellWorld(config)
        except CellSetupError as e:
            raise ParameterError("start_distance / start_tilt / q_min_G / q_max_G", str(e)) from None
        pose_O = pose_vector(self._world.T_world_object())   # welded: published once
        self.p_WO, self.q_WO = pose_O[:3], pose_O[3:]
        self._publish()

    def step(self, t, h):
        self._world.step(self.qd_G_cmd, self.qd_C_cmd, h)
        self._publish()

    def _publish(self):
        w = self._world
        self.q_G[:], self.qd_G[:], self.q_C[:], self.qd_C[:] = w.joint_states()   # written into the arrays
        pose_G, pose_C = w.pose_vectors()
        self.p_WG[:], self.q_WG[:] = pose_G[:3], pose_G[3:]
        self.p_WC[:], self.q_WC[:] = pose_C[:3], pose_C[3:]
        self.limit_G, self.limit_C = w.limit_active
