"""Pass 2 of scenario validation: the scenario against its units' model descriptions.

Each named FMU's modelDescription.xml is read (a zip entry; no code runs) and every
connection, channel, scripted input, recorded signal, plot, parameter and start value
is checked against its variables' causality, type and unit. Pass 1 is
``telecosim.orchestrator.core.scenario.parse_scenario``.
"""
from __future__ import annotations

import math
import re
import zlib
from pathlib import Path

from telecosim.errors import BadInput
from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.fmi import types as fmi_types
from telecosim.orchestrator.core.scenario import ELEMENT, Connection, Port, PlotPanel, Scenario, ScriptedInput, to_ticks
from telecosim.orchestrator.core.waveforms import parse_signal
from telecosim.orchestrator.core.yamlsource import (Mapping, ScenarioError, check_fields, field_error, finite_number,
                                                    is_file, mapping_field, number_field, sequence_field)

PLOT_KINDS = ("lines", "stack", "image_plane", "passivity")
PLOT_FORMATS = (".png", ".svg", ".pdf")
PLOT_FILE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,95}(\.png|\.svg|\.pdf)")   # no folders: stays in the run folder
RUN_FOLDER_PATH = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]{0,199}")
# The analyses a summary may name and what each reads, checked before the run (the analyses themselves,
# keyed alike: orchestrator/post/analysis.py ANALYSES): a list of signals in this order, or a mapping that has
# at least these keys (signals by role, and required options).
ANALYSIS_SIGNATURES = {
    "passivity": ("work_human", "kinetic_energy", "spring_energy", "layer_energy"),
    "pspm": ("y", "y_bar", "scale", "reservoir_energy"),
    "shared_control": frozenset({"q_WG", "p_WG", "p_WO", "true_cam_p_G", "true_cam_p_O", "x_d", "f", "H", "p_d"}),
    "cue_terms": frozenset({"q_G", "q_C", "H_terms"}),     # issue 18: the cue cost's terms
    "transparency": frozenset({"cue", "cue_rendered"}),   # issue 27: optional roles in post/analysis.py
}


class Interface:
    """A unit's variables from its modelDescription, grouped by vector name."""

    def __init__(self, model_description, fmu_path):
        self.md = model_description
        self.fmu_path = fmu_path
        self.by_name = {v.name: v for v in model_description.modelVariables}
        groups: dict[str, list] = {}
        for v in model_description.modelVariables:
            if getattr(v, "array", None) is not None:     # an FMI 3.0 array's element (fmu_loader.array_elements)
                groups.setdefault(v.array, []).append((v.element, v))
                continue
            m = ELEMENT.match(v.name)
            if m:
                groups.setdefault(m["base"], []).append((int(m["index"]), v))
        self.vectors = {base: [v for _, v in sorted(items, key=lambda iv: iv[0])] for base, items in groups.items()}

    def lookup(self, name: str) -> list | None:
        if name in self.by_name:
            return [self.by_name[name]]
        return self.vectors.get(name)

    def names(self, causality: str) -> list[str]:
        out = []
        for v in self.md.modelVariables:
            if v.causality == causality:
                m = ELEMENT.match(v.name)
                base = getattr(v, "array", None) or (m["base"] if m else v.name)
                if base not in out:
                    out.append(base)
        return out


def read_interface(fmu_path: Path) -> Interface:
    """The FMU's variables, after the archive checks of ``fmu_loader`` (raises BadFmu, UnsafeArchive); the checked
    description is kept per archive content (orchestrator/fmi/fmu_cache.py), ``digest`` is that content's SHA-256."""
    from telecosim.orchestrator.fmi import fmu_cache   # lazy, like the loader below: loaded when an FMU is read

    def read(path):
        from fmpy import read_model_description
        # lazy, like fmpy: the FMU loader (fmpy, ctypes: ~30 ms) loads only when an FMU is read
        from telecosim.orchestrator.fmi.fmu_loader import BadFmu, check_model_description, inspect_archive, \
            normalize_types
        inspect_archive(path)
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as e:  # noqa: BLE001 — fmpy raises plain exceptions for malformed XML
            raise BadFmu(f"{path}: malformed modelDescription.xml ({type(e).__name__}: {e})") from None
        check_model_description(path, md)
        if md.fmiVersion == "3.0":   # Float64/Int32 under the master's FMI 2.0 names (orchestrator/fmi/fmu_loader.py)
            normalize_types(md, path)
        return md

    md, digest = fmu_cache.model_description(fmu_path, read, (Path(__file__), Path(fmu_cache.__file__).with_name(
        "fmu_loader.py")))
    interface = Interface(md, fmu_path)
    interface.digest = digest
    return interface


