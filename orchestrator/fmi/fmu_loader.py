"""Load an FMU safely and drive it through fmpy's FMI 2.0 or 3.0 C interface.

An FMU is code: only the FMUs a scenario names are loaded, and the archive is
extracted by ``safe_extract``, which refuses absolute paths, ``..`` components
and links instead of silently rewriting them.

One :class:`LoadedUnit` drives both FMI versions; what differs (the C calls and their
arguments, the type names, the platform folder, when terminate is allowed) is an
:class:`FmiVersion` strategy, :data:`FMI2` or :data:`FMI3`, chosen from the
modelDescription's ``fmiVersion`` (:func:`fmi_version`). The master speaks FMI 2.0 type
names (Real, Integer, Boolean, String, Enumeration): :func:`normalize_types` renames an
FMI 3.0 modelDescription's Float64 and Int32 variables once it is read (so that a Float64
output connects to a Real input of an FMI 2.0 unit) and splits each array into its elements
(``m[1,2]``); the other FMI 3.0 types keep their names (orchestrator/fmi/types.py). Whatever
a scenario does not use never blocks loading: validation refuses only what is used and not
carried (a Clock itself, a variable of a clock telecosim does not activate). A unit whose periodic
Clocks the scenario uses is instantiated with ``eventModeUsed`` (``event_mode``) and given its events
through the Event Mode calls below (the master's ``execution.Simulation._event``).

The FMI state machines of both versions are followed to the end: a unit that returned Error or
Fatal, or never left Initialization Mode, is only freed (``close``); a unit's own request to
stop (FMI 3.0 ``terminateSimulation``, FMI 2.0 ``fmi2Discard`` with ``fmi2Terminated``) is
``stop_request``, not a failure.
"""
from __future__ import annotations

import io
import os
import re
import stat
import weakref
from ctypes import (POINTER, byref, c_bool, c_char_p, c_double, c_float, c_int, c_int8, c_int16, c_int32,
                    c_int64, c_size_t, c_uint8, c_uint16, c_uint32, c_uint64)
from dataclasses import dataclass
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np
from fmpy.fmi1 import FMICallException

from telecosim.errors import BadInput, UnsafeArchive

WARNING = 1    # statuses above it (discard, error, fatal, pending) fail the call (FMI 2.0 and 3.0)
DISCARD, ERROR = 2, 3   # from ERROR on (error, fatal) the unit may only be freed
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3   # fmi2StatusKind
STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")


MAX_INFLATED = 1 << 30            # bytes an FMU may unpack to (ours: < 1 MiB; a zip bomb: unbounded)
MAX_MODEL_DESCRIPTION = 16 << 20
IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class BadFmu(BadInput, ValueError):
    """An FMU archive that cannot be loaded: says what is wrong with it."""


def _check_entry(fmu_path: Path, info: zipfile.ZipInfo, root: Path, links_below_root: bool = True) -> None:
    """Refuse an entry that would land outside ``root`` (absolute, ``..``, a drive) or is a link. With
    ``links_below_root`` (``root`` held files before: one of them may be a link out) the entry's path is
    also resolved on disk; without, the checks by name are exact (zipfile writes no links)."""
    name = info.filename
    pure = PurePosixPath(name.replace("\\", "/"))
    if pure.is_absolute() or ".." in pure.parts or (pure.parts and pure.parts[0].endswith(":")):
        raise UnsafeArchive(f"{fmu_path}: entry '{name}' escapes the extraction folder")
    if stat.S_ISLNK(info.external_attr >> 16):
        raise UnsafeArchive(f"{fmu_path}: entry '{name}' is a symbolic link")
    if not links_below_root:
        return
    dest = (root / pure).resolve()
    if root != dest and root not in dest.parents:
        raise UnsafeArchive(f"{fmu_path}: entry '{name}' escapes the extraction folder")


def _open_archive(fmu_path: Path, data: bytes | None = None) -> zipfile.ZipFile:
    """The archive at ``fmu_path``, or in ``data`` (its bytes, read once: what was hashed is what is opened)."""
    source = fmu_path if data is None else io.BytesIO(data)
    if not zipfile.is_zipfile(source):
        raise BadFmu(f"{fmu_path}: not a zip archive (an FMU is one), or truncated")
    try:
        return zipfile.ZipFile(source)
    except (zipfile.BadZipFile, OSError) as e:
        raise BadFmu(f"{fmu_path}: a damaged zip archive ({e})") from None


