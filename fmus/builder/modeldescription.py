"""modelDescription.xml (FMI 2.0 or 3.0 Co-Simulation) generated from a unit declaration.

One :class:`telecosim.fmus.spec.UnitSpec` gives both versions' descriptions; what FMI 3.0 writes
differently is the :class:`Fmi3Writer` over the :class:`Fmi2Writer`:

* types: Real -> ``<Float64>``, Integer -> ``<Int32>``, Boolean -> ``<Boolean>`` (the C layer
  stores Integer as a C int, 32 bits on every platform the units are built for), String ->
  ``<String>``; the type's attributes on the variable's element (2.0: a ``<ScalarVariable>``
  holding a type element), except a String's start: a ``<Start value="..."/>`` child (3.0 has no
  ``start`` attribute on ``<String>``: its start may be an array's several values);
* vectors stay **scalar-expanded** in both: ``x_M[1]`` .. ``x_M[n]``, each its own variable with
  the same value reference (no ``<Dimension>`` arrays). Both FMUs of a unit then have the same
  names and value references, so a scenario, its connections, the SSP export and the recorder
  address either one the same way, and fmu3.c shares fmu.c's value-reference table unchanged;
* FMI 3.0 has one extra variable, ``time`` (causality ``independent``, which it requires), with
  the value reference after the unit's own;
* ``<ModelStructure>`` names an output's inputs by value reference in 3.0 (2.0: by index in
  ModelVariables);
* the identity is ``guid`` in 2.0, ``instantiationToken`` in 3.0 (:func:`instantiation_token`);
* no ``<SourceFiles>`` in 3.0: the sources are described by ``sources/buildDescription.xml``
  (:func:`build_description`).
"""
from __future__ import annotations

import hashlib
import re
import xml.etree.ElementTree as ET

from telecosim.fmus.spec import UnitSpec, load_units

PROJECT = "telecosim"
AUTHOR = "telecosim developers"
LICENSE = "BSD-3-Clause"
TIME_NAME = "time"
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
#: the characters XML 1.0 has no way to write (not even escaped): the C0 controls but tab, LF, CR
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def _fmt(value, type_):
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Real":
        return repr(float(value))
    if type_ == "String":
        return str(value)   # ElementTree escapes it (& < > " and tab, LF, CR as character references)
    return str(int(value))


def guid(spec: UnitSpec, version: str) -> str:
    """Deterministic GUID: changes whenever the interface or version changes."""
    text = f"{spec.name}|{version}|" + "|".join(
        f"{s.name}:{s.vr}:{s.type}:{s.causality}:{s.start}:{s.unit}" for s in spec.scalars)
    h = hashlib.sha1(text.encode()).hexdigest()
    return "{%s-%s-%s-%s-%s}" % (h[:8], h[8:12], h[12:16], h[16:20], h[20:32])


def instantiation_token(spec: UnitSpec, version: str) -> str:
    """The FMI 3.0 instantiationToken: the 2.0 GUID scheme over ``<version>+fmi3``, so that the
    two binaries of a unit never accept each other's modelDescription."""
    return guid(spec, f"{version}+fmi3")


def time_value_reference(spec: UnitSpec) -> int:
    return len(spec.scalars)


def _variable_attributes(s) -> dict:
    attrs = {"name": s.name, "valueReference": str(s.vr), "description": s.description,
             "causality": s.causality, "variability": s.variability}
    if s.initial and s.causality != "input":
        attrs["initial"] = s.initial
    return attrs


def _type_attributes(s) -> dict:
    attrs = {}
    if s.unit is not None:
        attrs["unit"] = s.unit
    for key in ("min", "max"):
        if getattr(s, key) is not None:
            attrs[key] = _fmt(getattr(s, key), s.type)
    if s.start is not None:
        attrs["start"] = _fmt(s.start, s.type)
    return attrs


def _dependencies(spec: UnitSpec, output, reference: dict) -> dict:
    """``dependencies`` of an output: the input scalars it follows within a step, each by its
    ``reference`` (2.0: index in ModelVariables, 3.0: value reference).

    Python units compute their outputs in setup() and step() only (fmus/fmi_python/pyunit.py): a new input shows
    in an output only after a step, so none depends directly on an input (""). A native unit declares
    ``depends_on`` per output where its model_update_outputs feeds inputs through; without it, the
    attribute is left out, which FMI reads as "depends on every input" (safe, but masters then
    see algebraic loops)."""
    names = () if spec.kind == "python" else output.depends_on
    if names is None:
        return {}
    deps = sorted(reference[s.vr] for s in spec.scalars if s.causality == "input" and s.base in names)
    return {"dependencies": " ".join(map(str, deps))}