def resolve_scenario(scenario: Scenario, interfaces: dict | None = None) -> Scenario:
    """Check the scenario against each unit's model description (no binary is loaded)."""
    path = scenario.path
    for u in scenario.units.values():
        if interfaces and u.name in interfaces:
            u.interface = interfaces[u.name]
        else:
            u.interface = _unit_interface(scenario, u)
        if u.interface.md.coSimulation is None:
            raise ScenarioError(path, u.line, f"units.{u.name}.fmu", "an FMU with a Co-Simulation interface", u.fmu)
        _resolve_values(scenario, u)
        _resolve_clocks(scenario, u)
    root = scenario.raw
    _resolve_connections(scenario, sequence_field(root, "connections", path, "connections"))
    _resolve_inputs(scenario, sequence_field(root, "inputs", path, "inputs"))
    _resolve_record(scenario, mapping_field(root, "record", path, "record"))
    _resolve_plots(scenario, sequence_field(root, "plots", path, "plots"))
    _resolve_summary(scenario, mapping_field(root, "summary", path, "summary"))
    return scenario


def _unit_interface(scenario, u) -> Interface:
    """Read a unit's FMU; a bad archive is bad input, reported at the unit's ``fmu:`` line."""
    node = scenario.raw["units"][u.name]
    file, line = node.file_of("fmu") or scenario.path, node.line_of("fmu")
    if not is_file(u.fmu_path):
        raise ScenarioError(file, line, f"units.{u.name}.fmu", "a built FMU", str(u.fmu_path))
    try:
        return read_interface(u.fmu_path)
    except BadInput as e:
        raise ScenarioError(file, line, f"units.{u.name}.fmu", "a loadable FMI 2.0 or 3.0 Co-Simulation FMU",
                            _Quoted(str(e))) from None


class _Quoted(str):
    """A reason shown as it is (not as a repr) after 'got'."""

    def __repr__(self):
        return str(self)


def _resolve_summary(scenario, node):
    path = scenario.path
    recorded = {c for p in scenario.record for c in p.columns}
    for name, labels in node.items():
        where = f"summary.{name}"
        if name not in ANALYSIS_SIGNATURES:
            raise field_error(path, node, name, where, f"one of the analyses {sorted(ANALYSIS_SIGNATURES)}", name)
        _check_signature(path, node, name, labels, ANALYSIS_SIGNATURES[name])
        if isinstance(labels, Mapping):     # named roles: strings are signals, the rest are options
            items = [(key, labels.line_of(key), value) for key, value in labels.items() if isinstance(value, str)]
        elif isinstance(labels, list) and labels:
            items = [(k, labels.line_of(k), value) for k, value in enumerate(labels)]
        else:
            raise field_error(path, node, name, where, "a list of recorded signals or a mapping of them", labels)
        for key, line, text in items:
            port = _port(scenario, text, labels, key, f"{where}.{key}", ("output", "input", "parameter", "local"))
            if not set(port.columns) <= recorded:
                raise ScenarioError(labels.file_of(key) or path, line, f"{where}.{key}",
                                    "a signal listed under record.signals", text)
    scenario.summary = node


def _check_signature(path, node, name, labels, signature) -> None:
    """The summary entry gives the analysis what it reads (ANALYSIS_SIGNATURES)."""
    where = f"summary.{name}"
    if isinstance(signature, tuple):
        if not isinstance(labels, list) or len(labels) != len(signature):
            raise field_error(path, node, name, where, f"a list of {len(signature)} recorded signals: {', '.join(signature)}",
                       labels)
    elif signature is not None:
        missing = sorted(signature - set(labels)) if isinstance(labels, Mapping) else sorted(signature)
        if missing:
            raise field_error(path, node, name, where, f"a mapping with {', '.join(sorted(signature))} "
                       f"(missing: {', '.join(missing)})", labels if not isinstance(labels, Mapping) else None)


