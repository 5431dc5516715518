"""Load an FMU safely and drive it through fmpy's FMI 2.0 C interface.

An FMU is code: only the FMUs a scenario names are loaded, and the archive is
extracted by ``safe_extract``, which refuses absolute paths, ``..`` components
and links instead of silently rewriting them.
"""
from __future__ import annotations

import os
import re
import stat
import weakref
from ctypes import byref
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np
from fmpy.fmi1 import FMICallException

from telecosim.errors import BadInput, UnsafeArchive

FMI2_WARNING = 1    # statuses above it (discard, error, fatal, pending) fail the call


MAX_INFLATED = 1 << 30            # bytes an FMU may unpack to (ours: < 1 MiB; a zip bomb: unbounded)
MAX_MODEL_DESCRIPTION = 16 << 20
PLATFORM_DIR = "binaries/linux64"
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


def check_model_description(fmu_path: Path, md) -> None:
    """FMI 2.0 Co-Simulation with a plain model identifier and a binary for this platform
    (FMI 3.0: orchestrator/fmi/fmu3_loader.py, binaries/x86_64-linux)."""
    if getattr(md, "fmiVersion", None) == "3.0":
        from telecosim.orchestrator.fmi.fmu3_loader import check_model_description3
        return check_model_description3(fmu_path, md)
    _check_version(fmu_path, getattr(md, "fmiVersion", None))
    check_token(fmu_path, "guid", md.guid)
    if md.coSimulation is None:
        raise BadFmu(f"{fmu_path}: no Co-Simulation interface (Model Exchange only)")
    check_binary(fmu_path, md.coSimulation.modelIdentifier, PLATFORM_DIR)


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


# fmpy's C logger proxy (which formats the FMUs' printf-style messages) keeps ONE callback
# for the whole process: the last unit instantiated receives every unit's messages. Each
# message names its instance, so the callback routes it to the live unit of that name.
_LIVE: "weakref.WeakValueDictionary[str, LoadedUnit]" = weakref.WeakValueDictionary()


class LoadedUnit:
    """One instantiated FMU with vectorised get/set by value reference."""

    def __init__(self, name: str, interface, extract_dir: Path, log):
        from fmpy.fmi2 import FMU2Slave
        md = interface.md
        self.name = name
        self.md = md
        self._log = log
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(extract_dir),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.instantiated = False
        self.initialized = False
        self.messages: list[str] = []
        _LIVE[name] = self

    def _logger(self, component, instance_name, status, category, message):
        label = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] if 0 <= status <= 5 else status
        text = message.decode("utf-8", errors="replace") if message else ""
        name = instance_name.decode("utf-8", errors="replace") if instance_name else self.name
        _LIVE.get(name, self).record(label, text)

    def record(self, label: str, text: str) -> None:
        """A message of this unit: kept (the failure report quotes the last) and passed on."""
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def instantiate(self):
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        try:   # fmpy's C proxy formats the printf-style varargs of FMU log calls
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(callbacks))
        except Exception:  # noqa: BLE001 — without it, messages arrive unformatted
            pass
        self._callbacks = callbacks   # keep alive: the FMU holds a pointer to it
        self.slave.instantiate(loggingOn=False, callbacks=callbacks)
        self.instantiated = True
        self._do_step = raw_function(self.slave, "fmi2DoStep")
        self._component = self.slave.component

    def begin_initialization(self, start: float, stop: float, values: dict):
        """setupExperiment, enter initialization mode, set parameters and start values."""
        self.slave.setupExperiment(startTime=start, stopTime=stop)
        self.slave.enterInitializationMode()
        self.set_named(values)

    def end_initialization(self):
        self.initialized = True      # close() terminates from here on: in initialization mode FMI 2.0 allows only
        self.slave.exitInitializationMode()   # fmi2FreeInstance (a native unit logs an error for fmi2Terminate)

    def set_named(self, values: dict):
        """Parameters and start values by FMI name (Enumerations as their integer, Strings as text)."""
        by_name = {v.name: v for v in self.md.modelVariables}
        groups: dict[str, tuple[list, list]] = {t: ([], []) for t in ("Real", "Integer", "Boolean", "String")}
        for name, value in values.items():
            var = by_name[name]
            vrs, vals = groups[fmi_type(var.type)]
            vrs.append(var.valueReference)
            vals.append(value)
        for type_, (vrs, vals) in groups.items():
            if vrs:
                getattr(self.slave, f"set{type_}")(vrs, vals)

    def block(self, type_: str, vrs: list[int], buffer: np.ndarray | None = None) -> "Block | StringBlock":
        if type_ == "String":
            return StringBlock(self.slave, vrs)
        return Block(self.slave, type_, vrs, buffer)

    def do_step(self, t: float, h: float):
        status = self._do_step(self._component, t, h, 1)   # noSetFMUStatePriorToCurrentPoint = true
        if status > FMI2_WARNING:
            raise FMICallException(function="fmi2DoStep", status=status)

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


