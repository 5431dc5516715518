"""SSP 1.0 archives of a scenario's system, and scenarios read back from them.

``write_ssp`` packs a resolved scenario as a System Structure Package: a zip with
``SystemStructure.ssd`` and every FMU under ``resources/``. The SSD describes one
system whose components are the scenario's units (in the scenario's order, the
Gauss–Seidel order of our master), with

- connectors: the inputs and outputs used by the connections, typed and with units;
- connections: one per FMI scalar (``x_M[1]`` ...), from output to input;
- parameter bindings: the scenario's parameters and input start values of each
  unit, inline (``ssd:ParameterValues``) or as ``resources/<component>.ssv``;
  Operator scripts arrive there as the ``seg_*`` parameters they resolve to;
- an ``ssd:DefaultExperiment`` with the scenario's duration;
- an annotation (type ``org.telecosim.scenario``) with what SSP 1.0 has no element
  for: the per-unit communication steps, the base tick, the stepping order, the
  channels and the scripted inputs; and the scenario itself in ``resources/telecosim/``
  (its own text under its file name, and the files it extends: a scenario built in
  memory exports too).

What SSP cannot carry is listed in the report (and by ``telecosim export`` in its
README.txt): network channels (without ``network_fmus`` a channel connection
becomes a direct connection and its packet counter is not driven), scripted
inputs (not exported: the input keeps its start value), the per-unit rates and the
exchange order (annotation only; a generic master steps all units with one step
in its own order). With ``network_fmus`` every channel connection gets a
``NetworkChannel`` component inserted (``fmus/network/NetworkChannel``), parameterized
like the channel, stepped at the base tick right after its producer, its
``packet_count`` driving the connection's counter.

``scenario_from_ssp`` (orchestrator/fmi/ssp_read.py) goes the other way for our own master: it extracts an SSP
and writes a scenario YAML (units with the extracted FMUs, their steps from the
annotation or the FMUs' default experiments, the bound parameters and start values,
the connections) and loads it through the normal parser, so the system an SSP
describes can be run and compared with the scenario it came from.

Writing is in two steps: ``plan_system`` decides what the archive holds (a
``SystemPlan``: the components in stepping order, the connections, the channel
links, the FMUs and files to pack, what is not carried), then the SSD is written
from the plan and zipped.
"""
from __future__ import annotations

import io
import re
import tempfile
import xml.etree.ElementTree as ET
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from telecosim.errors import SspError
from telecosim.orchestrator.core.exchange import ExchangePlan
from telecosim.orchestrator.core.network import LOSS_KINDS, LOSS_PARAMETERS, ORDERS

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "tc": "urn:telecosim:ssp:1",
}
ANNOTATION_TYPE = "org.telecosim.scenario"
FMU_MIME = "application/x-fmu-sharedlibrary"
SSV_MIME = "application/x-ssp-parameter-set"
CHANNEL_UNIT = "NetworkChannel"
CHANNEL_CAPACITY = 8          # elements a NetworkChannel carries (in[1..8])
# The name of every component's parameter set. SSP 1.0 applies every binding whatever its set is named (the name
# is for presenting the set to a user); masters that apply one named set across the whole system (Ecos:
# `parameterSet`) then find all bindings under one name. "initialValues" is the name Ecos's and Vico's example
# SSPs use for the same purpose.
PARAMETER_SET = "initialValues"

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


EXCHANGE_TEXT = {   # how our master exchanges, for a tool that reproduces the run (unchanged for Gauss-Seidel)
    "gauss-seidel": "Gauss-Seidel in the order of the components below: each is fed, stepped, read",
    "jacobi": "Jacobi: every component due at a tick is fed the values held before it, then all are stepped",
}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(value, type_: str) -> str:
    if type_ == "Boolean":
        return "true" if value else "false"
    if type_ == "Integer":
        return str(int(value))
    if type_ == "String":
        return str(value)
    return repr(float(value))


def identifier(text: str) -> str:
    """`text` as an SSP (and C) identifier: non-word characters become `_`, never a leading digit."""
    name = re.sub(r"\W", "_", text)
    return name if name and not name[0].isdigit() else f"_{name}"


