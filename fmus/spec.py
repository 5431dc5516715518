"""One declaration per unit: ``fmus/<role>/<Name>/unit.yaml``.

The declaration is the single source of a unit's interface. The build chain
derives from it the ``modelDescription.xml`` (both kinds), the C header with
the variable struct and value references (native units) and the variable
registration (Python-backed units), so code and XML cannot disagree.

Format (YAML)::

    name: MasterDevice            # model identifier, also the .fmu file name
    kind: native                  # native | python
    description: ...
    default_step: 0.001           # s, the rate the unit is designed for
    default_stop: 10.0            # s, default experiment stop time
    variables:
      - name: x_M                 # vector -> x_M[1] .. x_M[size] (FMI structured names)
        type: Real                # Real | Integer | Boolean | String (String: Python units' parameters)
        causality: output         # parameter | input | output | local
        size: 4                   # optional, default scalar
        start: 0.0                # scalar (broadcast) or list of `size`
        unit: m                   # a name from fmus/units.yaml, or a list of `size`
        description: device position
        relative_to: run_folder   # String parameters only: a folder inside the run folder (see below)

A String parameter with ``relative_to: run_folder`` names a folder for files the
unit writes (camera frames): the scenario gives a plain relative path, the runner
hands the unit that path inside the run folder, or "" (write nothing) for a run
kept in memory.

Value references are assigned in declaration order over all scalars
(one global counter), which is also the registration order pythonfmu uses.
"""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import yaml

from telecosim.errors import SpecError
from telecosim.fmus.contracts import CONTRACTS, contract_violations

FMUS_DIR = Path(__file__).resolve().parent
UNITS_FILE = FMUS_DIR / "units.yaml"
# the units are grouped by the part of the block diagram they are, whatever their language (KINDS)
ROLES = ("operator_side", "network", "robot_side")

TYPES = ("Real", "Integer", "Boolean", "String")   # String: parameters of Python units only
CAUSALITIES = ("parameter", "input", "output", "local")
KINDS = ("native", "python")
RELATIVE_TO = ("run_folder",)
VARIABLE_FIELDS = {"name", "type", "causality", "size", "start", "unit", "description", "relative_to", "min", "max",
                   "depends_on"}


@dataclasses.dataclass(frozen=True)
class Scalar:
    """One FMI scalar variable, after vector expansion."""

    name: str            # FMI name, e.g. "x_M[2]"
    base: str            # declared name, e.g. "x_M"
    index: int | None    # 0-based element index into the vector, None for scalars
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    start: Any
    unit: str | None
    description: str
    min: float | None = None
    max: float | None = None
    depends_on: tuple | None = None   # outputs: the declared input names it feeds through from (None: not said)


@dataclasses.dataclass(frozen=True)
class Variable:
    """A declared (possibly vector) variable."""

    name: str
    type: str
    causality: str
    size: int | None
    start: tuple | None
    unit: tuple | None
    description: str
    relative_to: str | None = None    # String parameters: "run_folder"
    min: float | None = None          # Real/Integer: the range a value must lie in (FMI min/max)
    max: float | None = None
    depends_on: tuple | None = None   # outputs: inputs they follow without a step (direct feedthrough)

    @property
    def length(self) -> int:
        return self.size or 1


@dataclasses.dataclass(frozen=True)
class UnitSpec:
    name: str
    kind: str
    description: str
    default_step: float
    default_stop: float
    variables: tuple[Variable, ...]
    source_dir: Path
    implements: tuple[str, ...] = ()   # contracts it meets (fmus/contracts.py), checked at load

    @property
    def scalars(self) -> tuple[Scalar, ...]:
        return expand(self.variables)

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)


def _fail(path, field, expected, got):
    raise SpecError(f"{path}: field '{field}': expected {expected}, got {got!r}")


def variability_of(type_: str, causality: str) -> str:
    """FMI 2.0 variability implied by type and causality.

    Parameters are 'fixed' (set before initialization only); non-Real signals
    are 'discrete' (FMI forbids 'continuous' for them — pythonfmu gets this wrong).
    """
    if causality == "parameter":
        return "fixed"
    return "continuous" if type_ == "Real" else "discrete"


def initial_of(causality: str, has_start: bool) -> str | None:
    if causality in ("parameter", "input"):
        return "exact" if causality == "parameter" else None
    return "exact" if has_start else "calculated"


