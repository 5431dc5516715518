"""VirtualWall through the FMI C interface: f[axis] = -max(0, K_w p + B_w dp/dt) while p = x[axis] - x_w > 0."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_driver import FmuDriver
from telecosim.fmus.builder import build_unit
from telecosim.fmus.spec import project_spec

H = 0.001


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_unit(project_spec("VirtualWall"), tmp_path_factory.mktemp("VirtualWall")).path


@pytest.fixture
def unit(fmu):
    driver = FmuDriver(fmu, instance_name="VirtualWall_test")
    yield driver
    driver.close()


def steps(unit, positions, t0=0.0):
    """Step once per received position (held over the step); the force after each step."""
    out = []
    for k, x in enumerate(positions):
        unit.set(x=list(x))
        unit.step(t0 + k * H, H)
        out.append(unit.get("f").copy())
    return np.array(out)


def test_free_space_gives_no_force(unit):
    unit.initialize(K_w=500.0, x_w=0.02, axis=2)
    f = steps(unit, [[0.5, 0.019, -0.3, 0.1], [0.0, 0.02, 0.0, 0.0]])
    assert np.all(f == 0.0) and unit["penetration"] == 0.0


def test_the_spring_pushes_back_on_its_axis_only(unit):
    unit.initialize(K_w=500.0, x_w=0.02, axis=2)
    f = steps(unit, [[0.04, 0.03, 0.04, 0.04]])
    assert f[-1].tolist() == pytest.approx([0.0, -500.0 * 0.01, 0.0, 0.0], abs=1e-12)
    assert unit["penetration"] == pytest.approx(0.01, abs=1e-15)


def test_the_damper_acts_on_the_backward_difference(unit):
    """x = x_w + v t on axis 1: f = -(K p + B v) from the second step, -K p on the first (no previous sample)."""
    K, B, x_w, v = 300.0, 4.0, 0.01, 0.05
    unit.initialize(K_w=K, B_w=B, x_w=x_w, axis=1)
    p = v * H * np.arange(1, 6)
    f = steps(unit, [[x_w + pk, 0, 0, 0] for pk in p])[:, 0]
    assert f[0] == pytest.approx(-K * p[0], rel=1e-12)
    assert f[1:] == pytest.approx(-(K * p[1:] + B * v), rel=1e-9)


def test_the_wall_never_pulls(unit):
    """A fast retreat inside the wall: K p + B dp/dt < 0, so the force is 0, not an attraction."""
    unit.initialize(K_w=100.0, B_w=10.0, x_w=0.0, axis=1)
    f = steps(unit, [[0.01, 0, 0, 0], [0.001, 0, 0, 0]])[:, 0]     # dp/dt = -9 m/s: 100*0.001 - 90 < 0
    assert f[0] == pytest.approx(-1.0) and f[1] == 0.0


@pytest.mark.parametrize("params, name", [({"K_w": -1.0}, "K_w"), ({"B_w": -0.1}, "B_w"), ({"axis": 5}, "axis")])
def test_a_bad_parameter_is_refused_by_name(fmu, params, name):
    unit = FmuDriver(fmu, instance_name="VirtualWall_bad")
    try:
        with pytest.raises(FMICallException):
            unit.initialize(**params)
        assert any(name in message for message in unit.errors()), unit.errors()
    finally:
        unit.close()