def inspect_archive(fmu_path: Path) -> None:
    """The checks a loadable FMU passes, without unpacking it: safe entries within the size
    bound, a plain modelDescription.xml (no DTD: no entity expansion), and, once that is
    parsed (``check_model_description``), a binary for this platform."""
    with _open_archive(fmu_path) as zf:
        root = Path("/nonexistent-root")
        total = 0
        for info in zf.infolist():
            _check_entry(fmu_path, info, root, links_below_root=False)
            total += info.file_size
        if total > MAX_INFLATED:
            raise BadFmu(f"{fmu_path}: unpacks to {total / 2**20:.0f} MiB, more than the "
                         f"{MAX_INFLATED / 2**20:.0f} MiB an FMU may take")
        try:
            info = zf.getinfo("modelDescription.xml")
        except KeyError:
            raise BadFmu(f"{fmu_path}: no modelDescription.xml at the top of the archive") from None
        if info.file_size > MAX_MODEL_DESCRIPTION:
            raise BadFmu(f"{fmu_path}: modelDescription.xml is {info.file_size / 2**20:.0f} MiB")
        document = zf.read(info)
    _check_version(fmu_path, plain_fmi_version(fmu_path, document))


def plain_fmi_version(fmu_path: Path, document: bytes):
    """The fmiVersion of a modelDescription.xml read whole by expat, which stops at a DTD or an entity
    declaration wherever it is (before anything is expanded: FMI allows neither, and fmpy's parser would
    expand them); None if the root element has no fmiVersion."""
    from xml.parsers import expat

    def refuse(*_):
        raise BadFmu(f"{fmu_path}: modelDescription.xml declares a DTD or entities (FMI allows neither)")

    found = []
    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = parser.EntityDeclHandler = parser.ExternalEntityRefHandler = refuse
    parser.StartElementHandler = lambda name, attributes: found or found.append(attributes.get("fmiVersion"))
    try:
        parser.Parse(document, True)
    except expat.ExpatError as e:
        raise BadFmu(f"{fmu_path}: malformed modelDescription.xml ({e})") from None
    return found[0] if found else None


def _check_version(fmu_path: Path, version) -> None:
    if version not in ("2.0", "3.0"):
        raise BadFmu(f"{fmu_path}: fmiVersion {version!r}; telecosim loads FMI 2.0 and 3.0 FMUs")


@dataclass(frozen=True)
class FmiVersion:
    """What a host does differently for one FMI version; :class:`LoadedUnit` and the blocks do the rest.

    ``functions`` maps a type name (the master's FMI 2.0 names, and for 3.0 the native ones) to the
    suffix of its fmiXGet/Set functions and their ctypes element (None: String, char pointers).
    """
    version: str
    prefix: str                    # of the C functions: fmi2DoStep, fmi3DoStep
    platform_dir: str              # where the binary for this platform is in the archive
    token: str                     # the modelDescription attribute passed back at instantiation
    other_interfaces: str          # what an FMU without Co-Simulation offers (said when refusing it)
    functions: dict
    counts_values: bool            # 3.0's get/set take nValues after the values
    numbers: tuple                 # the suffixes of the numeric get/set calls, in the order outputs are held

    def setters(self) -> tuple[str, ...]:
        """The fmiXSet suffixes in the order set_named calls them."""
        return tuple(dict.fromkeys(suffix for suffix, _ in self.functions.values()))

    def call(self, type_: str) -> str:
        """The suffix of the fmiXGet/Set functions of a variable of ``type_`` (an Enumeration: 2.0 Integer,
        3.0 Int64): a unit's variables are read and written in blocks of one suffix."""
        return self.functions[type_][0]

    def stop_request(self, unit: "LoadedUnit", status: int, t: float, h: float):
        """(time, reason) if the step's ``status`` and outputs say that the FMU asks to end the simulation."""
        raise NotImplementedError

    def slave(self, md, extract_dir: Path, name: str):
        raise NotImplementedError

    def instantiate(self, unit: "LoadedUnit") -> tuple:
        """Instantiate ``unit.slave`` routing its messages to ``unit.record``; returns the arguments
        fmiXDoStep takes after (instance, t, h) and the flag a 3.0 step raises to end the run (or None)."""
        raise NotImplementedError

    def enter_initialization(self, slave, start: float, stop: float) -> None:
        raise NotImplementedError


