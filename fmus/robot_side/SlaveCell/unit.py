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
        q_G, qd_G, q_C, qd_C = w.joint_states()
        self.q_G[...] = q_G           # into the unit's arrays (the FMI getters are bound to them)
        self.qd_G[...] = qd_G
        self.q_C[...] = q_C
        self.qd_C[...] = qd_C
        G, C = w.pose_values()        # 7 floats each, set one by one (cheaper than from slices)
        p, o = self.p_WG, self.q_WG
        p[0], p[1], p[2], o[0], o[1], o[2], o[3] = G
        p, o = self.p_WC, self.q_WC
        p[0], p[1], p[2], o[0], o[1], o[2], o[3] = C
        limit = w.limit_active
        if limit != (self.limit_G, self.limit_C):
            self.limit_G, self.limit_C = limit
