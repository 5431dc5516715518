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
output connects to a Real input of an FMI 2.0 unit) and refuses what the master cannot
carry (Float32, Int8..UInt64, Binary, Clock, arrays).
"""
from __future__ import annotations

import os
import re
import stat
import weakref
from ctypes import byref, c_bool, c_char_p, c_double, c_int, c_int32, c_int64, c_uint32
from dataclasses import dataclass
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np
from fmpy.fmi1 import FMICallException

from telecosim.errors import BadInput, UnsafeArchive

WARNING = 1    # statuses above it (discard, error, fatal, pending) fail the call (FMI 2.0 and 3.0)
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


def _open_archive(fmu_path: Path) -> zipfile.ZipFile:
    if not zipfile.is_zipfile(fmu_path):
        raise BadFmu(f"{fmu_path}: not a zip archive (an FMU is one), or truncated")
    try:
        return zipfile.ZipFile(fmu_path)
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
    terminates_in_initialization: bool   # 3.0 allows fmi3Terminate in initialization mode; 2.0 only free

    def setters(self) -> tuple[str, ...]:
        """The fmiXSet suffixes in the order set_named calls them."""
        return tuple(dict.fromkeys(suffix for suffix, _ in self.functions.values()))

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


class _Fmi3(FmiVersion):
    def slave(self, md, extract_dir, name):
        from fmpy.fmi3 import FMU3Slave
        return FMU3Slave(guid=md.instantiationToken, unzipDirectory=str(extract_dir),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def instantiate(self, unit):
        def log_message(environment, status, category, message):   # plain text, one callback per instance
            unit.record(_status(status), message.decode("utf-8", errors="replace") if message else "")
        unit.slave.instantiate(loggingOn=False, eventModeUsed=False, earlyReturnAllowed=False,
                               logMessage=log_message)
        # eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime
        out = (c_bool(), c_bool(), c_bool(), c_double())
        unit._step_out = out          # keep alive: fmi3DoStep writes through the pointers
        return (True, *(byref(x) for x in out)), out[1]

    def enter_initialization(self, slave, start, stop):
        slave.enterInitializationMode(startTime=start, stopTime=stop)   # the 3.0 call carries the experiment


#: An Enumeration is an fmi2Integer; a Boolean an fmi2Boolean, a C int.
FMI2 = _Fmi2("2.0", "fmi2", "binaries/linux64", "guid", "Model Exchange",
             {"Real": ("Real", c_double), "Integer": ("Integer", c_int), "Enumeration": ("Integer", c_int),
              "Boolean": ("Boolean", c_int), "String": ("String", None)},
             counts_values=False, terminates_in_initialization=False)
#: FMI 3.0 stores an Enumeration as an Int64.
FMI3 = _Fmi3("3.0", "fmi3", "binaries/x86_64-linux", "instantiationToken",
             "FMI 3.0 Model Exchange or Scheduled Execution",
             {"Real": ("Float64", c_double), "Float64": ("Float64", c_double), "Integer": ("Int32", c_int32),
              "Int32": ("Int32", c_int32), "Enumeration": ("Int64", c_int64), "Boolean": ("Boolean", c_bool),
              "String": ("String", None)},
             counts_values=True, terminates_in_initialization=True)
VERSIONS = {fmi.version: fmi for fmi in (FMI2, FMI3)}

#: FMI 3.0 type -> the FMI 2.0 name the master uses (Real and Integer: already renamed; idempotent).
AS_FMI2 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
           "Enumeration": "Enumeration", "Real": "Real", "Integer": "Integer"}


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
    """Rename the variable types of an FMI 3.0 modelDescription to the master's FMI 2.0 names,
    in place; refuse arrays and types the master cannot carry. The independent variable
    (``time``) stays: it has no causality the master uses."""
    for v in md.modelVariables:
        if v.causality == "independent":
            continue
        if getattr(v, "dimensions", None):
            raise BadFmu(f"{fmu_path}: variable '{v.name}' is an array (<Dimension>); telecosim "
                         "loads scalar variables only (x[1] .. x[n])")
        if v.type not in AS_FMI2:
            raise BadFmu(f"{fmu_path}: variable '{v.name}' is {v.type}; telecosim carries "
                         "Float64, Int32, Boolean, String and Enumeration variables only")
        v.type = AS_FMI2[v.type]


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


def safe_extract(fmu_path: Path, target: Path) -> Path:
    """Extract `fmu_path` into `target` (should be empty or absent), refusing traversal. Into a folder that
    holds files already, every entry's destination is resolved on disk (a file there may be a link out);
    into an empty one the checks by name suffice, which saves ~5 ms of a Python FMU's ~80 entries."""
    target = Path(target)
    target.mkdir(parents=True, exist_ok=True)
    root = target.resolve()
    with os.scandir(root) as entries:
        links_below_root = any(True for _ in entries)
    with _open_archive(fmu_path) as zf:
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
    """One instantiated Co-Simulation FMU (FMI 2.0 or 3.0: ``fmi``) with vectorised get/set by value reference."""

    def __init__(self, name: str, interface, extract_dir: Path, log):
        md = interface.md
        self.name = name
        self.md = md
        self.fmi = fmi_version(getattr(interface, "fmu_path", name), md)
        self._log = log
        self.slave = self.fmi.slave(md, extract_dir, name)
        self.instantiated = False
        self.initialized = False
        self.messages: list[str] = []

    def record(self, label: str, text: str) -> None:
        """A message of this unit: kept (the failure report quotes the last) and passed on."""
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def instantiate(self):
        self._step_tail, self._terminate_requested = self.fmi.instantiate(self)
        self.instantiated = True
        self._do_step = raw_function(self.slave, f"{self.fmi.prefix}DoStep")
        self._component = self.slave.component

    def begin_initialization(self, start: float, stop: float, values: dict):
        """Set up the experiment, enter initialization mode, set parameters and start values."""
        self.fmi.enter_initialization(self.slave, start, stop)
        self.initialized = self.fmi.terminates_in_initialization
        self.set_named(values)

    def end_initialization(self):
        self.initialized = True      # close() terminates from here on (FMI 2.0 allows only fmi2FreeInstance
        self.slave.exitInitializationMode()   # in initialization mode: a native unit logs an error for Terminate)

    def set_named(self, values: dict):
        """Parameters and start values by FMI name (Enumerations as their integer, Strings as text)."""
        by_name = {v.name: v for v in self.md.modelVariables}
        groups: dict[str, tuple[list, list]] = {suffix: ([], []) for suffix in self.fmi.setters()}
        for name, value in values.items():
            var = by_name[name]
            vrs, vals = groups[self.fmi.functions[var.type][0]]
            vrs.append(var.valueReference)
            vals.append(value)
        for suffix, (vrs, vals) in groups.items():
            if vrs:
                getattr(self.slave, f"set{suffix}")(vrs, vals)

    def block(self, type_: str, vrs: list[int], buffer: np.ndarray | None = None) -> "Block | StringBlock":
        if type_ == "String":
            return StringBlock(self.slave, vrs, self.fmi)
        return Block(self.slave, type_, vrs, buffer, self.fmi)

    def do_step(self, t: float, h: float):
        status = self._do_step(self._component, t, h, *self._step_tail)
        if status > WARNING:
            raise FMICallException(function=f"{self.fmi.prefix}DoStep", status=status)
        if self._terminate_requested is not None and self._terminate_requested.value:
            raise RuntimeError(f"{self.name}: fmi3DoStep asked to terminate the simulation at "
                               f"t = {self._step_out[3].value}")

    def close(self):
        """Terminate and free, tolerating a unit that already failed."""
        try:
            if self.initialized:
                self.slave.terminate()
        except Exception:  # noqa: BLE001 — a failed unit may refuse terminate; free it anyway
            pass
        try:
            if self.instantiated:
                self.slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass
        self.instantiated = self.initialized = False
        if _LIVE.get(self.name) is self:
            del _LIVE[self.name]