def _port(scenario, text, node, key, field_name, causalities) -> Port:
    path = scenario.path
    if not isinstance(text, str) or "." not in text:
        raise field_error(path, node, key, field_name, "'unit.variable'", text)
    uname, vname = text.split(".", 1)
    unit = scenario.units.get(uname)
    if unit is None:
        raise field_error(path, node, key, field_name, f"a unit of this scenario ({', '.join(scenario.units)})", uname)
    scalars = unit.interface.lookup(vname)
    if scalars is None:
        raise field_error(path, node, key, field_name, f"a variable of {unit.fmu}", vname)
    _check_clocked(scenario, unit, text, scalars, node, key, field_name, causalities)
    bad = [s for s in scalars if s.causality not in causalities]
    if bad:
        raise field_error(path, node, key, field_name, f"a variable with causality {' or '.join(causalities)}",
                   f"{text} is {bad[0].causality}")
    return Port(uname, vname, scalars)


def _check_clocked(scenario, unit, text, scalars, node, key, field_name, causalities) -> None:
    """A port's FMI 3.0 Clocks (orchestrator/fmi/types.py): a Clock is refused (it has no value); a clocked
    variable is used where telecosim activates each of its clocks, as an output (held between ticks) or as
    what a connection or a scripted input sets (at the ticks). Its unit then runs in Event Mode."""
    path = scenario.path
    for s in scalars:
        if s.type == "Clock":
            raise field_error(path, node, key, field_name, "a variable with a value (a Clock has none: telecosim "
                              "activates a periodic input Clock at its ticks; connect or record the variables it "
                              "clocks, and set a fixed Clock's interval under the unit's clocks:)",
                              _Quoted(f"{text} is a Clock"))
        clocks = fmi_types.clocks_of(s)
        if not clocks:
            continue
        for clock in clocks:
            why = fmi_types.clock_refusal(clock, _has_event_mode(unit))
            if why:
                raise field_error(path, node, key, field_name, "a variable clocked by Clocks telecosim activates "
                                  f"(periodic input Clocks of an FMU with Event Mode)",
                                  _Quoted(f"{text} is clocked by {clock.name}: {why}"))
        if s.type in fmi_types.HELD_IN_PYTHON:
            raise field_error(path, node, key, field_name, "a numeric clocked variable (telecosim holds clocked "
                              "numbers between ticks)", _Quoted(f"{text} is a clocked {s.type}"))
        if s.causality not in ("input", "output") or (s.causality == "input" and causalities != ("input",)):
            raise field_error(path, node, key, field_name, "a clocked output, or a clocked input as what a "
                              "connection or a scripted input sets (a clocked input is set at its clock's ticks and "
                              "never read: record the output it drives, or its source)",
                              _Quoted(f"{text} is a clocked {s.causality}"))
        unit.uses_clocks = True


def _has_event_mode(unit) -> bool:
    return bool(getattr(unit.interface.md.coSimulation, "hasEventMode", False))


def _resolve_clocks(scenario, unit) -> None:
    """``units.<name>.clocks``: the interval (s) of each fixed Clock the scenario sets (fmi3SetIntervalDecimal in
    Initialization Mode; without it the FMU's own is read). Naming one makes the unit use its clocks."""
    node = unit.clocks or {}
    for key, value in node.items():
        where = f"units.{unit.name}.clocks.{key}"
        found = unit.interface.lookup(str(key))
        if not found or found[0].type != "Clock":
            raise field_error(scenario.path, node, key, where, f"a Clock of {unit.fmu}", key)
        clock = found[0]
        why = fmi_types.clock_refusal(clock, _has_event_mode(unit))
        if why is None and clock.causality != "input":
            why = f"{key} is an output Clock: its interval is the FMU's"
        if why is None and clock.intervalVariability != "fixed":
            why = (f"{key} has intervalVariability {clock.intervalVariability!r}: its interval is the FMU's "
                   f"intervalDecimal, {clock.intervalDecimal} s")
        if why:
            raise field_error(scenario.path, node, key, where, "a periodic input Clock whose intervalVariability is "
                              "fixed (its interval is set in Initialization Mode)", _Quoted(why))
        if isinstance(value, bool) or not finite_number(value) or value <= 0:
            raise field_error(scenario.path, node, key, where, "the clock's interval: a positive number of seconds",
                              value)
        unit.clock_intervals[clock.name] = float(value)
        unit.uses_clocks = True


UNIT_CHECKS = ("check", "ignore")
TYPE_CHECKS = ("check", "convert")


