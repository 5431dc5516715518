"""Fixtures for the Python-backed FMU chain: build units into tmp dirs, run them via fmpy."""
from __future__ import annotations

import importlib.util
import sys
import textwrap
from pathlib import Path

import pytest

from fmu_driver import FmuDriver
from telecosim.fmus.builder.python import build_python
from telecosim.fmus.spec import FMUS_DIR, load_spec

VERSION = "0.1.0-test"
PO_YAML = FMUS_DIR / "operator_side" / "PassivityObserver" / "unit.yaml"


Running = FmuDriver   # an extracted, instantiated FMU recording its log (tests/helpers/fmu_driver.py)


@pytest.fixture
def running():
    opened: list[Running] = []

    def open_(fmu_path, messages: list | None = None, **kwargs) -> Running:
        """``messages``: a list that receives the log messages even if instantiation fails."""
        kwargs.setdefault("instance_name", "inst")
        r = Running(fmu_path, messages=messages, **kwargs)
        opened.append(r)
        return r

    yield open_
    for r in opened:
        r.close()


@pytest.fixture(scope="session")
def po_spec():
    return load_spec(PO_YAML)


@pytest.fixture(scope="session")
def po_fmu(tmp_path_factory, po_spec) -> Path:
    return build_python(po_spec, tmp_path_factory.mktemp("po") / "PassivityObserver.fmu", VERSION)


def write_unit(root: Path, name: str, yaml_text: str, py_text: str) -> Path:
    """A test-only unit folder ``root/name`` with unit.yaml and unit.py; returns the yaml path."""
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "unit.yaml").write_text(textwrap.dedent(yaml_text), encoding="utf-8")
    (folder / "unit.py").write_text(textwrap.dedent(py_text), encoding="utf-8")
    return folder / "unit.yaml"


# --- the robot units called directly (no FMI): test_robot_unit_steps, test_native_controllers

def robot_unit_class(name: str) -> type:
    """The class of fmus/robot_side/<name>/unit.py, imported once (PyUnit finds unit.yaml next to its module)."""
    module_name = f"_robot_unit_{name}"
    if module_name not in sys.modules:
        spec = importlib.util.spec_from_file_location(module_name, FMUS_DIR / "robot_side" / name / "unit.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module
        spec.loader.exec_module(module)
    return getattr(sys.modules[module_name], name)


def start_estimates():
    """The true poses of the gripper and the object in the camera frame at the cell's start, and that state."""
    from telecosim.models.cell import CellConfig, initial_state
    from telecosim.models.poses import inverse, pose_vector
    cfg = CellConfig()
    st = initial_state(cfg)
    T_C_inv = inverse(st.T_world_C)
    G, O = pose_vector(T_C_inv @ st.T_world_G), pose_vector(T_C_inv @ cfg.T_world_object())
    return {"cam_p_G": G[:3], "cam_q_G": G[3:], "cam_p_O": O[:3], "cam_q_O": O[3:]}, st


def make_robot_unit(name: str, parameters: dict, inputs: dict):
    """A set-up robot unit with these parameters and first inputs."""
    unit = robot_unit_class(name)(instance_name=name)
    for key, value in {**parameters, **inputs}.items():
        setattr(unit, key, value)
    unit.setup()
    return unit
