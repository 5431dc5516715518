"""PyUnit's planned get/set (fmus/fmi_python/pyunit.py): whole slices per call, the same values as scalar by scalar."""
import numpy as np

from telecosim.fmus.operator_side.PassivityObserver.unit import PassivityObserver

# force[0..3] = vr 0..3, velocity[0..3] = vr 4..7, tolerance (a scalar parameter) = vr 8, outputs after
ORDERS = {
    "in order": [0, 1, 2, 3, 4, 5, 6, 7],
    "reversed": [7, 6, 5, 4, 3, 2, 1, 0],
    "gaps and repeats": [0, 2, 3, 3, 5, 1, 4],
    "two arrays in one run": [2, 3, 4, 5],
    "with a scalar": [3, 8, 4, 0],
}


def fresh(values=None):
    u = PassivityObserver()
    u.force = [1.5, -2.25, 3.0, 1e-300]
    u.velocity = [np.pi, -0.0, 7.0, -1e300]
    return u


def scalar_by_scalar_get(u, vrs):
    get = u.__dict__["_pyunit_getters"]["Real"]
    return [get[vr]() for vr in vrs]


def test_a_planned_get_returns_what_the_scalar_getters_return():
    u = fresh()
    for name, vrs in ORDERS.items():
        got = u.get_real(vrs)
        assert got == scalar_by_scalar_get(u, vrs), name
        assert [type(v) for v in got] == [float] * len(vrs), name
        assert u.get_real(vrs) == got, f"{name}: the cached plan"


def test_a_planned_set_leaves_what_the_scalar_setters_leave():
    for name, vrs in ORDERS.items():
        values = [float(k) * 0.1 - 0.35 for k in range(len(vrs))]
        planned, reference = fresh(), fresh()
        planned.set_real(vrs, values)
        put = reference.__dict__["_pyunit_setters"]["Real"]
        for vr, value in zip(vrs, values):
            put[vr](value)
        for var in ("force", "velocity"):
            assert getattr(planned, var).tobytes() == getattr(reference, var).tobytes(), (name, var)
        assert planned.tolerance == reference.tolerance and type(planned.tolerance) is float


def test_after_initialization_only_inputs_are_set_and_the_error_names_the_variable():
    u = fresh()
    u.exit_initialization_mode()
    u.set_real([0, 1], [4.0, 5.0])
    assert list(u.force[:2]) == [4.0, 5.0]
    u.set_real([0, 8], [9.0, 1.0])              # the tolerance is a parameter: refused, as before
    assert any("'tolerance' is a fixed parameter" in message.msg for message in u.log_queue)
    assert u.get_real([99]) == [0.0]            # an unknown value reference
    assert any("valueReference 99 does not exist" in message.msg for message in u.log_queue)