def _check_compatible(scenario, source: Port, target: Port, node, key, field_name):
    """Equal lengths and types; equal Enumeration items; equal units unless ``units: ignore``.

    ``units: ignore`` on a connection accepts any unit difference (a missing unit on one side,
    or two different declared units): the number passes as it is, nothing is converted.
    A String connection is held by the master, never sent on a network channel.
    """
    if len(source.scalars) != len(target.scalars):
        raise field_error(scenario.path, node, key, field_name,
                   f"signals of equal length ({source.label} has {len(source.scalars)}, "
                   f"{target.label} has {len(target.scalars)})")
    units = node.get("units", "check") if isinstance(node, Mapping) else "check"
    if units not in UNIT_CHECKS:
        raise field_error(scenario.path, node, "units", f"{field_name}.units",
                   "'check' (the default: units must match) or 'ignore' (pass the value as it is, unconverted)", units)
    types = node.get("types", "check") if isinstance(node, Mapping) else "check"
    if types not in TYPE_CHECKS:
        raise field_error(scenario.path, node, "types", f"{field_name}.types",
                   "'check' (the default: a connection that may change a value is refused) or 'convert' "
                   "(round and narrow, a value out of the target's range fails the run)", types)
    for s, t in zip(source.scalars, target.scalars):
        _check_conversion(scenario, s, t, node, key, field_name, types)
        if s.type == "Enumeration" and _items(s) != _items(t):
            raise field_error(scenario.path, node, key, field_name,
                       f"the same enumeration items ({source.unit}.{s.name} is {_items_text(s)}, "
                       f"{target.unit}.{t.name} is {_items_text(t)})")
        if s.type in fmi_types.HELD_IN_PYTHON and node.get("channel") is not None:
            raise field_error(scenario.path, node, "channel", f"{field_name}.channel",
                       f"no channel on a {s.type} connection (the network carries numbers; {s.name} is a {s.type})",
                       node.get("channel"))
        su, tu = _unit_of(s), _unit_of(t)
        if su != tu and units != "ignore":
            raise field_error(scenario.path, node, key, field_name,
                       f"matching units ({source.unit}.{s.name} {_unit_text(su)}, {target.unit}.{t.name} "
                       f"{_unit_text(tu)}); if the numbers agree as they are, say so with 'units: ignore' "
                       f"on the connection (no conversion is made)")


def _check_conversion(scenario, s, t, node, key, field_name, types):
    """The connection's conversion (orchestrator/fmi/types.py): none refused; a lossy one only with
    ``types: convert``. A network channel carries float64: a 64-bit integer on one may be rounded."""
    kind = fmi_types.conversion(s.type, t.type)
    if kind is None:
        raise field_error(scenario.path, node, key, field_name,
                   f"matching types ({s.name} is {fmi_types.label(s.type)}, {t.name} is {fmi_types.label(t.type)})")
    on_channel = isinstance(node, Mapping) and node.get("channel") is not None and s.type in fmi_types.WIDE_INTEGERS
    if (kind == "lossy" or on_channel) and types != "convert":
        why = (f"a channel carries float64, which holds an {fmi_types.label(s.type)} exactly only up to 2**53"
               if kind == "exact" else f"not every {fmi_types.label(s.type)} is a {fmi_types.label(t.type)}")
        raise field_error(scenario.path, node, key, field_name,
                   f"types that convert without loss ({s.name} is {fmi_types.label(s.type)}, {t.name} is "
                   f"{fmi_types.label(t.type)}: {why}); to round and narrow, say 'types: convert' on the connection "
                   f"(a value outside the target's range then fails the run)")


def _unit_text(unit) -> str:
    return "has no unit" if unit is None else f"is '{unit}'"


def _items(scalar) -> list:
    """An Enumeration variable's items as (name, integer value), in declared order."""
    declared = scalar.declaredType
    return [(item.name, int(item.value)) for item in (declared.items if declared is not None else [])]


def _items_text(scalar) -> str:
    name = scalar.declaredType.name if scalar.declaredType is not None else "?"
    return f"{name} {{" + ", ".join(f"{n}={v}" for n, v in _items(scalar)) + "}"


def _unit_of(scalar):
    if scalar.unit is not None:
        return scalar.unit
    return scalar.declaredType.unit if scalar.declaredType is not None else None


def _counter(scenario, node, path, where, taken):
    text = node.get("counter")
    if text is None:
        return None
    port = _port(scenario, text, node, "counter", f"{where}.counter", ("input",))
    if len(port.scalars) != 1 or port.scalars[0].type != "Integer":
        raise field_error(path, node, "counter", f"{where}.counter", "a scalar Integer input", text)
    _claim(scenario, port, taken, node, "counter", f"{where}.counter")
    return port


