"""``telecosim new unit NAME --native|--python``: the skeleton of a unit that builds, validates and passes its
generated test at once (docs/extending.md, "A unit").

The skeleton is a first-order lag ``y' = (u - y) / tau`` (exact discretization): a parameter with a checked
range, an input and an output, so that each file shows the one thing it is for. It writes

- ``fmus/<role>/<Name>/unit.yaml`` (the declaration),
- ``fmus/<role>/<Name>/model.c`` (native) or ``unit.py`` (Python),
- ``tests/fmus/<native|python>/test_<name>.py``: the unit built and driven through the FMI C interface.

Nothing is written when the name is not a C identifier or a unit or test of that name exists (ScaffoldError).
``telecosim new channel-model``: scaffold_channel.py.
"""
from __future__ import annotations

import keyword
import re
from pathlib import Path

from telecosim import paths
from telecosim.errors import BadInput
from telecosim.fmus.spec import ROLES

#: a unit's name is its model identifier: a C identifier (the FMU's symbols) and a Python class name
NAME_RULE = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: the folder of each kind's FMI C-interface tests
TEST_FOLDERS = {"native": "native", "python": "python"}


class ScaffoldError(BadInput):
    """A name the scaffold refuses (exit 2): not an identifier, or taken."""


def snake(name: str) -> str:
    """``GainStage`` -> ``gain_stage`` (the generated test's file name)."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def check_name(name: str, kind: str, role: str, root: Path) -> None:
    """Refuse a bad identifier, an unknown role or a name already taken by a unit or a test file."""
    if not NAME_RULE.match(name) or keyword.iskeyword(name):
        raise ScaffoldError(f"unit name {name!r}: expected an identifier of ASCII letters, digits and '_', "
                            "starting with a letter (it is the FMU's model identifier and C prefix)")
    if role not in ROLES:
        raise ScaffoldError(f"--role {role!r}: expected one of {', '.join(ROLES)}")
    taken = [p for r in ROLES for p in sorted((root / "fmus" / r).glob("*/unit.yaml"))
             if p.parent.name.lower() == name.lower()]    # case too: FMU files on a case-blind disk
    if taken:
        raise ScaffoldError(f"unit name {name!r}: taken by {taken[0]}")
    test = test_path(name, kind, root)
    if test.exists():
        raise ScaffoldError(f"unit name {name!r}: its test {test} exists")


def test_path(name: str, kind: str, root: Path) -> Path:
    return root / "tests" / "fmus" / TEST_FOLDERS[kind] / f"test_{snake(name)}.py"


def unit_files(name: str, kind: str, role: str, root: Path) -> dict[Path, str]:
    """The skeleton's files (path -> text), nothing written."""
    folder = root / "fmus" / role / name
    adapter = ("model.c", MODEL_C) if kind == "native" else ("unit.py", UNIT_PY)
    return {folder / "unit.yaml": UNIT_YAML.format(name=name, kind=kind),
            folder / adapter[0]: adapter[1].format(name=name),
            test_path(name, kind, root): TEST_PY.format(name=name, kind=kind)}


def new_unit(name: str, kind: str, role: str = "robot_side", root: Path | None = None) -> list[Path]:
    """Write the skeleton of unit ``name`` of ``kind`` ("native" or "python") under ``role``; returns the files
    (the test last). ``root``: the checkout (default: the one this telecosim runs from)."""
    root = Path(root) if root is not None else checkout()
    check_name(name, kind, role, root)
    return write_files(unit_files(name, kind, role, root))


def write_files(files: dict[Path, str]) -> list[Path]:
    """Write a scaffold's files (path -> text, all computed and checked before: none or all are written);
    returns their paths in order."""
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return list(files)


def checkout() -> Path:
    """The checkout telecosim runs from, which the scaffolds write into."""
    root = paths.checkout_root()
    if root is None:
        raise ScaffoldError("telecosim new writes into a checkout of the repository (git clone; pip install -e .): "
                            "this telecosim is an installed package")
    return root


UNIT_YAML = """\
name: {name}
kind: {kind}
description: First-order lag y' = (u - y) / tau (a skeleton from telecosim new; say what the unit is).
default_step: 0.001
default_stop: 1.0
variables:
  - {{name: tau, type: Real, causality: parameter, start: 0.05, unit: s, min: 1.0e-9, description: time constant (> 0)}}
  - {{name: u, type: Real, causality: input, start: 0.0, unit: "1", description: the input}}
  - {{name: y, type: Real, causality: output, start: 0.0, unit: "1", description: the lagged input}}
"""

MODEL_C = """\
/* {name}: first-order lag y' = (u - y) / tau, discretized exactly for the input held over the step.
 * The hooks are those of fmus/fmi_c/fmu.h; the Variables struct is generated from unit.yaml. */
#include <math.h>
#include "fmu.h"

const size_t model_state_size = 1;   /* y, the state, lives in the Variables (kept by FMU states) */

fmi2Status model_initialize(ModelInstance *inst)
{{
    if (!fmu_check(inst, inst->v.tau > 0, "parameter tau = %g must be > 0", inst->v.tau))
        return fmi2Error;
    return fmi2OK;
}}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{{
    Variables *v = &inst->v;
    (void)t;
    v->y = v->u + (v->y - v->u) * exp(-h / v->tau);
    return fmi2OK;
}}

void model_update_outputs(ModelInstance *inst)
{{
    (void)inst;   /* y does not feed through from u: nothing to refresh between steps */
}}
"""

UNIT_PY = """\
\"\"\"{name}: first-order lag y' = (u - y) / tau, discretized exactly for the input held over the step.
The maths of a real unit goes to telecosim.models (docs/extending.md, "A unit", step 1), imported here.\"\"\"
from __future__ import annotations

import math

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit


class {name}(PyUnit):
    def setup(self):
        if not self.tau > 0:
            raise ParameterError("tau", f"must be > 0, got {{self.tau}}")

    def step(self, t, h):
        self.y = self.u + (self.y - self.u) * math.exp(-h / self.tau)
"""

TEST_PY = """\
\"\"\"{name} through the FMI C interface (generated by telecosim new; grow it with the unit).\"\"\"
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from fmu_driver import FmuDriver
from telecosim.fmus.builder import build_unit
from telecosim.fmus.spec import project_spec


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_unit(project_spec("{name}"), tmp_path_factory.mktemp("{name}")).path


@pytest.fixture
def unit(fmu):
    driver = FmuDriver(fmu, instance_name="{name}_test")
    yield driver
    driver.close()


def test_the_step_response_is_exact(unit):
    tau, h = 0.05, 0.001
    unit.initialize(tau=tau)
    unit.set(u=1.0)
    for k in range(100):
        unit.step(k * h, h)
    assert unit["y"] == pytest.approx(1 - math.exp(-100 * h / tau), rel=1e-12)


def test_a_bad_parameter_is_refused_by_name(unit):
    with pytest.raises(FMICallException):
        unit.initialize(tau=0.0)             # exitInitializationMode fails
    assert any("tau" in message for message in unit.errors()), unit.errors()
"""