#: The fmi2Get/Set functions of each FMI 2.0 type: an Enumeration is an fmi2Integer.
FMI_TYPES = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}


def fmi_type(type_: str) -> str:
    """The type whose fmi2Get/Set functions read and write a variable of ``type_``."""
    return FMI_TYPES[type_]


class Block:
    """Preallocated buffers for getting/setting a fixed set of same-typed variables.

    Calls the FMI C functions directly (the raw ctypes functions, not fmpy's
    logging wrappers) with ctypes arrays made once, so the per-step cost is
    one foreign call. ``view`` is a numpy view of the buffer; ``buffer`` may be
    given (a float64 numpy array for a Real block) to read straight into it.
    Enumeration variables are read and written as Integers.
    """

    def __init__(self, slave, type_: str, vrs: list[int], buffer: np.ndarray | None = None):
        from ctypes import c_double, c_int, c_uint
        type_ = fmi_type(type_)
        self.slave = slave
        self.type = type_
        self.n = len(vrs)
        self.vr = (c_uint * self.n)(*vrs)
        ctype = (c_double if type_ == "Real" else c_int) * self.n
        self.buf = ctype() if buffer is None else ctype.from_buffer(buffer)
        self.view = np.ctypeslib.as_array(self.buf)
        self._get = raw_function(slave, f"fmi2Get{type_}")
        self._set = raw_function(slave, f"fmi2Set{type_}")
        self._component = slave.component

    def read(self) -> np.ndarray:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(self._component, self.vr, self.n, self.buf)
        if status > FMI2_WARNING:
            raise FMICallException(function=f"fmi2Get{self.type}", status=status)
        return self.view

    def get(self) -> np.ndarray:
        """Current values as float64 (a fresh array)."""
        return self.read().astype(float)

    def write(self) -> None:
        """Send the values held in ``view``."""
        status = self._set(self._component, self.vr, self.n, self.buf)
        if status > FMI2_WARNING:
            raise FMICallException(function=f"fmi2Set{self.type}", status=status)

    def set(self, values) -> None:
        self.view[:] = values
        self.write()


class StringBlock:
    """Getting/setting a fixed set of String variables: ``view`` is a list of Python str.

    fmi2GetString returns pointers into the FMU's memory, valid until its next call: they
    are decoded (UTF-8) at once. fmi2SetString gets UTF-8 copies the FMU must copy in turn.
    """

    type = "String"

    def __init__(self, slave, vrs: list[int]):
        from ctypes import c_char_p, c_uint
        self.slave = slave
        self.n = len(vrs)
        self.vr = (c_uint * self.n)(*vrs)
        self._array = c_char_p * self.n
        self.buf = self._array()
        self.view: list[str] = [""] * self.n
        self._get = raw_function(slave, "fmi2GetString")
        self._set = raw_function(slave, "fmi2SetString")
        self._component = slave.component

    def read(self) -> list:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(self._component, self.vr, self.n, self.buf)
        if status > FMI2_WARNING:
            raise FMICallException(function="fmi2GetString", status=status)
        self.view[:] = [(b or b"").decode("utf-8", errors="replace") for b in self.buf]
        return self.view

    def get(self) -> list:
        return list(self.read())

    def write(self) -> None:
        """Send the values held in ``view``."""
        values = self._array(*(str(v).encode("utf-8") for v in self.view))
        status = self._set(self._component, self.vr, self.n, values)
        if status > FMI2_WARNING:
            raise FMICallException(function="fmi2SetString", status=status)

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