def fmi_type(type_: str) -> str:
    """The type whose fmi2Get/Set functions read and write a variable of ``type_`` (an Enumeration:
    Integer): the master groups a unit's variables into blocks by it, in either FMI version."""
    return FMI2.functions[type_][0]


class Block:
    """Preallocated buffers for getting/setting a fixed set of same-typed variables.

    Calls the FMI C functions directly (the raw ctypes functions, not fmpy's
    logging wrappers) with ctypes arrays made once, so the per-step cost is
    one foreign call. ``view`` is a numpy view of the buffer; ``buffer`` may be
    given (a float64 numpy array for a Real block) to read straight into it.
    ``type`` is the suffix of the fmiXGet/Set functions (FMI 2.0: an Enumeration
    is read and written as an Integer; FMI 3.0: Real is Float64, Integer Int32).
    """

    def __init__(self, slave, type_: str, vrs: list[int], buffer: np.ndarray | None = None, fmi: FmiVersion = FMI2):
        self.type, element = fmi.functions[type_]
        self.slave = slave
        self.n = len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        ctype = element * self.n
        self.buf = ctype() if buffer is None else ctype.from_buffer(buffer)
        self.view = np.ctypeslib.as_array(self.buf)
        self._names = (f"{fmi.prefix}Get{self.type}", f"{fmi.prefix}Set{self.type}")
        self._get = raw_function(slave, self._names[0])
        self._set = raw_function(slave, self._names[1])
        self._component = slave.component
        self._args = (self._component, self.vr, self.n, self.buf) + ((self.n,) if fmi.counts_values else ())

    def read(self) -> np.ndarray:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(*self._args)
        if status > WARNING:
            raise FMICallException(function=self._names[0], status=status)
        return self.view

    def get(self) -> np.ndarray:
        """Current values as float64 (a fresh array)."""
        return self.read().astype(float)

    def write(self) -> None:
        """Send the values held in ``view``."""
        status = self._set(*self._args)
        if status > WARNING:
            raise FMICallException(function=self._names[1], status=status)

    def set(self, values) -> None:
        self.view[:] = values
        self.write()


class StringBlock:
    """Getting/setting a fixed set of String variables: ``view`` is a list of Python str.

    fmiXGetString returns pointers into the FMU's memory, valid until its next call: they
    are decoded (UTF-8) at once. fmiXSetString gets UTF-8 copies the FMU must copy in turn.
    """

    type = "String"

    def __init__(self, slave, vrs: list[int], fmi: FmiVersion = FMI2):
        self.slave = slave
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
            raise FMICallException(function=self._names[0], status=status)
        self.view[:] = [(b or b"").decode("utf-8", errors="replace") for b in self.buf]
        return self.view

    def get(self) -> list:
        return list(self.read())

    def write(self) -> None:
        """Send the values held in ``view``."""
        values = self._array(*(str(v).encode("utf-8") for v in self.view))
        status = self._set(self._component, self.vr, self.n, values, *self._counts)
        if status > WARNING:
            raise FMICallException(function=self._names[1], status=status)

    def set(self, values) -> None:
        self.view[:] = list(values)
        self.write()


def raw_function(slave, name: str):
    """The ctypes function of the FMU's binary (argument types as fmpy declared them).

    fmpy's per-call wrapper (optional call logging, status check) costs a few µs per
    call; at ~10^5 calls per simulated second that was the master's largest overhead.
    The status is checked by the caller instead.
    """
    functions = getattr(slave, "_functions", None)
    return functions[name] if functions and name in functions else getattr(slave, name)
