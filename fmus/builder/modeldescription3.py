"""modelDescription.xml (FMI 3.0 Co-Simulation) generated from a unit declaration.

The FMI 3.0 twin of :mod:`telecosim.fmus.builder.modeldescription`, from the same :class:`telecosim.fmus.spec.UnitSpec`:

* types: Real -> ``<Float64>``, Integer -> ``<Int32>``, Boolean -> ``<Boolean>`` (the C layer
  stores Integer as a C int, 32 bits on every platform the units are built for);
* vectors stay **scalar-expanded**: ``x_M[1]`` .. ``x_M[n]``, each its own variable with the
  value reference it has in the FMI 2.0 FMU (no ``<Dimension>`` arrays). Both FMUs of a unit
  then have the same names and value references, so a scenario, its connections, the SSP
  export and the recorder address either one the same way, and fmu3.c shares fmu.c's
  value-reference table unchanged;
* one extra variable, ``time`` (causality ``independent``, which FMI 3.0 requires), takes the
  value reference after the unit's own;
* ``<Output dependencies>`` / ``<InitialUnknown>`` as in 2.0, but FMI 3.0 names the inputs by
  value reference (2.0: by index in ModelVariables);
* no ``<SourceFiles>`` (gone in 3.0): the sources are described by
  ``sources/buildDescription.xml`` (:func:`build_description`).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

from telecosim.fmus.builder.modeldescription import AUTHOR, LICENSE, add_units_and_experiment, guid
from telecosim.fmus.spec import UnitSpec

FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
TIME_NAME = "time"

#: <CoSimulation> capabilities of the native FMI 3.0 layer (fmus/fmi_c/fmu3.c).
COSIM_ATTRIBUTES = {
    "canHandleVariableCommunicationStepSize": "true",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "hasEventMode": "false",
    "providesIntermediateUpdate": "false",
    "canReturnEarlyAfterIntermediateUpdate": "false",
}


def instantiation_token(spec: UnitSpec, version: str) -> str:
    """The FMI 3.0 instantiationToken: the 2.0 GUID scheme over ``<version>+fmi3``, so that the
    two binaries of a unit never accept each other's modelDescription."""
    return guid(spec, f"{version}+fmi3")


def time_value_reference(spec: UnitSpec) -> int:
    return len(spec.scalars)


def _fmt(value, type_: str) -> str:
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Real":
        return repr(float(value))
    return str(int(value))


def _variable(parent, s) -> None:
    attrs = {"name": s.name, "valueReference": str(s.vr), "description": s.description,
             "causality": s.causality, "variability": s.variability}
    if s.initial and s.causality != "input":
        attrs["initial"] = s.initial
    if s.unit is not None:
        attrs["unit"] = s.unit
    for key in ("min", "max"):
        if getattr(s, key) is not None:
            attrs[key] = _fmt(getattr(s, key), s.type)
    if s.start is not None:
        attrs["start"] = _fmt(s.start, s.type)
    ET.SubElement(parent, FMI3_TYPE[s.type], attrs)


def _output_dependencies(spec: UnitSpec, output) -> dict:
    """``dependencies`` of an output: the value references of the input scalars it follows within
    a step (``depends_on``); "" for Python units (outputs change in steps only); left out when
    the declaration says nothing (FMI: depends on every input)."""
    names = () if spec.kind == "python" else output.depends_on
    attrs = {"valueReference": str(output.vr)}
    if names is not None:
        deps = sorted(s.vr for s in spec.scalars if s.causality == "input" and s.base in names)
        attrs["dependencies"] = " ".join(map(str, deps))
    return attrs


def model_description3(spec: UnitSpec, version: str, generation_tool: str,
                       cosim_attributes: dict[str, str] | None = None) -> bytes:
    """The FMI 3.0 modelDescription.xml text of ``spec`` (Co-Simulation)."""
    scalars = spec.scalars
    if any(s.type not in FMI3_TYPE for s in scalars):
        raise ValueError(f"{spec.name}: FMI 3.0 export covers Real, Integer and Boolean variables")
    if any(s.name == TIME_NAME for s in scalars):
        raise ValueError(f"{spec.name}: a variable named '{TIME_NAME}' clashes with FMI 3.0's "
                         "independent variable")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": spec.name,
        "instantiationToken": instantiation_token(spec, version),
        "description": spec.description,
        "author": AUTHOR,
        "version": version,
        "license": LICENSE,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
    })
    cs = {"modelIdentifier": spec.name, **COSIM_ATTRIBUTES, **(cosim_attributes or {})}
    ET.SubElement(root, "CoSimulation", cs)

    used = sorted({s.unit for s in scalars if s.unit is not None} | {"s"})
    add_units_and_experiment(root, spec, used)

    variables = ET.SubElement(root, "ModelVariables")
    ET.SubElement(variables, "Float64", {
        "name": TIME_NAME, "valueReference": str(time_value_reference(spec)),
        "description": "simulation time", "causality": "independent", "variability": "continuous",
        "unit": "s"})
    for s in scalars:
        _variable(variables, s)

    structure = ET.SubElement(root, "ModelStructure")
    outputs = [s for s in scalars if s.causality == "output"]
    for s in outputs:
        ET.SubElement(structure, "Output", _output_dependencies(spec, s))
    for s in outputs:
        if s.initial != "exact":
            ET.SubElement(structure, "InitialUnknown", {"valueReference": str(s.vr)})

    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def build_description(spec: UnitSpec, source_files: tuple[str, ...]) -> bytes:
    """sources/buildDescription.xml (FMI 3.0): the C files to compile into the binary."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": spec.name})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in source_files:
        ET.SubElement(files, "SourceFile", {"name": name})
    ET.SubElement(config, "Library", {"name": "m"})
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