def _claim(scenario, port, taken, node, key, field_name):
    for s in port.scalars:
        full = f"{port.unit}.{s.name}"
        if full in taken:
            raise field_error(scenario.path, node, key, field_name,
                       f"an input driven once (already driven at line {taken[full]})", full)
        taken[full] = node.line_of(key) if isinstance(node, Mapping) else 0


def _channel_name(scenario, node, where):
    name = node.get("channel")
    if name is not None and name not in scenario.channels:
        raise field_error(scenario.path, node, "channel", f"{where}.channel",
                   f"a channel declared under 'channels' ({', '.join(scenario.channels) or 'none'})", name)
    return name


def _resolve_connections(scenario, items):
    path = scenario.path
    taken = scenario._taken = {}
    for i, item in enumerate(items):
        where = f"connections[{i}]"
        if isinstance(item, str):
            parts = [p.strip() for p in item.split("->")]
            if len(parts) != 2:
                raise field_error(path, items, i, where, "'unit.output -> unit.input'", item)
            node = Mapping(source=parts[0], target=parts[1])
            node.line, node.key_lines, node.file = items.line_of(i), {}, items.file_of(i)   # the file it came from
        elif isinstance(item, Mapping):
            check_fields(item, {"from", "to", "channel", "counter", "units", "types"}, path, f"{where}.")
            node = item
            node["source"], node["target"] = item.get("from"), item.get("to")
            node.key_lines.update(source=item.line_of("from"), target=item.line_of("to"))
        else:
            raise field_error(path, items, i, where, "'a.out -> b.in' or a mapping with from/to", item)
        source = _port(scenario, node["source"], node, "source", f"{where}.from", ("output",))
        target = _port(scenario, node["target"], node, "target", f"{where}.to", ("input",))
        _check_compatible(scenario, source, target, node, "target", where)
        _claim(scenario, target, taken, node, "target", f"{where}.to")
        channel = _channel_name(scenario, node, where)
        counter = _counter(scenario, node, path, where, taken)
        if counter is not None and channel is None:
            raise field_error(path, node, "counter", f"{where}.counter", "a channel on this connection (a counter counts packets)")
        scenario.connections.append(Connection(source, target, channel, counter, node.line))


def _resolve_inputs(scenario, items):
    path = scenario.path
    base = scenario._base_fraction
    for i, item in enumerate(items):
        where = f"inputs[{i}]"
        if not isinstance(item, Mapping):
            raise field_error(path, items, i, where, "a mapping with 'to' and 'signal'", item)
        check_fields(item, {"to", "signal", "rate", "channel", "counter"}, path, f"{where}.")
        target = _port(scenario, item.get("to"), item, "to", f"{where}.to", ("input",))
        if any(s.type != "Real" for s in target.scalars):
            raise field_error(path, item, "to", f"{where}.to", "a Real input for a scripted signal", item.get("to"))
        _claim(scenario, target, scenario._taken, item, "to", f"{where}.to")
        rng_name = f"input:{i}:{target.label}"
        signal = parse_signal(item.get("signal"), len(target.scalars), path, f"{where}.signal",
                              lambda: scenario.rng(rng_name))
        rate = number_field(item, "rate", path, f"{where}.rate", positive=True,
                       default=scenario.units[target.unit].step)
        scripted = ScriptedInput(target, signal, rate, _channel_name(scenario, item, where),
                                 _counter(scenario, item, path, where, scenario._taken), item.line)
        if scripted.counter is not None and scripted.channel is None:
            raise field_error(path, item, "counter", f"{where}.counter", "a channel on this input (a counter counts packets)")
        scripted.rate_ticks = to_ticks(rate, base, path, item, "rate", f"{where}.rate")
        scenario.inputs.append(scripted)


RECORD_INSTANTS = ("end_of_step", "as_of")
NOT_RECORDED_STRING = "a String: the recording holds numbers only (connect it to a String input to use it)"
NOT_RECORDED = {"String": NOT_RECORDED_STRING,
                "Binary": "a Binary: the recording holds numbers only (connect it to a Binary input to use it)"}


