"""Scenario files: the data model and pass 1 of validation (the file itself).

Validation happens in two passes, both before any FMU binary is loaded:
1. ``parse_scenario`` (here) checks the file's own structure (types, ranges, names);
2. ``telecosim.orchestrator.core.resolve.resolve_scenario`` reads each named FMU's modelDescription.xml
   (a zip entry, no code runs) and checks every variable, causality, type and unit.
The field checks below (``number_field``, ``mapping_field``, ...) serve both passes.
See docs/scenarios.md for the format.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np
import yaml

from telecosim import paths
from telecosim.fmus.spec import unit_declarations
from telecosim.orchestrator.core.network import (CHANNEL_FIELDS, LOSS_KINDS, NETWORK_SEEDINGS, ORDERS, ChannelConfig,
                                                  LossModel, link_rng)
from telecosim.orchestrator.core.waveforms import Signal
from telecosim.orchestrator.core.yamlsource import (Mapping, ScenarioError, Sequence, check_fields, field_error,
                                                    is_file, load_scenario_tree, mapping_field, number_field, plain,
                                                    resolve_extends, sequence_field, tree_from_data)

EXCHANGES = ("gauss-seidel", "jacobi")
TOP_FIELDS = {"extends", "name", "description", "duration", "base_step", "seed", "exchange", "native_loop",
              "network_seeding", "units",
              "connections", "channels", "inputs", "record", "plots", "summary", "sides"}   # sides: orchestrator/split/plan.py
UNIT_FIELDS = {"fmu", "step", "rate", "parameters", "start", "script", "clocks"}
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")   # unit and channel names: they head CSV columns
MIN_STEP, MAX_STEP = Fraction(1, 10**9), Fraction(10**6)   # the tick grid: 1 ns .. ~11.6 days
MAX_TICKS = 10**11          # base ticks in a run (about 3 years at 1 kHz)
ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


# ---------------------------------------------------------------- data model

@dataclass
class UnitConfig:
    name: str
    fmu: str                      # as written
    fmu_path: Path                # resolved file
    project_unit: str | None      # name of a project unit (built on demand), else None
    step: float
    line: int
    step_fraction: Fraction
    parameters: Mapping
    start: Mapping
    script: Sequence | None
    step_ticks: int = 0
    interface: object = None      # telecosim.orchestrator.core.resolve.Interface, set by pass 2
    values: dict = field(default_factory=dict)    # FMI scalar name -> start/parameter value
    run_folder_parameters: tuple = ()             # String parameters naming a folder inside the run folder
    clocks: Mapping | None = None                 # FMI 3.0 fixed Clock name -> its interval in s (as written)
    clock_intervals: dict = field(default_factory=dict)   # the same, checked by pass 2 (Clock name -> float)
    uses_clocks: bool = False                     # pass 2: the scenario uses a clocked variable (Event Mode)


@dataclass
class Port:
    """A (vector) signal of a unit: one or several FMI scalars."""

    unit: str
    name: str                     # as written, e.g. "x_M" or "x_M[2]"
    scalars: list                 # fmpy ScalarVariable objects, in element order

    @property
    def vrs(self) -> list[int]:
        return [s.valueReference for s in self.scalars]

    @property
    def label(self) -> str:
        return f"{self.unit}.{self.name}"

    @property
    def columns(self) -> list[str]:
        return [f"{self.unit}.{s.name}" for s in self.scalars]


@dataclass
class Connection:
    source: Port
    target: Port
    channel: str | None
    counter: Port | None
    line: int


@dataclass
class ScriptedInput:
    target: Port
    signal: Signal
    rate: float
    channel: str | None
    counter: Port | None
    line: int
    rate_ticks: int = 0


@dataclass
class PlotPanel:
    title: str
    signals: list                 # list[Port]
    kind: str = "lines"           # lines | passivity
    file: str = ""


@dataclass
class Scenario:
    path: Path
    name: str
    description: str
    duration: float
    seed: int
    units: dict                   # name -> UnitConfig, in step order
    channels: dict                # name -> ChannelConfig
    raw: Mapping
    files: list = field(default_factory=list)     # the files read: this one (unless built in memory), its bases
    text: str = ""                                # the scenario's own text (a file's, or an in-memory one's dump)
    texts: dict = field(default_factory=dict)     # resolved path -> text of each file in files, as parsed
    exchange: str = "gauss-seidel"                # gauss-seidel (listed order) | jacobi (all from the last tick)
    native_loop: bool = True                      # native units stepped by orchestrator/core/native_loop (same results)
    network_seeding: str = "channel"              # channel | link: what a link's random stream is named by (exchange.py)
    base_step: float = 0.0
    duration_ticks: int = 0
    connections: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    record_every: float = 0.0
    record_ticks: int = 1
    record: list = field(default_factory=list)    # list[Port]
    plots: list = field(default_factory=list)
    summary: Mapping | None = None

    def rng(self, stream: str) -> np.random.Generator:
        """The random stream named ``stream`` (a link's: exchange.link_stream; a scripted input's noise)."""
        return link_rng(self.seed, stream)


# ---------------------------------------------------------------- helpers

def project_build_dir() -> Path:
    return paths.build_dir() / "fmus"


def project_unit_names() -> set[str]:
    return {p.parent.name for p in unit_declarations()}


# ---------------------------------------------------------------- pass 1: the file itself

def parse_scenario(source, origin: Path | None = None) -> Scenario:
    """Pass 1 on a scenario file, or on a scenario built in memory (a mapping).

    A mapping's relative paths (``fmu:``, ``extends:``) are taken relative to the
    folder of ``origin`` (default: ``<name>.yaml`` in the current folder), which also
    names it in errors; its text in the run's metadata is its YAML dump.
    """
    if isinstance(source, dict):
        origin = Path(origin or f"{source.get('name', 'scenario')}.yaml").resolve()
        text = yaml.safe_dump(plain(source), sort_keys=False)
        texts = {}
        root, files = resolve_extends(tree_from_data(source, origin), origin, texts=texts)
        return _parse_root(root, origin, files, text, texts)
    path = Path(source)
    texts = {}
    root, files = load_scenario_tree(path, texts=texts)
    return _parse_root(root, path, files, texts[path.resolve()], texts)


def _parse_root(root, path: Path, files: list, text: str, texts: dict) -> Scenario:
    if not isinstance(root, Mapping):
        raise ScenarioError(path, 1, "(top level)", "a mapping of scenario fields", type(root).__name__)
    check_fields(root, TOP_FIELDS, path, "")
    name = root.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,100}", name):
        raise field_error(path, root, "name", "name", "a name of at most 100 letters, digits, '_', '-', '.'", name)
    description = root.get("description", "")
    if not isinstance(description, str):
        raise field_error(path, root, "description", "description", "a text", description)
    if "duration" not in root:
        raise ScenarioError(root.file or path, root.line, "duration", "a positive duration in seconds (missing)")
    duration = number_field(root, "duration", path, "duration", positive=True)
    seed = root.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise field_error(path, root, "seed", "seed", "a non-negative integer", seed)
    exchange = root.get("exchange", "gauss-seidel")
    if exchange not in EXCHANGES:
        raise field_error(path, root, "exchange", "exchange", " or ".join(map(repr, EXCHANGES)), exchange)
    native_loop = root.get("native_loop", True)
    if not isinstance(native_loop, bool):
        raise field_error(path, root, "native_loop", "native_loop", "true or false", native_loop)
    seeding = root.get("network_seeding", "channel")
    if seeding not in NETWORK_SEEDINGS:
        raise field_error(path, root, "network_seeding", "network_seeding",
                          " or ".join(map(repr, NETWORK_SEEDINGS)), seeding)
    scenario = Scenario(path=path, name=name, description=description, duration=duration, seed=seed,
                        units={}, channels={}, raw=root, files=files, text=text, texts=texts, exchange=exchange,
                        native_loop=native_loop, network_seeding=seeding)
    _parse_units(scenario, mapping_field(root, "units", path, "units", required=True))
    _parse_channels(scenario, mapping_field(root, "channels", path, "channels"))
    _parse_base_step(scenario, root)
    return scenario


def _parse_units(scenario, units):
    path = scenario.path
    if not units:
        raise field_error(path, scenario.raw, "units", "units", "at least one unit")
    known = project_unit_names()
    for uname, u in units.items():
        where = f"units.{uname}"
        if not isinstance(uname, str) or not NAME.fullmatch(uname):
            raise field_error(path, units, uname, where, "a unit name: an ASCII identifier of at most 64 characters", uname)
        if not isinstance(u, Mapping):
            raise field_error(path, units, uname, where, "a mapping with 'fmu' and 'step'", u)
        check_fields(u, UNIT_FIELDS, path, f"{where}.")
        fmu = u.get("fmu")
        if not isinstance(fmu, str) or not fmu:
            raise field_error(path, u, "fmu", f"{where}.fmu", "a project unit name or a path to an .fmu file", fmu)
        if fmu.endswith(".fmu"):
            fmu_path = (Path(u.file_of("fmu") or path).parent / fmu).resolve()   # relative to its file
            if not is_file(fmu_path):
                raise field_error(path, u, "fmu", f"{where}.fmu", "an existing .fmu file", str(fmu_path))
            project_unit = None
        elif fmu in known:
            fmu_path, project_unit = project_build_dir() / f"{fmu}.fmu", fmu
        else:
            raise field_error(path, u, "fmu", f"{where}.fmu",
                       f"a project unit ({', '.join(sorted(known))}) or a path ending in .fmu", fmu)
        if ("step" in u) == ("rate" in u):
            raise ScenarioError(u.file or path, u.line, f"{where}.step",
                                "either a communication step in seconds or a rate in Hz (exactly one)")
        step = _unit_step(u, path, where)
        script = u.get("script")
        if script is not None and not isinstance(script, list):
            raise field_error(path, u, "script", f"{where}.script", "a list of segments", script)
        scenario.units[uname] = UnitConfig(
            name=uname, fmu=fmu, fmu_path=fmu_path, project_unit=project_unit, step=float(step), line=u.line,
            step_fraction=step,
            parameters=mapping_field(u, "parameters", path, f"{where}.parameters"),
            start=mapping_field(u, "start", path, f"{where}.start"), script=script,
            clocks=mapping_field(u, "clocks", path, f"{where}.clocks"))


def _unit_step(u, path, where) -> Fraction:
    """A unit's step as an exact fraction, from ``step`` (s) or ``rate`` (Hz), within the tick grid's range."""
    if "step" in u:
        step = Fraction(number_field(u, "step", path, f"{where}.step", positive=True)).limit_denominator(10**9)
        if not MIN_STEP <= step <= MAX_STEP:
            raise field_error(path, u, "step", f"{where}.step", f"a step between {float(MIN_STEP)} s and {float(MAX_STEP)} s",
                       u["step"])
        return step
    rate = Fraction(number_field(u, "rate", path, f"{where}.rate", positive=True)).limit_denominator(10**6)
    if not 1 / MAX_STEP <= rate <= 1 / MIN_STEP:   # 30 Hz is exactly 1/30 s, which no decimal step could say
        raise field_error(path, u, "rate", f"{where}.rate",
                   f"a rate between {float(1 / MAX_STEP)} Hz and {float(1 / MIN_STEP):.0f} Hz", u["rate"])
    return 1 / rate


def _parse_channels(scenario, channels):
    path = scenario.path
    for cname, c in channels.items():
        where = f"channels.{cname}"
        if not isinstance(cname, str) or not NAME.fullmatch(cname):
            raise field_error(path, channels, cname, where, "a channel name: an ASCII identifier of at most 64 characters",
                       cname)
        if not isinstance(c, Mapping):
            raise field_error(path, channels, cname, where, f"a mapping ({', '.join(CHANNEL_FIELDS)})", c)
        check_fields(c, set(CHANNEL_FIELDS), path, f"{where}.")
        delay = number_field(c, "delay", path, f"{where}.delay", nonneg=True, default=0.0)
        jitter = number_field(c, "jitter", path, f"{where}.jitter", nonneg=True, default=0.0)
        if jitter > delay:
            raise field_error(path, c, "jitter", f"{where}.jitter",
                       f"at most the delay ({delay} s): a packet cannot arrive before it is sent", jitter)
        order = c.get("order", "fifo")
        if not isinstance(order, str) or order not in ORDERS:
            raise field_error(path, c, "order", f"{where}.order", " or ".join(map(repr, ORDERS)), order)
        scenario.channels[cname] = ChannelConfig(cname, delay, jitter, order, _parse_loss(c, path, where))


def _parse_loss(c, path, where):
    """A loss mapping against the catalogue of loss models (orchestrator/core/network.py)."""
    loss = c.get("loss")
    if loss is None:
        return LossModel()
    if not isinstance(loss, Mapping):
        raise field_error(path, c, "loss", f"{where}.loss", "a mapping with a 'model'", loss)
    model = loss.get("model")
    kind = LOSS_KINDS.get(model) if isinstance(model, str) else None
    if kind is None:
        names = [repr(k) for k in LOSS_KINDS]
        raise field_error(path, loss, "model", f"{where}.loss.model", ", ".join(names[:-1]) + " or " + names[-1],
                   loss.get("model"))
    check_fields(loss, {"model", *(p.name for p in kind.parameters)}, path, f"{where}.loss.")
    values = {p.name: number_field(loss, p.name, path, f"{where}.loss.{p.name}", low=p.low, high=p.high,
                              default=None if p.required else p.default) for p in kind.parameters}
    return LossModel(kind.name, **values)


def to_ticks(value, base, path, node, key, field_name):
    value = value if isinstance(value, Fraction) else Fraction(value).limit_denominator(10**9)
    ratio = value / base
    if ratio > MAX_TICKS:
        raise field_error(path, node, key, field_name, f"at most {MAX_TICKS:.0e} base ticks ({float(base)} s each)", value)
    n = round(ratio)
    if n < 1 or abs(float(ratio) - n) > 1e-9 * max(1, n):
        raise field_error(path, node, key, field_name, f"a multiple of the base tick {float(base)} s", value)
    return n


def _parse_base_step(scenario, root):
    path = scenario.path
    steps = [u.step_fraction for u in scenario.units.values()]
    if "base_step" in root:
        base = Fraction(number_field(root, "base_step", path, "base_step", positive=True)).limit_denominator(10**9)
        if base < MIN_STEP:
            raise field_error(path, root, "base_step", "base_step", f"a base tick of at least {float(MIN_STEP)} s",
                       root["base_step"])
    else:
        base = steps[0]
        for s in steps[1:]:   # gcd of rationals
            base = Fraction(math.gcd(base.numerator * s.denominator, s.numerator * base.denominator),
                            base.denominator * s.denominator)
    scenario.base_step = float(base)
    for u in scenario.units.values():
        key = "step" if "step" in scenario.raw["units"][u.name] else "rate"
        u.step_ticks = to_ticks(u.step_fraction, base, path, scenario.raw["units"][u.name], key, f"units.{u.name}.{key}")
    scenario.duration_ticks = round(Fraction(scenario.duration).limit_denominator(10**9) / base)
    if not 1 <= scenario.duration_ticks <= MAX_TICKS:
        raise field_error(path, root, "duration", "duration",
                   f"at least one base tick ({float(base)} s) and at most {MAX_TICKS:.0e} of them "
                   f"({float(MAX_TICKS * base):.3g} s)", scenario.duration)
    scenario._base_fraction = base
