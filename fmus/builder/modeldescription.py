"""modelDescription.xml (FMI 2.0 Co-Simulation) generated from a unit declaration."""
from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET

from telecosim.fmus.spec import UnitSpec, load_units

PROJECT = "telecosim"
AUTHOR = "telecosim developers"
LICENSE = "BSD-3-Clause"


def _fmt(value, type_):
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Real":
        return repr(float(value))
    if type_ == "String":
        return str(value)
    return str(int(value))


def _output_unknown(spec: UnitSpec, output, index: dict) -> dict:
    """<Unknown> of an output with its ``dependencies``: the input scalars it follows within a step.

    Python units compute their outputs in setup() and step() only (fmus/fmi_python/pyunit.py): a new input shows
    in an output only after a step, so none depends directly on an input (""). A native unit declares
    ``depends_on`` per output where its model_update_outputs feeds inputs through; without it, the
    attribute is left out, which FMI 2.0 reads as "depends on every input" (safe, but masters then
    see algebraic loops)."""
    attrs = {"index": str(index[output.vr])}
    names = () if spec.kind == "python" else output.depends_on
    if names is not None:
        deps = sorted(index[s.vr] for s in spec.scalars if s.causality == "input" and s.base in names)
        attrs["dependencies"] = " ".join(map(str, deps))
    return attrs


def guid(spec: UnitSpec, version: str) -> str:
    """Deterministic GUID: changes whenever the interface or version changes."""
    text = f"{spec.name}|{version}|" + "|".join(
        f"{s.name}:{s.vr}:{s.type}:{s.causality}:{s.start}:{s.unit}" for s in spec.scalars)
    h = hashlib.sha1(text.encode()).hexdigest()
    return "{%s-%s-%s-%s-%s}" % (h[:8], h[8:12], h[12:16], h[16:20], h[20:32])


def add_units_and_experiment(root: ET.Element, spec: UnitSpec, used: list) -> None:
    """<UnitDefinitions> of the units ``used`` (SI base units) and <DefaultExperiment>: the same in FMI 2.0
    and 3.0 (fmus/builder/modeldescription3.py calls it too)."""
    table = load_units()
    defs = ET.SubElement(root, "UnitDefinitions")
    for name in used:
        unit = ET.SubElement(defs, "Unit", {"name": name})
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in table[name].items()})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": "0.0", "stopTime": repr(spec.default_stop), "stepSize": repr(spec.default_step)})


def model_description(spec: UnitSpec, version: str, generation_tool: str,
                      cosim_attributes: dict[str, str] | None = None, source_files: tuple = ()) -> bytes:
    """The XML text. ``cosim_attributes`` extends <CoSimulation> (e.g. pythonfmu's flags);
    ``source_files``: the C files in sources/ to compile (a source FMU: ``fmpy compile`` builds it)."""
    scalars = spec.scalars
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.name,
        "guid": guid(spec, version),
        "description": spec.description,
        "author": AUTHOR,
        "version": version,
        "license": LICENSE,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    cs = {"modelIdentifier": spec.name, "canHandleVariableCommunicationStepSize": "true",
          "canNotUseMemoryManagementFunctions": "true"}
    cs.update(cosim_attributes or {})
    cosim = ET.SubElement(root, "CoSimulation", cs)
    if source_files:
        files = ET.SubElement(cosim, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})

    used = sorted({s.unit for s in scalars if s.unit is not None})
    add_units_and_experiment(root, spec, used)

    variables = ET.SubElement(root, "ModelVariables")
    for s in scalars:
        attrs = {"name": s.name, "valueReference": str(s.vr), "description": s.description,
                 "causality": s.causality, "variability": s.variability}
        if s.initial and s.causality != "input":
            attrs["initial"] = s.initial
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        type_attrs = {}
        if s.unit is not None:
            type_attrs["unit"] = s.unit
        for key in ("min", "max"):
            if getattr(s, key) is not None:
                type_attrs[key] = _fmt(getattr(s, key), s.type)
        if s.start is not None:
            type_attrs["start"] = _fmt(s.start, s.type)
        ET.SubElement(sv, s.type, type_attrs)

    structure = ET.SubElement(root, "ModelStructure")
    index = {s.vr: i + 1 for i, s in enumerate(scalars)}  # 1-based position in ModelVariables
    outputs = [s for s in scalars if s.causality == "output"]
    if outputs:
        out_el = ET.SubElement(structure, "Outputs")
        for s in outputs:
            ET.SubElement(out_el, "Unknown", _output_unknown(spec, s, index))
    initial_unknowns = [s for s in scalars if s.causality == "output" and s.initial != "exact"]
    if initial_unknowns:
        init_el = ET.SubElement(structure, "InitialUnknowns")
        for s in initial_unknowns:
            ET.SubElement(init_el, "Unknown", {"index": str(index[s.vr])})

    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