@dataclass
class _Component:
    name: str
    resource: str                 # "resources/X.fmu"
    md: object                    # fmpy ModelDescription
    values: dict                  # FMI name -> value
    step_ticks: int
    step: float
    rate: float | None = None
    role: str = "unit"            # unit | network
    link: str | None = None       # network: the orchestrator's link name
    connectors: dict = field(default_factory=dict)   # FMI name -> kind


@dataclass
class SspReport:
    """What ``write_ssp`` wrote, and what the SSP does not carry."""

    path: Path
    components: list
    resources: list
    connections: int
    network_components: list
    not_carried: list             # sentences for the README
    warnings: list


def variables_of(md) -> dict:
    """A model description's variables by name."""
    return {v.name: v for v in md.modelVariables}


def _unit_of(var):
    if var.unit is not None:
        return var.unit
    return var.declaredType.unit if getattr(var, "declaredType", None) is not None else None


def _base_units(md) -> dict:
    out = {}
    for u in md.unitDefinitions or []:
        b = u.baseUnit
        if b is None:
            out[u.name] = {}
            continue
        attrs = {k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(b, k)}
        if b.factor != 1.0:
            attrs["factor"] = b.factor
        if b.offset != 0.0:
            attrs["offset"] = b.offset
        out[u.name] = attrs
    return out


def channel_fmu_copy(channel_fmu: Path, units: list, unit_table: dict) -> bytes:
    """The NetworkChannel FMU with the units of in[i]/out[i] set to those of the signal
    it carries (metadata only: the binary, the GUID and the behaviour are unchanged),
    so that unit-checking masters accept the connections. ``units[i]`` is the unit of
    element i+1 (None: dimensionless '1'); ``unit_table`` gives BaseUnit attributes."""
    with zipfile.ZipFile(channel_fmu) as zf:
        entries = {i.filename: zf.read(i.filename) for i in zf.infolist() if not i.is_dir()}
    root = ET.fromstring(entries["modelDescription.xml"])
    wanted = {}
    for k, unit in enumerate(units):
        for base in ("in", "out"):
            wanted[f"{base}[{k + 1}]"] = unit or "1"
    for sv in root.iter("ScalarVariable"):
        unit = wanted.get(sv.get("name"))
        if unit is not None:
            sv.find("Real").set("unit", unit)
    defs = root.find("UnitDefinitions")
    have = {u.get("name") for u in defs.findall("Unit")}
    for unit in sorted(set(wanted.values()) - have):
        el = ET.SubElement(defs, "Unit", {"name": unit})
        ET.SubElement(el, "BaseUnit", {k: repr(v) if isinstance(v, float) else str(v)
                                       for k, v in unit_table.get(unit, {}).items()})
    units_sorted = sorted(defs.findall("Unit"), key=lambda u: u.get("name"))
    for u in list(defs):
        defs.remove(u)
    defs.extend(units_sorted)
    entries["modelDescription.xml"] = _xml_document(root)
    buf = io.BytesIO()
    _write_zip(buf, entries)
    return buf.getvalue()


def _write_zip(target, entries: dict) -> None:
    """Deterministic zip (sorted names, fixed dates; binaries executable), as fmus/builder/archive.py."""
    with zipfile.ZipFile(target, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, entries[name], compresslevel=9)


def _parameter_set(comp: _Component) -> ET.Element:
    """The component's values as an ssv:ParameterSet named PARAMETER_SET (bare names: the binding is the component's)."""
    variables = variables_of(comp.md)
    ps = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
    params = ET.SubElement(ps, _q("ssv", "Parameters"))
    for vname, value in comp.values.items():
        var = variables[vname]
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": vname})
        ET.SubElement(p, _q("ssv", var.type), {"value": _fmt(value, var.type)})
    return ps


def _xml_document(root: ET.Element) -> bytes:
    """``root`` indented, as a UTF-8 XML file."""
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _md_from_bytes(data: bytes):
    from fmpy import read_model_description
    with tempfile.TemporaryDirectory(prefix="telecosim-ssp-") as tmp:
        p = Path(tmp) / "x.fmu"
        p.write_bytes(data)
        return read_model_description(str(p), validate=False)


# --------------------------------------------------------------------------- planning

