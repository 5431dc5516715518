"""The maths layer: robot model, vision and the shared-control equations of Abi-Farraj et al. (IROS 2016).

Each piece of maths is here once; the FMUs in fmus/ are thin adapters over it. Submodules (imported
explicitly, so that ``import models`` stays cheap):

- :mod:`telecosim.models.viper850` -- Adept Viper S850 DH table, limits, reference DH forward kinematics and the
  URDF generator (``python -m telecosim.models.viper850`` rewrites ``models/viper850.urdf``).
- :mod:`telecosim.models.kinematics` -- :class:`~telecosim.models.kinematics.ArmKinematics`, Pinocchio frame placements and
  LOCAL frame Jacobians.
- :mod:`telecosim.models.poses` -- quaternions, rotation matrices, homogeneous transforms, point transforms, pose errors.
- :mod:`telecosim.models.camera` -- the pinhole camera: intrinsics, projection to pixels and normalized coordinates,
  back-projection.
- :mod:`telecosim.models.markers` -- the ArUco markers: dictionary, ids, sizes and their layouts on gripper and object.
- :mod:`telecosim.models.shared_control` -- eqs. (2)-(6) and (10) of the paper plus the joint-limit cost of Sect. IV,
  as plain numpy functions.
- :mod:`telecosim.models.passivity_observer` -- the Hannaford-Ryu time-domain passivity observer.
- :mod:`telecosim.models.cell` -- the slave-side robot cell in DART.
- :mod:`telecosim.models.vision`, :mod:`telecosim.models.render`, :mod:`telecosim.models.marker_detection` -- marker-based pose measurement
  from projected corners or from rendered images.
"""

__all__ = ["viper850", "kinematics", "poses", "camera", "markers", "shared_control", "passivity_observer", "cell",
           "vision", "render", "marker_detection"]