class Fmi2Writer:
    """The parts of modelDescription.xml that are FMI 2.0's."""

    version = "2.0"
    #: <CoSimulation> capabilities every unit of the project has, before a build's own
    cosim_base = {"canHandleVariableCommunicationStepSize": "true", "canNotUseMemoryManagementFunctions": "true"}

    def check(self, spec: UnitSpec) -> None:
        for s in spec.scalars:
            bad = _NOT_XML.search(str(s.start)) if s.type == "String" and s.start is not None else None
            if bad:
                raise ValueError(f"{spec.name}: variable {s.name}: start {s.start!r} holds {bad.group()!r}, "
                                 "a control character XML 1.0 cannot write (not even escaped)")

    def identity(self, spec: UnitSpec, version: str) -> dict:
        return {"guid": guid(spec, version)}

    def root_extra(self) -> dict:
        return {"numberOfEventIndicators": "0"}

    def source_files(self, cosim: ET.Element, names: tuple) -> None:
        if names:
            files = ET.SubElement(cosim, "SourceFiles")
            for name in names:
                ET.SubElement(files, "File", {"name": name})

    def units_used(self, spec: UnitSpec) -> list:
        return sorted({s.unit for s in spec.scalars if s.unit is not None})

    def variables(self, parent: ET.Element, spec: UnitSpec) -> None:
        for s in spec.scalars:
            sv = ET.SubElement(parent, "ScalarVariable", _variable_attributes(s))
            ET.SubElement(sv, s.type, _type_attributes(s))

    def structure(self, structure: ET.Element, spec: UnitSpec, outputs: list, calculated: list) -> None:
        index = {s.vr: i + 1 for i, s in enumerate(spec.scalars)}  # 1-based position in ModelVariables
        if outputs:
            out_el = ET.SubElement(structure, "Outputs")
            for s in outputs:
                ET.SubElement(out_el, "Unknown", {"index": str(index[s.vr]), **_dependencies(spec, s, index)})
        if calculated:
            init_el = ET.SubElement(structure, "InitialUnknowns")
            for s in calculated:
                ET.SubElement(init_el, "Unknown", {"index": str(index[s.vr])})


class Fmi3Writer(Fmi2Writer):
    """What FMI 3.0 writes differently (see the module's docstring)."""

    version = "3.0"
    cosim_base: dict = {}

    def check(self, spec):
        super().check(spec)
        if any(s.type not in FMI3_TYPE for s in spec.scalars):
            raise ValueError(f"{spec.name}: FMI 3.0 export covers {', '.join(FMI3_TYPE)} variables")
        if any(s.name == TIME_NAME for s in spec.scalars):
            raise ValueError(f"{spec.name}: a variable named '{TIME_NAME}' clashes with FMI 3.0's "
                             "independent variable")

    def identity(self, spec, version):
        return {"instantiationToken": instantiation_token(spec, version)}

    def root_extra(self):
        return {}

    def source_files(self, cosim, names):
        if names:
            raise ValueError("FMI 3.0 has no <SourceFiles>: describe the sources by build_description()")

    def units_used(self, spec):
        return sorted(set(super().units_used(spec)) | {"s"})

    def variables(self, parent, spec):
        ET.SubElement(parent, "Float64", {
            "name": TIME_NAME, "valueReference": str(time_value_reference(spec)),
            "description": "simulation time", "causality": "independent", "variability": "continuous",
            "unit": "s"})
        for s in spec.scalars:
            attrs = {**_variable_attributes(s), **_type_attributes(s)}
            start = attrs.pop("start", None) if s.type == "String" else None
            element = ET.SubElement(parent, FMI3_TYPE[s.type], attrs)
            if start is not None:
                ET.SubElement(element, "Start", {"value": start})

    def structure(self, structure, spec, outputs, calculated):
        by_vr = {s.vr: s.vr for s in spec.scalars}
        for s in outputs:
            ET.SubElement(structure, "Output", {"valueReference": str(s.vr), **_dependencies(spec, s, by_vr)})
        for s in calculated:
            ET.SubElement(structure, "InitialUnknown", {"valueReference": str(s.vr)})


WRITERS = {"2.0": Fmi2Writer(), "3.0": Fmi3Writer()}


def writer(fmi_version: str) -> Fmi2Writer:
    try:
        return WRITERS[fmi_version]
    except KeyError:
        raise ValueError(f"FMI version {fmi_version!r}: telecosim writes {' and '.join(WRITERS)}") from None


def add_units_and_experiment(root: ET.Element, spec: UnitSpec, used: list) -> None:
    """<UnitDefinitions> of the units ``used`` (SI base units) and <DefaultExperiment>."""
    table = load_units()
    defs = ET.SubElement(root, "UnitDefinitions")
    for name in used:
        unit = ET.SubElement(defs, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in table[name].items()})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": "0.0", "stopTime": repr(spec.default_stop), "stepSize": repr(spec.default_step)})


def model_description(spec: UnitSpec, version: str, generation_tool: str,
                      cosim_attributes: dict[str, str] | None = None, source_files: tuple = (),
                      fmi_version: str = "2.0") -> bytes:
    """The XML text. ``cosim_attributes`` extends <CoSimulation> (e.g. pythonfmu's flags, a C layer's
    capabilities); ``source_files`` (FMI 2.0): the C files in sources/ to compile (a source FMU:
    ``fmpy compile`` builds it)."""
    fmi = writer(fmi_version)
    fmi.check(spec)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": fmi.version,
        "modelName": spec.name,
        **fmi.identity(spec, version),
        "description": spec.description,
        "author": AUTHOR,
        "version": version,
        "license": LICENSE,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
        **fmi.root_extra(),
    })
    cosim = ET.SubElement(root, "CoSimulation",
                          {"modelIdentifier": spec.name, **fmi.cosim_base, **(cosim_attributes or {})})
    fmi.source_files(cosim, source_files)
    add_units_and_experiment(root, spec, fmi.units_used(spec))
    fmi.variables(ET.SubElement(root, "ModelVariables"), spec)
    outputs = [s for s in spec.scalars if s.causality == "output"]
    fmi.structure(ET.SubElement(root, "ModelStructure"), spec, outputs, [s for s in outputs if s.initial != "exact"])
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