@dataclass
class _Link:
    """One channel connection of the scenario, and what the SSP makes of it."""

    channel: str
    source: str                   # the producer's port label
    target: str
    counter: str | None           # the consumer's packet counter (its label)
    component: str | None = None  # its NetworkChannel component; None: a direct connection


@dataclass
class SystemPlan:
    """The system an SSP of ``scenario`` describes, decided before any XML is written."""

    scenario: object
    network_fmus: bool = False
    channel_fmu: Path | None = None
    components: dict = field(default_factory=dict)    # name -> _Component
    sequence: list = field(default_factory=list)      # component names, in stepping order
    connections: list = field(default_factory=list)   # (start, connector, end, connector), one per scalar
    links: list = field(default_factory=list)         # _Link, one per channel connection
    entries: dict = field(default_factory=dict)       # zip entry -> bytes: the FMUs and the scenario's files
    unit_table: dict = field(default_factory=dict)    # unit name -> BaseUnit attributes
    not_carried: list = field(default_factory=list)   # sentences for the README
    warnings: list = field(default_factory=list)
    resource_of: dict = field(default_factory=dict)   # FMU file -> its resource

    def add_fmu(self, file) -> str:
        """The resource packing the FMU ``file`` (once, however many components use it)."""
        file = Path(file).resolve()
        if file not in self.resource_of:
            taken = set(self.resource_of.values())
            name, k = f"resources/{file.stem}.fmu", 1
            while name in taken:
                k += 1
                name = f"resources/{file.stem}_{k}.fmu"
            self.resource_of[file] = name
            self.entries[name] = file.read_bytes()
        return self.resource_of[file]

    def add(self, comp: _Component, after: str | None = None) -> None:
        """A component, stepped last or right after the component ``after``."""
        self.components[comp.name] = comp
        if after is None:
            self.sequence.append(comp.name)
        else:
            self.sequence.insert(self.sequence.index(after) + 1, comp.name)

    def connect(self, src_comp: str, src_name: str, dst_comp: str, dst_name: str) -> None:
        self.components[src_comp].connectors[src_name] = "output"
        self.components[dst_comp].connectors[dst_name] = "input"
        self.connections.append((src_comp, src_name, dst_comp, dst_name))

    def connect_ports(self, src, dst) -> None:
        """Output port ``src`` to input port ``dst`` directly, scalar by scalar."""
        for s, t in zip(src.scalars, dst.scalars):
            self.connect(src.unit, s.name, dst.unit, t.name)


def plan_system(scenario, fmu_sources: dict | None = None, *, network_fmus: bool = False,
                channel_fmu: Path | None = None) -> SystemPlan:
    """What the SSP of ``scenario`` holds (arguments as ``write_ssp``'s)."""
    plan = SystemPlan(scenario, network_fmus, channel_fmu)
    _plan_units(plan, dict(fmu_sources or {}))
    if network_fmus:
        _plan_channel_fmu(plan)
    links = ExchangePlan(scenario).connection_link
    for i, c in enumerate(scenario.connections):
        _plan_connection(plan, c, links.get(i))
    _plan_scripted_inputs(plan)
    plan.entries.update(_scenario_files(scenario))
    return plan


def _plan_units(plan: SystemPlan, fmu_sources: dict) -> None:
    """One component per unit, in the scenario's order, with its FMU, values and step."""
    scenario = plan.scenario
    for u in scenario.units.values():
        md = u.interface.md
        plan.unit_table.update(_base_units(md))
        raw = scenario.raw["units"][u.name]
        resource = plan.add_fmu(fmu_sources.get(u.name, u.fmu_path))
        values = {k: v for k, v in u.values.items() if k not in u.run_folder_parameters}
        for name in u.run_folder_parameters:
            if u.values.get(name):
                plan.not_carried.append(f"{u.name}.{name} = {u.values[name]!r}: a folder inside telecosim's run "
                                        f"folder; not exported (the unit writes no files)")
        plan.add(_Component(u.name, resource, md, values, u.step_ticks, u.step_ticks * scenario.base_step,
                            rate=float(raw["rate"]) if "rate" in raw else None))