def _resolve_record(scenario, record):
    """record.every, record.instant and record.signals (default: every numeric output).

    String variables are not recorded: by default they are left out and listed in
    ``scenario.record_skipped`` (the run's metadata.json says so); naming one is an error.
    """
    path = scenario.path
    check_fields(record, {"every", "signals", "instant"}, path, "record.")
    every = number_field(record, "every", path, "record.every", positive=True, default=scenario.base_step)
    scenario.record_ticks = to_ticks(every, scenario._base_fraction, path, record, "every", "record.every")
    scenario.record_every = scenario.record_ticks * scenario.base_step
    instant = record.get("instant", "end_of_step")
    if instant not in RECORD_INSTANTS:
        raise field_error(path, record, "instant", "record.instant",
                   "'end_of_step' (the default: a unit's outputs from the tick it is stepped) or 'as_of' "
                   "(each row shows the outputs whose time is at most the row's time)", instant)
    scenario.record_instant = instant
    scenario.record_skipped = []
    signals = record.get("signals")
    if signals is None:   # default: every numeric output of every unit
        scenario.record = []
        for u in scenario.units.values():
            for n in u.interface.names("output"):
                scalars = u.interface.lookup(n)
                scenario.record_skipped += [{"signal": f"{u.name}.{s.name}", "type": s.type,
                                             "reason": NOT_RECORDED[s.type]} for s in scalars if s.type in NOT_RECORDED]
                numeric = [s for s in scalars if s.type in fmi_types.NUMBERS or s.type in ("Integer", "Enumeration")]
                numeric = _recordable_by_default(scenario, u, numeric)
                if numeric:
                    scenario.record.append(Port(u.name, n, numeric))
        return
    if not isinstance(signals, list) or not signals:
        raise field_error(path, record, "signals", "record.signals", "a non-empty list of 'unit.variable'", signals)
    ports, seen = [], {}
    for i, text in enumerate(signals):
        port = _port(scenario, text, signals, i, f"record.signals[{i}]", ("output", "input", "parameter", "local"))
        texts = [s.type for s in port.scalars if s.type in fmi_types.HELD_IN_PYTHON]
        if texts:
            raise field_error(path, signals, i, f"record.signals[{i}]",
                       "a numeric signal (a float, an integer, a Boolean or an Enumeration): the recording holds "
                       "numbers only", f"{text} is a {texts[0]}")
        twice = [c for c in port.columns if c in seen]
        if twice:
            raise field_error(path, signals, i, f"record.signals[{i}]",
                       f"each signal once ({twice[0]} is already recorded by record.signals[{seen[twice[0]]}])", text)
        seen.update((c, i) for c in port.columns)
        ports.append(port)
    scenario.record = ports


def _recordable_by_default(scenario, unit, scalars) -> list:
    """Of a default recording's outputs, the clocked ones only where telecosim activates their clocks (the unit
    then uses its clocks); the others are left out and listed in ``scenario.record_skipped``."""
    kept = []
    for s in scalars:
        refused = [why for c in fmi_types.clocks_of(s) for why in [fmi_types.clock_refusal(c, _has_event_mode(unit))]
                   if why]
        if refused:
            scenario.record_skipped.append({"signal": f"{unit.name}.{s.name}", "type": s.type,
                                            "reason": f"clocked by a Clock telecosim does not activate: {refused[0]}"})
            continue
        unit.uses_clocks = unit.uses_clocks or bool(fmi_types.clocks_of(s))
        kept.append(s)
    return kept


def _resolve_plots(scenario, items):
    path = scenario.path
    recorded = {c for p in scenario.record for c in p.columns}
    for i, item in enumerate(items):
        where = f"plots[{i}]"
        if not isinstance(item, Mapping):
            raise field_error(path, items, i, where, "a mapping with 'title' and 'signals'", item)
        check_fields(item, {"title", "signals", "kind", "file"}, path, f"{where}.")
        kind = item.get("kind", "lines")
        if kind not in PLOT_KINDS:
            raise field_error(path, item, "kind", f"{where}.kind", f"one of {', '.join(PLOT_KINDS)}", kind)
        title = item.get("title", f"plot {i}")
        signals = item.get("signals")
        if not isinstance(signals, list) or not signals:
            raise field_error(path, item, "signals", f"{where}.signals", "a non-empty list of recorded signals", signals)
        ports = [_port(scenario, s, signals, k, f"{where}.signals[{k}]", ("output", "input", "parameter", "local"))
                 for k, s in enumerate(signals)]
        for k, port in enumerate(ports):
            if not set(port.columns) <= recorded:
                raise field_error(path, signals, k, f"{where}.signals[{k}]", "a signal listed under record.signals", port.label)
        if kind == "passivity" and len(ports) != 4:
            raise field_error(path, item, "signals", f"{where}.signals",
                       "4 signals: work_human, kinetic_energy, spring_energy, reservoir_energy")
        file = item.get("file", re.sub(r"[^A-Za-z0-9_-]+", "_", str(title)).strip("_").lower()[:100] + ".png")
        if not isinstance(file, str) or not PLOT_FILE.fullmatch(file):
            raise field_error(path, item, "file", f"{where}.file", "a plain file name (letters, digits, '_', '-', '.'; "
                       f"at most 100 characters) ending in {' or '.join(PLOT_FORMATS)}, written into the run folder",
                       file)
        scenario.plots.append(PlotPanel(str(title), ports, kind, file))