def _as_tuple(value, size, path, field, kind):
    length = size or 1
    if isinstance(value, list):
        if len(value) != length:
            _fail(path, field, f"{length} values", value)
        values = tuple(value)
    else:
        values = (value,) * length
    for v in values:
        if not isinstance(v, kind):
            _fail(path, field, f"{kind.__name__ if isinstance(kind, type) else 'a value'}", v)
    return values


def _parse_variable(raw, path, i, known_units):
    where = f"variables[{i}]"
    if not isinstance(raw, dict):
        _fail(path, where, "a mapping", raw)
    name = raw.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        _fail(path, f"{where}.name", "an identifier", name)
    type_ = raw.get("type", "Real")
    if type_ not in TYPES:
        _fail(path, f"{where}.type", f"one of {TYPES}", type_)
    causality = raw.get("causality")
    if causality not in CAUSALITIES:
        _fail(path, f"{where}.causality", f"one of {CAUSALITIES}", causality)
    size = raw.get("size")
    if size is not None and (not isinstance(size, int) or size < 1):
        _fail(path, f"{where}.size", "a positive integer", size)
    description = raw.get("description")
    if not isinstance(description, str) or not description.strip():
        _fail(path, f"{where}.description", "a non-empty description", description)
    start = raw.get("start")
    if causality in ("parameter", "input") and start is None:
        _fail(path, f"{where}.start", f"a start value (required for {causality}s)", None)
    if type_ == "String" and (causality != "parameter" or size is not None):
        _fail(path, f"{where}.type", "String only for scalar parameters", type_)
    if start is not None:
        kind = {"Real": (int, float), "Integer": int, "Boolean": bool, "String": str}[type_]
        start = _as_tuple(start, size, path, f"{where}.start", kind)
        if type_ == "Real":
            start = tuple(float(s) for s in start)
    unit = raw.get("unit")
    if type_ == "Real":
        if unit is None:
            _fail(path, f"{where}.unit", "an SI unit (Real variables need one; use '1' if dimensionless)", None)
        unit = _as_tuple(unit, size, path, f"{where}.unit", str)
        for u in unit:
            if u not in known_units:
                _fail(path, f"{where}.unit", f"a unit defined in {UNITS_FILE.name}", u)
    elif unit is not None:
        _fail(path, f"{where}.unit", "no unit (only Real variables carry units)", unit)
    relative_to = raw.get("relative_to")
    if relative_to is not None and (relative_to not in RELATIVE_TO or type_ != "String"):
        _fail(path, f"{where}.relative_to", f"one of {RELATIVE_TO}, on a String parameter", relative_to)
    low, high = _range(raw, type_, start, path, where)
    depends_on = raw.get("depends_on")
    if depends_on is not None:
        if causality != "output" or not isinstance(depends_on, list) or not all(isinstance(d, str) for d in depends_on):
            _fail(path, f"{where}.depends_on", "on an output, a list of input names", depends_on)
        depends_on = tuple(depends_on)
    extra = set(raw) - VARIABLE_FIELDS
    if extra:
        _fail(path, where, f"only {'/'.join(sorted(VARIABLE_FIELDS))}", sorted(extra))
    return Variable(name, type_, causality, size, start, unit, description.strip(), relative_to, low, high,
                    depends_on)


def _range(raw, type_, start, path, where):
    """min/max of a Real or Integer variable: numbers, min <= max, the start value inside."""
    low, high = raw.get("min"), raw.get("max")
    for key, value in (("min", low), ("max", high)):
        if value is not None and (type_ not in ("Real", "Integer") or isinstance(value, bool)
                                  or not isinstance(value, (int, float))):
            _fail(path, f"{where}.{key}", "a number, on a Real or Integer variable", value)
    if low is not None and high is not None and low > high:
        _fail(path, f"{where}.max", f"at least min ({low})", high)
    for s in start or ():
        if (low is not None and s < low) or (high is not None and s > high):
            _fail(path, f"{where}.start", f"a value in [{low}, {high}]", s)
    return low, high


# libyaml's parser when PyYAML has it (the same documents, ~10x faster: a run parses every unit's spec).
_SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _safe_load(f):
    return yaml.load(f, Loader=_SAFE_LOADER)


def load_units() -> dict[str, dict[str, int]]:
    """SI unit table: name -> base-unit exponents (FMI 2.0 BaseUnit attributes)."""
    with open(UNITS_FILE, encoding="utf-8") as f:
        return _safe_load(f)


def load_spec(path: Path) -> UnitSpec:
    path = Path(path)
    return parsed_spec(path, path.read_text(encoding="utf-8"), UNITS_FILE.read_text(encoding="utf-8"))


