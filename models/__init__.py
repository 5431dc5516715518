"""The maths layer: robot model and the shared-control equations of Abi-Farraj et al. (IROS 2016).

Submodules (imported explicitly, so that ``import models`` stays cheap):

- :mod:`models.viper850` -- Adept Viper S850 DH table, limits, reference DH forward kinematics and the
  URDF generator (``python -m models.viper850`` rewrites ``models/viper850.urdf``).
- :mod:`models.kinematics` -- :class:`~models.kinematics.ArmKinematics`, Pinocchio frame placements and
  LOCAL frame Jacobians.
- :mod:`models.shared_control` -- eqs. (2)-(6) and (10) of the paper plus the joint-limit cost of Sect. IV,
  as plain numpy functions.
"""

__all__ = ["viper850", "kinematics", "shared_control"]