# ---------------------------------------------------------------- parameters, start values, scripts

def _resolve_values(scenario, unit):
    path = scenario.path
    for section, causalities in (("parameters", ("parameter",)), ("start", ("input",))):
        node = getattr(unit, section)
        for key, value in node.items():
            where = f"units.{unit.name}.{section}.{key}"
            scalars = unit.interface.lookup(str(key))
            if scalars is None:
                raise field_error(path, node, key, where, f"a {causalities[0]} of {unit.fmu}", key)
            if scalars[0].causality not in causalities:
                raise field_error(path, node, key, where, f"a variable with causality {causalities[0]}",
                           f"{key} is {scalars[0].causality}")
            values = value if isinstance(value, list) else [value] * len(scalars)
            if len(values) != len(scalars):
                raise field_error(path, node, key, where, f"a scalar or a list of {len(scalars)} values", value)
            for s, v in zip(scalars, values):
                unit.values[s.name] = _in_range(s, _typed(v, s.type, path, node, key, where, s), path, node, key,
                                                where)
    _resolve_run_folder_parameters(scenario, unit)
    seed = unit.interface.lookup("seed")
    if seed and len(seed) == 1 and seed[0].causality == "parameter" and seed[0].type == "Integer" \
            and "seed" not in unit.values:
        # a unit's own random stream derives from the scenario seed unless the scenario sets it
        unit.values["seed"] = (scenario.seed + zlib.crc32(unit.name.encode())) % 2**31
    if unit.script is not None:
        _resolve_script(scenario, unit)


def _resolve_run_folder_parameters(scenario, unit):
    """A project unit's folder parameters (``relative_to: run_folder``): plain paths inside the run folder."""
    if not unit.project_unit:
        return
    names = tuple(v.name for v in project_spec(unit.project_unit).variables if v.relative_to == "run_folder")
    for name in names:
        value = unit.values.get(name, "")
        parts = Path(value).parts
        if value and (Path(value).is_absolute() or ".." in parts or not RUN_FOLDER_PATH.fullmatch(value)):
            node = unit.parameters
            raise field_error(scenario.path, node, name, f"units.{unit.name}.parameters.{name}",
                       "a folder inside the run folder: a relative path of letters, digits, '_', '-', '.', '/' "
                       "without '..'", value)
    unit.run_folder_parameters = names


def _in_range(scalar, value, path, node, key, where):
    """Inside the variable's declared min/max (the modelDescription's, where other FMI tools read them too)."""
    if scalar.type not in fmi_types.FLOAT_SIGNIFICAND and scalar.type not in fmi_types.INTEGER_RANGES:
        return value
    low, high = (float(b) if b not in (None, "") else None for b in (scalar.min, scalar.max))
    if (low is not None and value < low) or (high is not None and value > high):
        lo, hi = ("-inf" if low is None else repr(low)), ("inf" if high is None else repr(high))
        raise field_error(path, node, key, where, f"a value in [{lo}, {hi}] (the range {scalar.name} declares)", value)
    return value


INT32 = (-2**31, 2**31 - 1)