def _plan_channel_fmu(plan: SystemPlan) -> None:
    from fmpy import read_model_description
    if plan.channel_fmu is None or not Path(plan.channel_fmu).is_file():
        raise SspError("network_fmus needs the built NetworkChannel.fmu (channel_fmu)")
    plan.unit_table.update(_base_units(read_model_description(str(plan.channel_fmu), validate=False)))


def _plan_connection(plan: SystemPlan, c, spec) -> None:
    """One connection of the scenario: direct; or over a channel, as a NetworkChannel
    component (with ``network_fmus``, if one can carry the signal) or a direct connection."""
    src, dst = c.source, c.target
    if c.channel is None:
        plan.connect_ports(src, dst)
        return
    link = _Link(c.channel, src.label, dst.label, c.counter.label if c.counter else None)
    plan.links.append(link)
    if plan.network_fmus and all(s.type == "Real" for s in src.scalars) and len(src.scalars) <= CHANNEL_CAPACITY:
        link.component = _plan_network_channel(plan, c, spec)
    else:
        _plan_direct_channel(plan, c)


def _channel_parameters(cfg) -> dict:
    """The NetworkChannel FMU's parameters that configure it as the channel ``cfg`` (every
    loss model's parameters, in the catalogue's order)."""
    return {"delay": cfg.delay, "jitter": cfg.jitter, "order": ORDERS[cfg.order],
            "loss_model": LOSS_KINDS[cfg.loss.model].code,
            **{p.name: getattr(cfg.loss, p.name) for p in LOSS_PARAMETERS}}


def _plan_network_channel(plan: SystemPlan, c, spec) -> str:
    """The channel connection ``c`` (its link ``spec``) through a NetworkChannel component; returns its name."""
    scenario, src, dst = plan.scenario, c.source, c.target
    name = identifier(f"net_{c.channel}_{dst.unit}_{dst.name}")
    while name in plan.components:
        name += "_"
    resource = f"resources/{name}.fmu"
    plan.entries[resource] = channel_fmu_copy(Path(plan.channel_fmu), [_unit_of(s) for s in src.scalars],
                                              plan.unit_table)
    order = {u.name: i for i, u in enumerate(scenario.units.values())}
    values = {
        **_channel_parameters(scenario.channels[c.channel]),
        "seed": (scenario.seed + zlib.crc32(spec.stream.encode())) % 2**31,   # seeded as the orchestrator seeds the link
        "size": len(src.scalars), "send_every": scenario.units[src.unit].step_ticks,
        # the consumer sees the channel's output of the previous tick when it is
        # stepped before the producer (and the channel, placed after the producer)
        "arrived_by_end": order[dst.unit] <= order[src.unit],
    }
    plan.add(_Component(name, resource, _md_from_bytes(plan.entries[resource]), values, 1, scenario.base_step,
                        role="network", link=spec.name), after=src.unit)
    for k, (s, t) in enumerate(zip(src.scalars, dst.scalars)):
        plan.connect(src.unit, s.name, name, f"in[{k + 1}]")
        plan.connect(name, f"out[{k + 1}]", dst.unit, t.name)
    if c.counter is not None:
        plan.connect(name, "packet_count", c.counter.unit, c.counter.scalars[0].name)
    return name


def _plan_direct_channel(plan: SystemPlan, c) -> None:
    """The channel connection ``c`` as a direct connection, and what is lost by that."""
    src, dst = c.source, c.target
    cfg = plan.scenario.channels[c.channel]
    if plan.network_fmus:
        plan.warnings.append(f"{src.label} -> {dst.label} over channel '{c.channel}': a NetworkChannel carries "
                             f"at most {CHANNEL_CAPACITY} Real elements; exported as a direct connection")
    plan.connect_ports(src, dst)
    lossy = cfg.delay > 0 or cfg.loss.model != "none"
    plan.not_carried.append(f"channel '{c.channel}' on {src.label} -> {dst.label}"
                            f"{f' (delay {cfg.delay} s, jitter {cfg.jitter} s, loss {cfg.loss.model})' if lossy else ''}"
                            f": exported as a direct connection")
    if c.counter is not None:
        plan.warnings.append(f"{c.counter.label}, the packet counter of {dst.label} over channel '{c.channel}', "
                             f"is not driven in the SSP: {dst.unit} never sees a new packet (use --network-fmus)")


