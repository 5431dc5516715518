"""models/native: the controllers' per-step maths in C++ against the Python equations (models/shared_control).

The Jacobian is Pinocchio's own compiled algorithm on a model built from ArmKinematics' joint placements: bit for
bit. The damped inverse is computed otherwise (LU away from singularities, Eigen's SVD near them): within
``native.TOLERANCE`` of the LAPACK path, and checked on its own equations (J qd = twist; the damping's bound).
The library is the one ``telecosim build`` made (the conftest's project_fmus fixture builds it).
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from telecosim.models import native, shared_control as sc
from telecosim.models.kinematics import ArmKinematics

FRAMES = ("gripper_tcp", "camera_optical")


@pytest.fixture(scope="module")
def kinematics(project_fmus):
    return ArmKinematics()


def configurations(n: int, seed: int = 0) -> np.ndarray:
    """Random joint angles; every other one with the wrist (joint 5) near or at its singularity (q5 = 0)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-3.0, 3.0, (n, 6))
    q[1::2, 4] = rng.choice([0.0, 1e-9, 1e-6, 1e-4, 5e-3, 2e-2, -3e-2], n // 2)
    return q


@pytest.mark.parametrize("frame", FRAMES)
def test_the_jacobian_is_pinocchio_s_bit_for_bit(kinematics, frame):
    arm = native.NativeArm(kinematics, frame, sc.MU_MAX, sc.SINGULAR_EPS)
    for q in configurations(400):
        assert arm.jacobian_local(q).tobytes() == kinematics.jacobian_local(q, frame).tobytes(), q


@pytest.mark.parametrize("frame", FRAMES)
def test_joint_velocities_agree_with_the_python_damped_inverse(kinematics, frame):
    arm = native.NativeArm(kinematics, frame, sc.MU_MAX, sc.SINGULAR_EPS)
    rng = np.random.default_rng(1)
    damped = 0
    for q in configurations(600):
        twist = rng.normal(0.0, 1.0, 6)
        J = kinematics.jacobian_local(q, frame)
        damped += np.linalg.svd(J, compute_uv=False)[-1] < sc.SINGULAR_EPS
        assert np.abs(arm.joint_velocities(q, twist) - sc.joint_velocities(J, twist)).max() <= native.TOLERANCE, q
    assert damped > 150          # the damped branch is exercised, not only J^-1


@pytest.mark.parametrize("frame", FRAMES)
def test_the_damped_inverse_inverts_away_from_singularities_and_is_bounded_near_them(kinematics, frame):
    """J qd = twist where sigma_min >= eps; |qd| <= |twist| / eps everywhere (the damping's bound, MU_MAX = eps);
    at an exact singularity qd has no component along the lost direction (V's last column)."""
    arm = native.NativeArm(kinematics, frame, sc.MU_MAX, sc.SINGULAR_EPS)
    rng = np.random.default_rng(2)
    for q in configurations(300, seed=3):
        twist = rng.normal(0.0, 1.0, 6)
        J = kinematics.jacobian_local(q, frame)
        _, sigma, Vt = np.linalg.svd(J)
        qd = arm.joint_velocities(q, twist)
        assert np.linalg.norm(qd) <= np.linalg.norm(twist) / sc.SINGULAR_EPS * (1 + 1e-12)
        if sigma[-1] >= sc.SINGULAR_EPS:
            assert np.allclose(J @ qd, twist, rtol=0, atol=1e-11)
        elif sigma[-1] < 1e-12:
            assert abs(Vt[-1] @ qd) < 1e-8


def test_a_library_built_from_another_source_is_refused(project_fmus, monkeypatch):
    native.library.cache_clear()
    monkeypatch.setattr(native, "source_digest", lambda: "0" * 64)
    try:
        with pytest.raises(native.NativeMathsUnavailable, match="stale"):
            native.library()
    finally:
        native.library.cache_clear()


def test_a_missing_library_says_how_to_build_it(project_fmus, monkeypatch, tmp_path):
    native.library.cache_clear()
    monkeypatch.setattr(native, "candidates", lambda: [tmp_path / native.LIBRARY])
    try:
        with pytest.raises(native.NativeMathsUnavailable, match="telecosim build"):
            native.library()
    finally:
        native.library.cache_clear()


@pytest.mark.slow           # a compile of ~20-50 s
def test_the_library_build_is_deterministic_and_incremental(project_fmus, monkeypatch, tmp_path):
    """Built afresh in another build folder: the same bytes as the project's; asked again, not rebuilt."""
    from telecosim.fmus.builder import native_maths
    ours = native_maths.current_library().read_bytes()
    monkeypatch.setenv("TELECOSIM_BUILD_DIR", str(tmp_path))
    lib = native_maths.current_library()
    assert lib.parent == tmp_path / "native" and lib.read_bytes() == ours
    mtime = os.stat(lib).st_mtime_ns
    assert native_maths.current_library() == lib and os.stat(lib).st_mtime_ns == mtime
