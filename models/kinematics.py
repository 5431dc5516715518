"""Arm kinematics through Pinocchio: frame placements and LOCAL frame Jacobians.

``jacobian_local`` is the J_G of eq. (10): ``[v_G; omega_G] = J_G q_dot`` with both velocities expressed in
the frame itself (rows [v; omega], Pinocchio's ``LOCAL``), i.e. the twist convention of (1)-(5).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from telecosim.models.viper850 import TOOL_FRAMES, URDF_PATH


class ArmKinematics:
    """Pinocchio model + data of one fixed-base arm, cached; results are for the last q asked about.

    All placements are in the arm base frame (the URDF root link, Pinocchio's universe).
    """

    def __init__(self, urdf_path=URDF_PATH, frame_names=TOOL_FRAMES):
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        self._frame_ids: dict[str, int] = {}
        for name in frame_names:
            self.frame_id(name)  # fail early on a typo
        self._q = None
        self._frames_placed = False

    @property
    def nq(self) -> int:
        return self.model.nq

    def frame_id(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is None:
            if not self.model.existFrame(frame):
                raise KeyError(f"no frame {frame!r} in the model")
            fid = self._frame_ids[frame] = self.model.getFrameId(frame)
        return fid

    def _update(self, q) -> None:
        """Joint placements and joint Jacobians at q; skipped if q is unchanged (a control step typically
        asks for a placement and a Jacobian at the same q)."""
        q = np.asarray(q, dtype=float)
        key = q.tolist()   # a copy; == compares like np.array_equal (NaN != NaN), ~10x cheaper
        if key == self._q:
            return
        pin.computeJointJacobians(self.model, self.data, q)  # also runs forward kinematics
        self._q = key
        self._frames_placed = False

    def placement(self, q, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """(R, p) of ``frame`` in the arm base frame at joint angles q [rad]."""
        self._update(q)
        if not self._frames_placed:        # the frame placements, once per q (a Jacobian does not need them)
            pin.updateFramePlacements(self.model, self.data)
            self._frames_placed = True
        oMf = self.data.oMf[self.frame_id(frame)]
        return oMf.rotation.copy(), oMf.translation.copy()

    def jacobian_local(self, q, frame: str) -> np.ndarray:
        """6x6 Jacobian with rows [v; omega] of ``frame``, both expressed in ``frame`` (Pinocchio LOCAL).
        Pinocchio's getFrameJacobian places the frame itself (oMi of its joint times the frame's placement)."""
        self._update(q)
        return pin.getFrameJacobian(self.model, self.data, self.frame_id(frame), pin.LOCAL)

    def joint_table(self, frame: str) -> tuple[list[str], list[int], np.ndarray, int, np.ndarray]:
        """What builds the same model elsewhere (models/native): per joint its type (Pinocchio's shortname),
        parent joint and placement in the parent ``[R row by row, p]`` (12 values), then ``frame``'s parent
        joint and placement in it (12 values). Universe (joint 0) excluded."""
        def flat(M) -> np.ndarray:
            return np.concatenate([M.rotation.ravel(), M.translation])
        joints = range(1, self.model.njoints)
        f = self.model.frames[self.frame_id(frame)]
        return ([self.model.joints[i].shortname() for i in joints], [int(self.model.parents[i]) for i in joints],
                np.array([flat(self.model.jointPlacements[i]) for i in joints]), int(f.parentJoint), flat(f.placement))