def _plan_scripted_inputs(plan: SystemPlan) -> None:
    """Scripted inputs are not exported: say so."""
    scenario = plan.scenario
    raw_inputs = scenario.raw.get("inputs") or []
    for i, inp in enumerate(scenario.inputs):
        via = f" over channel '{inp.channel}'" if inp.channel else ""
        raw_signal = raw_inputs[i].get("signal") if i < len(raw_inputs) else None
        kind = raw_signal.get("type", "signal") if isinstance(raw_signal, dict) else "signal"
        plan.not_carried.append(f"scripted input {inp.target.label}{via} (a '{kind}' signal every {inp.rate} s): "
                                f"not exported, the input keeps its start value")
        if inp.counter is not None:
            plan.not_carried.append(f"its packet counter {inp.counter.label}: not driven")


def _scenario_files(scenario) -> dict:
    """resources/telecosim/<file> -> bytes: the files the scenario extends, as read, and its
    own text under its name (a file scenario's files end with the file itself: its text)."""
    own = Path(scenario.path)
    bases = list(scenario.files)
    if bases and Path(bases[-1]).resolve() == own.resolve():
        bases.pop()
    files = {f"resources/telecosim/{Path(f).name}": Path(f).read_bytes() for f in bases}
    files[f"resources/telecosim/{own.name}"] = scenario.text.encode("utf-8")
    return files


# --------------------------------------------------------------------------- writing

def write_ssp(scenario, path, fmu_sources: dict | None = None, *, network_fmus: bool = False,
              channel_fmu: Path | None = None, parameter_files: bool = False) -> SspReport:
    """Write the resolved ``scenario`` as the SSP ``path`` (see the module docstring).

    ``fmu_sources``: unit name -> .fmu file to pack (default: each unit's fmu_path);
    ``channel_fmu``: the built NetworkChannel.fmu (required with ``network_fmus``);
    ``parameter_files``: bindings as resources/<component>.ssv instead of inline.
    """
    path = Path(path)
    plan = plan_system(scenario, fmu_sources, network_fmus=network_fmus, channel_fmu=channel_fmu)
    ssd, ssv_files = _ssd_document(plan, parameter_files)
    entries = {**plan.entries, **ssv_files, "SystemStructure.ssd": ssd}
    _write_archive(path, entries)
    return SspReport(path, list(plan.sequence), sorted(r for r in entries if r.endswith(".fmu")),
                     len(plan.connections), [n for n in plan.sequence if plan.components[n].role == "network"],
                     plan.not_carried, plan.warnings)


def _ssd_document(plan: SystemPlan, parameter_files: bool) -> tuple[bytes, dict]:
    """SystemStructure.ssd, and the .ssv files it refers to (``parameter_files``)."""
    scenario = plan.scenario
    description = scenario.description or scenario.name
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": scenario.name, "generationTool": "telecosim orchestrator/fmi/ssp.py",
        "description": description})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": scenario.name, "description": description})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    ssv_files = {}
    for name in plan.sequence:
        ssv_files.update(_write_component(elements, plan.components[name], parameter_files))
    if plan.connections:
        cons = ET.SubElement(system, _q("ssd", "Connections"))
        for a, ac, b, bc in plan.connections:
            ET.SubElement(cons, _q("ssd", "Connection"), {"startElement": a, "startConnector": ac,
                                                          "endElement": b, "endConnector": bc})
    _write_annotation(system, plan)
    _write_units(root, plan)
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": repr(scenario.duration)})
    return _xml_document(root), ssv_files


def _write_component(elements: ET.Element, comp: _Component, parameter_files: bool) -> dict:
    """The component's element with its connectors and parameter bindings; returns its .ssv file, if any."""
    el = ET.SubElement(elements, _q("ssd", "Component"), {
        "name": comp.name, "type": FMU_MIME, "source": comp.resource, "implementation": "CoSimulation"})
    if comp.connectors:
        _write_connectors(el, comp)
    if comp.values:
        return _write_bindings(el, comp, parameter_files)
    return {}


