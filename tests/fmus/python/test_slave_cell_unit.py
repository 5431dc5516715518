"""The SlaveCell unit's step called directly (no FMI): what it publishes is its DART world's state, bit for bit.

The unit reads its world's joint states and tool poses once per step, through the cheaper readers of
telecosim.models.cell, and writes them into its output arrays element by element; here every output is
compared with what the world's properties and poses.pose_vector of the tools' BodyNodes give, while the
commands drive the gripper into its (narrowed) limits and back, so the limit flags change both ways.
"""
import importlib.util
import sys

import numpy as np

from telecosim.fmus.spec import FMUS_DIR
from telecosim.models.cell import CellConfig, initial_state
from telecosim.models.poses import pose_vector


def slave_cell(**parameters):
    name = "_slave_cell_unit_test"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, FMUS_DIR / "robot_side" / "SlaveCell" / "unit.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module               # PyUnit finds unit.yaml next to the module's file
        spec.loader.exec_module(module)
    unit = sys.modules[name].SlaveCell(instance_name="SlaveCell")
    for key, value in parameters.items():
        setattr(unit, key, value)
    unit.setup()
    return unit


def test_outputs_are_the_world_state_bit_for_bit():
    q0 = initial_state(CellConfig()).q_G
    unit = slave_cell(q_min_G=q0 - 0.3, q_max_G=q0 + 0.3)      # the start needs 15 deg of margin
    w = unit._world
    rng = np.random.default_rng(4)
    flags = set()
    for k in range(400):
        if k % 40 == 0:                                        # held for 80 ms: into a limit and back
            cmd_G, cmd_C = rng.uniform(-6.0, 6.0, 6), rng.uniform(-0.5, 0.5, 6)
        unit.qd_G_cmd, unit.qd_C_cmd = cmd_G, cmd_C
        unit.step(k * 0.002, 0.002)
        G, C = pose_vector(w.T_world_gripper()), pose_vector(w.T_world_camera())
        for output, expected in (("q_G", w.q_G), ("qd_G", w.qd_G), ("q_C", w.q_C), ("qd_C", w.qd_C),
                                 ("p_WG", G[:3]), ("q_WG", G[3:]), ("p_WC", C[:3]), ("q_WC", C[3:])):
            assert getattr(unit, output).tobytes() == expected.tobytes(), (k, output)
        assert (unit.limit_G, unit.limit_C) == w.limit_active
        flags.add(unit.limit_G)
    assert flags == {True, False}
    O = pose_vector(w.T_world_object())
    assert unit.p_WO.tobytes() == O[:3].tobytes() and unit.q_WO.tobytes() == O[3:].tobytes()