class _Fmi2(FmiVersion):
    def slave(self, md, extract_dir, name):
        from fmpy.fmi2 import FMU2Slave
        return FMU2Slave(guid=md.guid, unzipDirectory=str(extract_dir),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def instantiate(self, unit):
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
        def logger(component, instance_name, status, category, message):
            text = message.decode("utf-8", errors="replace") if message else ""
            name = instance_name.decode("utf-8", errors="replace") if instance_name else unit.name
            _LIVE.get(name, unit).record(_status(status), text)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        try:   # fmpy's C proxy formats the printf-style varargs of FMU log calls
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(callbacks))
        except Exception:  # noqa: BLE001 — without it, messages arrive unformatted
            pass
        unit._callbacks = callbacks   # keep alive: the FMU holds a pointer to it
        _LIVE[unit.name] = unit
        unit.slave.instantiate(loggingOn=False, callbacks=callbacks)
        return (1,), None             # noSetFMUStatePriorToCurrentPoint = true

    def enter_initialization(self, slave, start, stop):
        slave.setupExperiment(startTime=start, stopTime=stop)
        slave.enterInitializationMode()

    def stop_request(self, unit, status, t, h):
        """fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated): the FMU asks to stop (the Reference FMUs' Stair);
        the time it reached is its fmi2LastSuccessfulTime (the step's end if it does not say)."""
        if status != DISCARD:
            return None
        flag, reached = c_int(), c_double()
        query = raw_function(unit.slave, "fmi2GetBooleanStatus")
        if query(unit.slave.component, FMI2_TERMINATED, byref(flag)) > WARNING or not flag.value:
            return None
        when = raw_function(unit.slave, "fmi2GetRealStatus")
        time = reached.value if when(unit.slave.component, FMI2_LAST_SUCCESSFUL_TIME, byref(reached)) <= WARNING \
            else t + h
        return time, "asked to end the simulation (fmi2DoStep returned fmi2Discard, fmi2Terminated is true)"