def _typed(value, type_, path, node, key, where, scalar=None):
    """A parameter or start value as the FMU takes it; an Enumeration's by item name or number."""
    if type_ == "Enumeration":
        return _enumeration_value(value, scalar, path, node, key, where)
    if type_ == "Boolean":
        if not isinstance(value, bool):
            raise field_error(path, node, key, where, "true or false", value)
        return value
    if type_ == "String":
        if not isinstance(value, str):
            raise field_error(path, node, key, where, "a text (String)", value)
        return value
    if type_ == "Binary":
        try:
            return bytes.fromhex(value) if isinstance(value, str) else _not_hex()
        except ValueError:
            raise field_error(path, node, key, where, "bytes as hexadecimal text, e.g. '01ff' (Binary)", value) from None
    if type_ not in fmi_types.NUMBERS:
        raise field_error(path, node, key, where, f"a variable with a value telecosim sets ({key} is a {type_})", value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise field_error(path, node, key, where, f"a number ({type_})", value)
    if not finite_number(value):
        raise field_error(path, node, key, where, f"a finite number ({type_})", value)
    if type_ == "Integer":
        if float(value) != int(value) or not INT32[0] <= int(value) <= INT32[1]:
            raise field_error(path, node, key, where, f"an integer in [{INT32[0]}, {INT32[1]}] (fmi2Integer)", value)
        return int(value)
    if type_ in fmi_types.INTEGER_RANGES:
        low, high = fmi_types.INTEGER_RANGES[type_]
        if not isinstance(value, int) or not low <= value <= high:
            raise field_error(path, node, key, where, f"an integer in [{low}, {high}] ({type_})", value)
        return int(value)
    return float(value)


def _not_hex():
    raise ValueError("not a text")


def _enumeration_value(value, scalar, path, node, key, where) -> int:
    """An item's integer, given as its name (``Fast``) or its number (``3``)."""
    items = _items(scalar) if scalar is not None else []
    names, numbers = dict(items), {v for _, v in items}
    if isinstance(value, str) and value in names:
        return names[value]
    if isinstance(value, int) and not isinstance(value, bool) and value in numbers:
        return value
    listed = ", ".join(f"{n} ({v})" for n, v in items) or "none declared"
    type_name = scalar.declaredType.name if scalar is not None and scalar.declaredType is not None else "?"
    if isinstance(value, bool):   # YAML 1.1: a bare Off, On, No, Yes is a Boolean
        listed += " (YAML reads a bare Off/On/No/Yes as false/true: quote the name, e.g. 'Off')"
    raise field_error(path, node, key, where, f"an item of the enumeration {type_name}, by name or number: {listed}", value)


SEGMENT_KINDS = {"move": 0, "letgo": 1, "grab": 2}


def _resolve_script(scenario, unit):
    """Operator-style scripts -> the seg_* parameter arrays of the unit."""
    path, script, iface = scenario.path, unit.script, unit.interface
    where = f"units.{unit.name}.script"
    capacity = iface.lookup("seg_t0")
    if capacity is None or iface.lookup("seg_count") is None:
        raise field_error(path, scenario.raw["units"][unit.name], "script", where,
                   f"a unit with seg_* script parameters ({unit.fmu} has none)")
    if len(script) > len(capacity):
        raise field_error(path, scenario.raw["units"][unit.name], "script", where, f"at most {len(capacity)} segments", len(script))
    n_axes = len(iface.lookup("x_d") or iface.lookup("tau_h") or [])
    columns = {"seg_t0": [], "seg_duration": [], "seg_axis": [], "seg_kind": [], "seg_target": []}
    previous_t = -math.inf
    for i, seg in enumerate(script):
        w = f"{where}[{i}]"
        if not isinstance(seg, Mapping):
            raise field_error(path, script, i, w, "a mapping like {t: 1.0, axis: 1, move: 0.05, duration: 0.5}", seg)
        check_fields(seg, {"t", "axis", "move", "duration", "letgo", "grab"}, path, f"{w}.")
        t = number_field(seg, "t", path, f"{w}.t", nonneg=True)
        if t < previous_t:
            raise field_error(path, seg, "t", f"{w}.t", f"segments in time order (previous t = {previous_t})", t)
        previous_t = t
        axis = seg.get("axis", "all")
        if axis == "all":
            axis = 0
        elif isinstance(axis, bool) or not isinstance(axis, int) or not 1 <= axis <= n_axes:
            raise field_error(path, seg, "axis", f"{w}.axis", f"'all' or an axis 1..{n_axes}", axis)
        kinds = [k for k in SEGMENT_KINDS if k in seg]
        if len(kinds) != 1:
            raise field_error(path, seg, "t", w, "exactly one of move: TARGET, letgo: true, grab: true", sorted(seg))
        kind = kinds[0]
        if kind in ("letgo", "grab") and seg[kind] is not True:
            raise field_error(path, seg, kind, f"{w}.{kind}", "true", seg[kind])
        target = number_field(seg, "move", path, f"{w}.move") if kind == "move" else 0.0
        duration = number_field(seg, "duration", path, f"{w}.duration", nonneg=True, default=0.0)
        for col, v in zip(columns, (t, duration, axis, SEGMENT_KINDS[kind], target)):
            columns[col].append(v)
    unit.values["seg_count"] = len(script)
    for col, values in columns.items():
        for k, v in enumerate(values):
            unit.values[f"{col}[{k + 1}]"] = v