@functools.lru_cache(maxsize=256)
def parsed_spec(path: Path, text: str, units_text: str) -> UnitSpec:
    """The declaration ``text`` of the file ``path`` (its units from the table ``units_text``), parsed and checked
    once per process for each text: a run asks for a unit's declaration several times (its build check, its
    run-folder parameters, the static checks), and a UnitSpec is immutable."""
    try:
        raw = _safe_load(text)
    except yaml.YAMLError as e:
        raise SpecError(f"{path}: malformed YAML: {e}") from None
    if not isinstance(raw, dict):
        _fail(path, "(top level)", "a mapping", raw)
    name = raw.get("name")
    if not isinstance(name, str) or not name.isidentifier() or name != path.parent.name:
        _fail(path, "name", f"an identifier equal to the folder name '{path.parent.name}'", name)
    kind = raw.get("kind")
    if kind not in KINDS:
        _fail(path, "kind", f"one of {KINDS}", kind)
    for field in ("default_step", "default_stop"):
        if not isinstance(raw.get(field), (int, float)) or raw[field] <= 0:
            _fail(path, field, "a positive number of seconds", raw.get(field))
    if not isinstance(raw.get("description"), str):
        _fail(path, "description", "a text", raw.get("description"))
    units = _safe_load(units_text)
    raws = raw.get("variables")
    if not isinstance(raws, list) or not raws:
        _fail(path, "variables", "a non-empty list", raws)
    variables = tuple(_parse_variable(v, path, i, units) for i, v in enumerate(raws))
    if kind == "native" and any(v.type == "String" for v in variables):
        _fail(path, "variables", "no String variables in a native unit (its C layer has none)", "String")
    inputs = {v.name for v in variables if v.causality == "input"}
    for i, v in enumerate(variables):
        unknown = sorted(set(v.depends_on or ()) - inputs)
        if unknown:
            _fail(path, f"variables[{i}].depends_on", "names of this unit's inputs", unknown)
    names = [v.name for v in variables]
    dupes = {n for n in names if names.count(n) > 1}
    if dupes:
        _fail(path, "variables", "unique names", sorted(dupes))
    implements = _contracts(raw.get("implements", []), variables, path)
    return UnitSpec(name, kind, raw["description"].strip(), float(raw["default_step"]),
                    float(raw["default_stop"]), variables, path.parent, implements)


def _contracts(raw, variables, path) -> tuple[str, ...]:
    """``implements:``: the contracts (fmus/contracts.py) the unit claims; each must be met."""
    if not isinstance(raw, list) or any(c not in CONTRACTS for c in raw):
        _fail(path, "implements", f"a list of contract names from {sorted(CONTRACTS)}", raw)
    for contract in raw:
        problems = contract_violations(contract, variables)
        if problems:
            _fail(path, "implements", f"the variables of the contract '{contract}' (docs/design.md §3.9)",
                  "; ".join(problems))
    return tuple(raw)


def expand(variables) -> tuple[Scalar, ...]:
    """Vector variables -> FMI scalars named ``name[1]..name[n]``, vr in order."""
    scalars = []
    for var in variables:
        variability = variability_of(var.type, var.causality)
        initial = initial_of(var.causality, var.start is not None)
        for k in range(var.length):
            scalars.append(Scalar(
                name=f"{var.name}[{k + 1}]" if var.size else var.name,
                base=var.name,
                index=k if var.size else None,
                vr=len(scalars),
                type=var.type,
                causality=var.causality,
                variability=variability,
                initial=initial,
                start=var.start[k] if var.start is not None else None,
                unit=var.unit[k] if var.unit is not None else None,
                description=var.description,
                min=var.min, max=var.max, depends_on=var.depends_on,
            ))
    return tuple(scalars)


def unit_declarations() -> list[Path]:
    """The unit.yaml of every project unit (fmus/<role>/<Name>/unit.yaml), sorted by path."""
    return sorted(p for role in ROLES for p in (FMUS_DIR / role).glob("*/unit.yaml"))


def project_spec(name: str) -> UnitSpec:
    """The declaration of the project unit ``name`` (fmus/<role>/<name>/unit.yaml)."""
    paths = [p for p in unit_declarations() if p.parent.name == name]
    if not paths:
        raise KeyError(f"no project unit named {name!r}")
    return load_spec(paths[0])


def all_specs(kind: str | None = None) -> list[UnitSpec]:
    """Every unit declared under fmus/<role>/ (of one ``kind``, or all), sorted by name."""
    specs = [load_spec(p) for p in unit_declarations()]
    return sorted((s for s in specs if kind in (None, s.kind)), key=lambda s: s.name)