class _Fmi3(FmiVersion):
    def slave(self, md, extract_dir, name):
        from fmpy.fmi3 import FMU3Slave
        return FMU3Slave(guid=md.instantiationToken, unzipDirectory=str(extract_dir),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def instantiate(self, unit):
        def log_message(environment, status, category, message):   # plain text, one callback per instance
            unit.record(_status(status), message.decode("utf-8", errors="replace") if message else "")
        unit.slave.instantiate(loggingOn=False, eventModeUsed=unit.event_mode, earlyReturnAllowed=False,
                               logMessage=log_message)
        # eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime
        out = (c_bool(), c_bool(), c_bool(), c_double())
        unit._step_out = out          # keep alive: fmi3DoStep writes through the pointers
        return (True, *(byref(x) for x in out)), out[1]

    def enter_initialization(self, slave, start, stop):
        slave.enterInitializationMode(startTime=start, stopTime=stop)   # the 3.0 call carries the experiment

    def stop_request(self, unit, status, t, h):
        """fmi3DoStep's terminateSimulation: the FMU asks to stop at the step's end (its lastSuccessfulTime)."""
        if status > WARNING or not unit._step_out[1].value:
            return None
        return unit._step_out[3].value, "asked to end the simulation (fmi3DoStep set terminateSimulation)"


#: An Enumeration is an fmi2Integer; a Boolean an fmi2Boolean, a C int.
FMI2 = _Fmi2("2.0", "fmi2", "binaries/linux64", "guid", "Model Exchange",
             {"Real": ("Real", c_double), "Integer": ("Integer", c_int), "Enumeration": ("Integer", c_int),
              "Boolean": ("Boolean", c_int), "String": ("String", None)},
             counts_values=False, numbers=("Real", "Integer", "Boolean"))
#: FMI 3.0 stores an Enumeration as an Int64; Binary values are byte strings (held in Python, like Strings).
FMI3 = _Fmi3("3.0", "fmi3", "binaries/x86_64-linux", "instantiationToken",
             "FMI 3.0 Model Exchange or Scheduled Execution",
             {"Real": ("Float64", c_double), "Float64": ("Float64", c_double), "Float32": ("Float32", c_float),
              "Int8": ("Int8", c_int8), "UInt8": ("UInt8", c_uint8), "Int16": ("Int16", c_int16),
              "UInt16": ("UInt16", c_uint16), "Integer": ("Int32", c_int32), "Int32": ("Int32", c_int32),
              "UInt32": ("UInt32", c_uint32), "Int64": ("Int64", c_int64), "UInt64": ("UInt64", c_uint64),
              "Enumeration": ("Int64", c_int64), "Boolean": ("Boolean", c_bool), "String": ("String", None),
              "Binary": ("Binary", None)},
             counts_values=True, numbers=("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                                          "UInt32", "Int64", "UInt64", "Boolean"))
VERSIONS = {fmi.version: fmi for fmi in (FMI2, FMI3)}

#: FMI 3.0 type -> the FMI 2.0 name the master uses (Real and Integer: already renamed; idempotent).
AS_FMI2 = {"Float64": "Real", "Int32": "Integer"}


def _status(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


def fmi_version(fmu_path: Path | str, md) -> FmiVersion:
    """The strategy of the modelDescription's ``fmiVersion``; refuses a version telecosim does not load."""
    version = getattr(md, "fmiVersion", None)
    _check_version(fmu_path, version)
    return VERSIONS[version]


def check_model_description(fmu_path: Path, md) -> None:
    """Co-Simulation (FMI 2.0 or 3.0) with its instantiation token, a plain model identifier and a binary
    for this platform."""
    fmi = fmi_version(fmu_path, md)
    check_token(fmu_path, fmi.token, getattr(md, fmi.token, None))
    if md.coSimulation is None:
        raise BadFmu(f"{fmu_path}: no Co-Simulation interface ({fmi.other_interfaces} only)")
    check_binary(fmu_path, md.coSimulation.modelIdentifier, fmi.platform_dir)


def normalize_types(md, fmu_path: Path | str = "") -> None:
    """An FMI 3.0 modelDescription in the master's terms, in place: Float64 is Real, Int32 Integer (the FMI 2.0
    names), and each array is replaced by its elements (:func:`array_elements`). Nothing is refused here:
    a variable the scenario does not use never matters (resolve.py refuses what is used and not carried).
    Clocks get the intervalDecimal and shiftDecimal fmpy leaves unread (:func:`clock_attributes`)."""
    variables = []
    for v in md.modelVariables:
        v.type = AS_FMI2.get(v.type, v.type)
        variables += array_elements(v) if getattr(v, "dimensions", None) else [v]
    md.modelVariables[:] = variables
    clocks = [v for v in variables if v.type == "Clock"]
    if clocks and Path(fmu_path).is_file():
        declared = clock_attributes(Path(fmu_path))
        for v in clocks:
            v.intervalDecimal, v.shiftDecimal = declared.get(v.valueReference, (None, None))


def clock_attributes(fmu_path: Path) -> dict:
    """valueReference -> (intervalDecimal, shiftDecimal) of each Clock in the archive's modelDescription.xml
    (floats; None where not declared), read by expat (no DTD: inspect_archive refused one)."""
    from xml.parsers import expat

    found = {}

    def start(name, attributes):
        if name == "Clock" and "valueReference" in attributes:
            try:
                found[int(attributes["valueReference"])] = tuple(
                    float(attributes[key]) if key in attributes else None for key in ("intervalDecimal", "shiftDecimal"))
            except ValueError:
                raise BadFmu(f"{fmu_path}: Clock {attributes.get('name')!r} has a malformed valueReference, "
                             f"intervalDecimal or shiftDecimal (numbers expected)") from None

    parser = expat.ParserCreate()
    parser.StartElementHandler = start
    with _open_archive(fmu_path) as zf:
        parser.Parse(zf.read("modelDescription.xml"), True)
    return found


def array_elements(array) -> list:
    """The elements of an FMI 3.0 array variable as scalars named ``a[i]`` (``a[i,j]``, 1-based, row-major: the
    order of its values in a get/set call). Each shares the array's value reference and knows its ``element``
    (the position among the ``array_size`` values) and its ``array`` (the array's name). The shape is the
    dimensions' start values, a structural parameter's included (telecosim never changes one: it does not
    enter Configuration Mode)."""
    shape = tuple(int(n) for n in array.shape)
    starts = str(array.start).split() if array.start not in (None, "") else []
    size = int(np.prod(shape))
    return [ArrayElement(array, f"{array.name}[{','.join(str(i + 1) for i in index)}]", k, size,
                         starts[k] if k < len(starts) else (starts[0] if len(starts) == 1 else None))
            for k, index in enumerate(np.ndindex(*shape))]


class ArrayElement:
    """One element of an FMI 3.0 array variable: the array's attributes (type, causality, unit, value reference,
    ...) but its own name, position (``element``) and start value."""

    def __init__(self, array, name: str, element: int, array_size: int, start):
        self._array = array
        self.name, self.element, self.array_size, self.start = name, element, array_size, start
        self.array, self.dimensions, self.shape = array.name, [], None

    def __getattr__(self, attribute):
        return getattr(self._array, attribute)

    @property
    def type(self):
        return self._array.type


def check_token(fmu_path: Path, attribute: str, value) -> None:
    """The string a host passes back at instantiation (2.0: ``guid``, 3.0: ``instantiationToken``), which FMI
    requires: without it the binary cannot check that it was given its own modelDescription."""
    if not isinstance(value, str) or not value.strip():
        raise BadFmu(f"{fmu_path}: modelDescription.xml has no {attribute} (the <fmiModelDescription> attribute "
                     "FMI requires, passed to the binary at instantiation)")


def check_binary(fmu_path: Path, ident, platform_dir: str) -> None:
    """A plain C model identifier whose ELF shared library is in ``platform_dir`` (FMI 2.0 and 3.0)."""
    if not isinstance(ident, str) or not IDENTIFIER.fullmatch(ident):
        raise BadFmu(f"{fmu_path}: modelIdentifier {ident!r} is not a plain C identifier")
    binary = f"{platform_dir}/{ident}.so"
    with _open_archive(fmu_path) as zf:
        try:
            with zf.open(binary) as f:
                magic = f.read(4)
        except KeyError:
            raise BadFmu(f"{fmu_path}: no {binary} (the FMU has no binary for this platform)") from None
        except (zipfile.BadZipFile, OSError) as e:
            raise BadFmu(f"{fmu_path}: {binary} cannot be read ({e})") from None
    if magic != b"\x7fELF":
        raise BadFmu(f"{fmu_path}: {binary} is not an ELF shared library")


def safe_extract(fmu_path: Path, target: Path, data: bytes | None = None) -> Path:
    """Extract `fmu_path` (or its bytes, ``data``) into `target` (should be empty or absent), refusing traversal.
    Into a folder that holds files already, every entry's destination is resolved on disk (a file there may be a
    link out); into an empty one the checks by name suffice, which saves ~5 ms of a Python FMU's ~80 entries."""
    target = Path(target)
    target.mkdir(parents=True, exist_ok=True)
    root = target.resolve()
    with os.scandir(root) as entries:
        links_below_root = any(True for _ in entries)
    with _open_archive(fmu_path, data) as zf:
        for info in zf.infolist():
            _check_entry(fmu_path, info, root, links_below_root)
        zf.extractall(root)
    return root


# fmpy's C logger proxy (which formats the FMI 2.0 FMUs' printf-style messages) keeps ONE callback
# for the whole process: the last unit instantiated receives every unit's messages. Each
# message names its instance, so the callback routes it to the live unit of that name.
_LIVE: "weakref.WeakValueDictionary[str, LoadedUnit]" = weakref.WeakValueDictionary()


def load_unit(name: str, interface, extract_dir: Path, log) -> "LoadedUnit":
    """The unit of ``interface`` (FMI 2.0 or 3.0, from its modelDescription) extracted in ``extract_dir``."""
    return LoadedUnit(name, interface, extract_dir, log)


class LoadedUnit:
    """One instantiated Co-Simulation FMU (FMI 2.0 or 3.0: ``fmi``) with vectorised get/set by value reference.

    It follows its version's state machine: ``initialized`` once it has left Initialization Mode, ``failed`` once
    a call returned Error or Fatal; ``close`` terminates only an initialized unit that has not failed (FMI 2.0
    and 3.0 forbid fmiXTerminate in Initialization Mode and after Error or Fatal) and always frees it."""

    def __init__(self, name: str, interface, extract_dir: Path, log):
        md = interface.md
        self.name = name
        self.md = md
        self.fmi = fmi_version(getattr(interface, "fmu_path", name), md)
        self._log = log
        self.slave = self.fmi.slave(md, extract_dir, name)
        self.instantiated = False
        self.initialized = False
        self.failed = False
        self.stop_request: tuple[float, str] | None = None    # (time, reason): the FMU asked to end the run
        self.messages: list[str] = []
        self.event_mode = False      # FMI 3.0 eventModeUsed: the scenario uses its clocks (set before instantiate)

    def record(self, label: str, text: str) -> None:
        """A message of this unit: kept (the failure report quotes the last) and passed on."""
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def note_status(self, status: int) -> None:
        """A call returned ``status``: from Error on, the unit may only be freed."""
        if status >= ERROR:
            self.failed = True

    def _guarded(self, call, *args, **kwargs):
        """An fmpy call (which raises FMICallException above Warning), the unit's state kept."""
        try:
            return call(*args, **kwargs)
        except FMICallException as e:
            self.note_status(getattr(e, "status", ERROR))
            raise

    def instantiate(self):
        self._step_tail, self._terminate_requested = self.fmi.instantiate(self)
        self.instantiated = True
        self._do_step = raw_function(self.slave, f"{self.fmi.prefix}DoStep")
        self._component = self.slave.component

    def begin_initialization(self, start: float, stop: float, values: dict):
        """Set up the experiment, enter initialization mode, set parameters and start values."""
        self._guarded(self.fmi.enter_initialization, self.slave, start, stop)
        self.set_named(values)

    def end_initialization(self):
        self._guarded(self.slave.exitInitializationMode)
        self.initialized = True      # close() terminates from here on (in Initialization Mode: FreeInstance only)

    def set_named(self, values: dict):
        """Parameters and start values by FMI name (Enumerations as their integer, Strings as text, Binary as
        bytes); array elements are set with their whole array (the elements not given keep their start)."""
        by_name = {v.name: v for v in self.md.modelVariables}
        groups: dict[str, tuple[list, list]] = {suffix: ([], []) for suffix in self.fmi.setters()}
        arrays: dict[int, list] = {}
        for name, value in values.items():
            var = by_name[name]
            if getattr(var, "array", None) is None:
                vrs, vals = groups[self.fmi.call(var.type)]
                vrs.append(var.valueReference)
                vals.append(value)
                continue
            if var.valueReference not in arrays:
                elements = [v for v in self.md.modelVariables if getattr(v, "array", None) == var.array]
                arrays[var.valueReference] = [var.type, [_typed_start(v) for v in elements]]
            arrays[var.valueReference][1][var.element] = value
        for vr, (type_, whole) in arrays.items():
            self._guarded(getattr(self.slave, f"set{self.fmi.call(type_)}"), [vr], whole)
        for suffix, (vrs, vals) in groups.items():
            if vrs:
                self._guarded(getattr(self.slave, f"set{suffix}"), vrs, vals)

    def block(self, type_: str, vrs: list[int], buffer: np.ndarray | None = None, variables=None):
        """A Block of ``vrs`` (all of one get/set suffix); ``variables`` (the scalars, same order) when some are
        array elements: the block then reads and writes their whole arrays."""
        if variables is not None and any(getattr(v, "array", None) is not None for v in variables):
            return ArrayBlock(self, type_, variables, buffer)
        if type_ == "String":
            return StringBlock(self.slave, vrs, self.fmi, self)
        if type_ == "Binary":
            return BinaryBlock(self.slave, vrs, self)
        return Block(self.slave, type_, vrs, buffer, self.fmi, self)

    def block_of(self, name: str):
        """A Block of one variable by name (a test's or an observer's look)."""
        var = next(v for v in self.md.modelVariables if v.name == name)
        return self.block(var.type, [var.valueReference], variables=[var])

    def do_step(self, t: float, h: float):
        """One step; an FMU's own request to end the simulation is ``stop_request`` (not a failure)."""
        status = self._do_step(self._component, t, h, *self._step_tail)
        request = self.fmi.stop_request(self, status, t, h)
        if request is not None:
            self.stop_request = request
            return
        if status > WARNING:
            self.note_status(status)
            raise FMICallException(function=f"{self.fmi.prefix}DoStep", status=status)

    # ------------------------------------------------------------ FMI 3.0 Event Mode and Clocks

    def _checked(self, function: str, *args) -> None:
        status = raw_function(self.slave, function)(self._component, *args)
        if status > WARNING:
            self.note_status(status)
            raise FMICallException(function=function, status=status)

    def event_needed(self) -> bool:
        """The last fmi3DoStep's eventHandlingNeeded."""
        return bool(self._step_out[0].value)

    def enter_event_mode(self) -> None:
        self._checked("fmi3EnterEventMode")

    def enter_step_mode(self) -> None:
        self._checked("fmi3EnterStepMode")

    def set_clocks(self, vrs: list[int]) -> None:
        """Activate the input Clocks ``vrs`` (in Event Mode)."""
        self._checked("fmi3SetClock", (c_uint32 * len(vrs))(*vrs), len(vrs), (c_bool * len(vrs))(*[True] * len(vrs)))

    def active_clocks(self, vrs: list[int]) -> list[bool]:
        """fmi3GetClock (in Event Mode): which of the output Clocks ``vrs`` the FMU raised."""
        values = (c_bool * len(vrs))()
        self._checked("fmi3GetClock", (c_uint32 * len(vrs))(*vrs), len(vrs), values)
        return list(values)

    def update_discrete_states(self) -> tuple[bool, bool]:
        """One fmi3UpdateDiscreteStates: (discreteStatesNeedUpdate, terminateSimulation)."""
        flags = [c_bool() for _ in range(5)]
        next_time = c_double()
        self._checked("fmi3UpdateDiscreteStates", *(byref(f) for f in flags), byref(next_time))
        return flags[0].value, flags[1].value

    def set_intervals(self, vrs: list[int], intervals: list[float]) -> None:
        """fmi3SetIntervalDecimal (fixed clocks, in Initialization Mode)."""
        self._checked("fmi3SetIntervalDecimal", (c_uint32 * len(vrs))(*vrs), len(vrs),
                      (c_double * len(vrs))(*intervals))

    def get_intervals(self, vrs: list[int]) -> list[tuple[float, int]]:
        """fmi3GetIntervalDecimal: (interval, qualifier) per clock (qualifier 0: not yet known)."""
        intervals, qualifiers = (c_double * len(vrs))(), (c_int * len(vrs))()
        self._checked("fmi3GetIntervalDecimal", (c_uint32 * len(vrs))(*vrs), len(vrs), intervals, qualifiers)
        return list(zip(intervals, qualifiers))

    def close(self):
        """Terminate (only where the state machine allows it) and free, tolerating a unit that already failed."""
        try:
            if self.initialized and not self.failed:
                self.slave.terminate()
        except Exception:  # noqa: BLE001 — a unit may still refuse terminate; free it anyway
            pass
        try:
            if self.instantiated:
                self.slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass
        self.instantiated = self.initialized = False
        if _LIVE.get(self.name) is self:
            del _LIVE[self.name]


def _typed_start(variable):
    """A variable's declared start as the Python value its setter takes (0 when it declares none)."""
    start = variable.start
    if variable.type in ("Real", "Float32"):
        return float(start) if start not in (None, "") else 0.0
    if variable.type == "Boolean":
        return str(start).lower() in ("true", "1")
    if variable.type in ("String",):
        return start or ""
    if variable.type == "Binary":
        return bytes.fromhex(start) if isinstance(start, str) else (start or b"")
    return int(float(start)) if start not in (None, "") else 0


class Block:
    """Preallocated buffers for getting/setting a fixed set of same-typed variables.

    Calls the FMI C functions directly (the raw ctypes functions, not fmpy's
    logging wrappers) with ctypes arrays made once, so the per-step cost is
    one foreign call. ``view`` is a numpy view of the buffer; ``buffer`` may be
    given (a float64 numpy array for a Real block) to read straight into it.
    ``type`` is the suffix of the fmiXGet/Set functions (FMI 2.0: an Enumeration
    is read and written as an Integer; FMI 3.0: Real is Float64, Integer Int32).
    """

    def __init__(self, slave, type_: str, vrs: list[int], buffer: np.ndarray | None = None, fmi: FmiVersion = FMI2,
                 owner: LoadedUnit | None = None, n_values: int | None = None):
        self.type, element = fmi.functions[type_]
        self.slave = slave
        self.owner = owner                     # told of an Error or Fatal status (its state machine)
        self.n = len(vrs)
        values = self.n if n_values is None else n_values    # more than n when arrays are read whole
        self.vr = (c_uint32 * self.n)(*vrs)
        ctype = element * values
        self.buf = ctype() if buffer is None else ctype.from_buffer(buffer)
        self.view = np.ctypeslib.as_array(self.buf)
        self._names = (f"{fmi.prefix}Get{self.type}", f"{fmi.prefix}Set{self.type}")
        self._get = raw_function(slave, self._names[0])
        self._set = raw_function(slave, self._names[1])
        self._component = slave.component
        self._args = (self._component, self.vr, self.n, self.buf) + ((values,) if fmi.counts_values else ())

    def _failed(self, which: int, status: int):
        if self.owner is not None:
            self.owner.note_status(status)
        raise FMICallException(function=self._names[which], status=status)

    def read(self) -> np.ndarray:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(*self._args)
        if status > WARNING:
            self._failed(0, status)
        return self.view

    def get(self) -> np.ndarray:
        """Current values as float64 (a fresh array)."""
        return self.read().astype(float)

    def write(self) -> None:
        """Send the values held in ``view``."""
        status = self._set(*self._args)
        if status > WARNING:
            self._failed(1, status)

    def set(self, values) -> None:
        self.view[:] = values
        self.write()


class ArrayBlock:
    """A Block over scalars some of which are elements of FMI 3.0 arrays: each array is read and written whole
    (one value reference, all its values), ``view`` holds the chosen elements. Writing some elements of an
    input array sends the others as the unit holds them (read once, before the first write)."""

    def __init__(self, unit: LoadedUnit, type_: str, variables: list, buffer: np.ndarray | None = None):
        arrays: dict[int, int] = {}                 # value reference -> values it holds, in order of first use
        for v in variables:
            arrays.setdefault(v.valueReference, getattr(v, "array_size", 1))
        offsets = dict(zip(arrays, np.cumsum([0, *arrays.values()])[:-1].tolist()))
        self.select = np.array([offsets[v.valueReference] + getattr(v, "element", 0) for v in variables])
        self.whole = Block(unit.slave, type_, list(arrays), None, unit.fmi, unit, n_values=sum(arrays.values()))
        self.type, self.n = self.whole.type, len(variables)
        self.view = np.zeros(self.n, dtype=self.whole.view.dtype) if buffer is None else buffer[:self.n]
        self._others_known = False

    def read(self) -> np.ndarray:
        self.view[:] = self.whole.read()[self.select]
        self._others_known = True
        return self.view

    def get(self) -> np.ndarray:
        return self.read().astype(float)

    def write(self) -> None:
        if not self._others_known:
            self.whole.read()
            self._others_known = True
        self.whole.view[self.select] = self.view
        self.whole.write()

    def set(self, values) -> None:
        self.view[:] = values
        self.write()


class StringBlock:
    """Getting/setting a fixed set of String variables: ``view`` is a list of Python str.

    fmiXGetString returns pointers into the FMU's memory, valid until its next call: they
    are decoded (UTF-8) at once. fmiXSetString gets UTF-8 copies the FMU must copy in turn.
    """

    type = "String"

    def __init__(self, slave, vrs: list[int], fmi: FmiVersion = FMI2, owner: LoadedUnit | None = None):
        self.slave = slave
        self.owner = owner
        self.n = len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        self._array = c_char_p * self.n
        self.buf = self._array()
        self.view: list[str] = [""] * self.n
        self._names = (f"{fmi.prefix}GetString", f"{fmi.prefix}SetString")
        self._get = raw_function(slave, self._names[0])
        self._set = raw_function(slave, self._names[1])
        self._component = slave.component
        self._counts = (self.n,) if fmi.counts_values else ()

    def read(self) -> list:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(self._component, self.vr, self.n, self.buf, *self._counts)
        if status > WARNING:
            self._failed(0, status)
        self.view[:] = [(b or b"").decode("utf-8", errors="replace") for b in self.buf]
        return self.view

    def get(self) -> list:
        return list(self.read())

    def write(self) -> None:
        """Send the values held in ``view``."""
        values = self._array(*(str(v).encode("utf-8") for v in self.view))
        status = self._set(self._component, self.vr, self.n, values, *self._counts)
        if status > WARNING:
            self._failed(1, status)

    _failed = Block._failed

    def set(self, values) -> None:
        self.view[:] = list(values)
        self.write()


class BinaryBlock(StringBlock):
    """Getting/setting FMI 3.0 Binary variables: ``view`` is a list of Python bytes (copied at once: the FMU's
    pointers are valid until its next call)."""

    type = "Binary"

    def __init__(self, slave, vrs: list[int], owner: LoadedUnit | None = None):
        from fmpy.fmi3 import fmi3Binary    # fmpy's pointer type, as its argtypes declare it
        self.slave, self.owner, self.n = slave, owner, len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        self._array, self.sizes = fmi3Binary * self.n, (c_size_t * self.n)()
        self.buf = self._array()
        self.view: list[bytes] = [b""] * self.n
        self._names = ("fmi3GetBinary", "fmi3SetBinary")
        self._get, self._set = (raw_function(slave, name) for name in self._names)
        self._component = slave.component

    def read(self) -> list:
        status = self._get(self._component, self.vr, self.n, self.sizes, self.buf, self.n)
        if status > WARNING:
            self._failed(0, status)
        self.view[:] = [bytes(self.buf[k][:self.sizes[k]]) if self.sizes[k] else b"" for k in range(self.n)]
        return self.view

    def write(self) -> None:
        data = [bytes(v) for v in self.view]
        keep = [(c_uint8 * max(len(d), 1)).from_buffer_copy(d or b"\0") for d in data]
        values = self._array(*(ctypes_cast(k) for k in keep))
        sizes = (c_size_t * self.n)(*(len(d) for d in data))
        status = self._set(self._component, self.vr, self.n, sizes, values, self.n)
        if status > WARNING:
            self._failed(1, status)


def ctypes_cast(buffer):
    """A pointer to the bytes of a ctypes array, as fmi3Binary (a pointer to fmi3Byte)."""
    from ctypes import cast
    return cast(buffer, POINTER(c_uint8))


def raw_function(slave, name: str):
    """The ctypes function of the FMU's binary (argument types as fmpy declared them).

    fmpy's per-call wrapper (optional call logging, status check) costs a few µs per
    call; at ~10^5 calls per simulated second that was the master's largest overhead.
    The status is checked by the caller instead.
    """
    functions = getattr(slave, "_functions", None)
    return functions[name] if functions and name in functions else getattr(slave, name)