def _write_connectors(el: ET.Element, comp: _Component) -> None:
    """The connectors used by the connections, typed and with units, in value-reference order."""
    variables = variables_of(comp.md)
    cons = ET.SubElement(el, _q("ssd", "Connectors"))
    for vname in sorted(comp.connectors, key=lambda n: variables[n].valueReference):
        var = variables[vname]
        con = ET.SubElement(cons, _q("ssd", "Connector"), {"name": vname, "kind": comp.connectors[vname]})
        attrs = {}
        if var.type == "Real" and _unit_of(var):
            attrs["unit"] = _unit_of(var)
        ET.SubElement(con, _q("ssc", var.type), attrs)


def _write_bindings(el: ET.Element, comp: _Component, parameter_files: bool) -> dict:
    """The component's values as one parameter binding: inline, or as resources/<component>.ssv
    (returned as {entry: bytes})."""
    bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
    ps = _parameter_set(comp)
    if parameter_files:
        source = f"resources/{comp.name}.ssv"
        ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"type": SSV_MIME, "source": source})
        return {source: _xml_document(ps)}
    b = ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"type": SSV_MIME})
    ET.SubElement(b, _q("ssd", "ParameterValues")).append(ps)
    return {}


def _channel_attributes(name: str, cfg) -> dict:
    """A tc:Channel's attributes: the channel, with every loss model's parameters."""
    return {"name": name, "delay": repr(cfg.delay), "jitter": repr(cfg.jitter), "order": cfg.order,
            "loss": cfg.loss.model, **{p.ssp: repr(getattr(cfg.loss, p.name)) for p in LOSS_PARAMETERS}}


def _write_annotation(system: ET.Element, plan: SystemPlan) -> None:
    """Our annotation: what SSP 1.0 has no element for (rates, order, channels, scripted inputs)."""
    scenario = plan.scenario
    annotations = ET.SubElement(system, _q("ssd", "Annotations"))
    ann = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": ANNOTATION_TYPE})
    tc = ET.SubElement(ann, _q("tc", "Scenario"), {
        "name": scenario.name, "duration": repr(scenario.duration), "baseStep": repr(scenario.base_step),
        "seed": str(scenario.seed), "source": f"resources/telecosim/{Path(scenario.path).name}",
        "exchange": EXCHANGE_TEXT[scenario.exchange],
        "networkFmus": "true" if plan.network_fmus else "false"})
    for name in plan.sequence:
        comp = plan.components[name]
        attrs = {"name": name, "stepTicks": str(comp.step_ticks), "step": repr(comp.step), "role": comp.role}
        if comp.rate is not None:
            attrs["rate"] = repr(comp.rate)
        if comp.link:
            attrs["link"] = comp.link
        ET.SubElement(tc, _q("tc", "Component"), attrs)
    for cname, cfg in scenario.channels.items():
        ET.SubElement(tc, _q("tc", "Channel"), _channel_attributes(cname, cfg))
    for link in plan.links:
        attrs = {"channel": link.channel, "from": link.source, "to": link.target,
                 "exportedAs": link.component or "direct connection"}
        if link.counter:
            attrs["counter"] = link.counter
        ET.SubElement(tc, _q("tc", "Link"), attrs)
    for inp in scenario.inputs:
        attrs = {"to": inp.target.label, "rate": repr(inp.rate), "exported": "false"}
        if inp.channel:
            attrs["channel"] = inp.channel
        if inp.counter:
            attrs["counter"] = inp.counter.label
        ET.SubElement(tc, _q("tc", "ScriptedInput"), attrs)


def _write_units(root: ET.Element, plan: SystemPlan) -> None:
    """ssd:Units: the units of the connectors, with their base units."""
    used = sorted({_unit_of(variables_of(plan.components[n].md)[v]) for n in plan.sequence
                   for v in plan.components[n].connectors} - {None})
    if not used:
        return
    units_el = ET.SubElement(root, _q("ssd", "Units"))
    for uname in used:
        u = ET.SubElement(units_el, _q("ssc", "Unit"), {"name": uname})
        ET.SubElement(u, _q("ssc", "BaseUnit"), {k: repr(v) if isinstance(v, float) else str(v)
                                                 for k, v in plan.unit_table.get(uname, {}).items()})


def _write_archive(path: Path, entries: dict) -> None:
    """The zip, written next to ``path`` and moved into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        _write_zip(f, entries)
    tmp.replace(path)
