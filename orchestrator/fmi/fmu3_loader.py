"""Load an FMI 3.0 Co-Simulation FMU and drive it through fmpy's FMU3Slave, for the same master.

:class:`LoadedUnit3` has the interface of :class:`telecosim.orchestrator.fmi.fmu_loader.LoadedUnit`
(instantiate, begin/end_initialization, set_named, block, do_step, close, messages), and its
blocks that of ``fmu_loader.Block`` (read/get/write/set/view over raw ctypes calls), so the
master steps an FMI 3.0 unit exactly as an FMI 2.0 one. :func:`load_unit` picks the loader
from the modelDescription's ``fmiVersion``.

The master and the scenario checks speak FMI 2.0 type names (Real, Integer, Boolean, String,
Enumeration). :func:`normalize_types` renames an FMI 3.0 modelDescription's Float64 and Int32
variables to Real and Integer once it is read (so that a Float64 output connects to a Real
input of an FMI 2.0 unit); the blocks map the names back to the fmi3Get/Set functions
(Real -> Float64, Integer -> Int32, Enumeration -> Int64, as FMI 3.0 stores enumerations).
Other FMI 3.0 types (Float32, Int8..UInt64, Binary, Clock) and array variables (Dimension)
are refused with a message: no project unit has them and the master has no place for them.

Archive safety is ``fmu_loader``'s (``safe_extract``, ``inspect_archive``); the FMI 3.0
binary is ``binaries/x86_64-linux/<modelIdentifier>.so``.
"""
from __future__ import annotations

from ctypes import byref, c_bool, c_double, c_int32, c_int64, c_uint32
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from telecosim.orchestrator.fmi.fmu_loader import BadFmu, LoadedUnit, check_binary, check_token, raw_function

FMI3_WARNING = 1             # statuses above it (discard, error, fatal) fail the call
PLATFORM_DIR3 = "binaries/x86_64-linux"
STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL")

#: FMI 3.0 type -> the FMI 2.0 name the master uses (Real and Integer: already renamed; idempotent).
AS_FMI2 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
           "Enumeration": "Enumeration", "Real": "Real", "Integer": "Integer"}
#: the name a block is asked for (either version's) -> fmi3Get/Set suffix and ctypes element.
FMI3_FUNCTIONS = {"Real": ("Float64", c_double), "Float64": ("Float64", c_double),
                  "Integer": ("Int32", c_int32), "Int32": ("Int32", c_int32),
                  "Enumeration": ("Int64", c_int64), "Boolean": ("Boolean", c_bool)}


def is_fmi3(md) -> bool:
    return str(getattr(md, "fmiVersion", "")).startswith("3.")


def check_model_description3(fmu_path: Path, md) -> None:
    """FMI 3.0 Co-Simulation with a plain model identifier and a binary for this platform."""
    if getattr(md, "fmiVersion", None) != "3.0":
        raise BadFmu(f"{fmu_path}: fmiVersion {getattr(md, 'fmiVersion', None)!r}, not '3.0'")
    check_token(fmu_path, "instantiationToken", md.instantiationToken)
    if md.coSimulation is None:
        raise BadFmu(f"{fmu_path}: no Co-Simulation interface (FMI 3.0 Model Exchange or "
                     "Scheduled Execution only)")
    check_binary(fmu_path, md.coSimulation.modelIdentifier, PLATFORM_DIR3)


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


def load_unit(name: str, interface, extract_dir: Path, log):
    """The loader for the unit's FMI version: LoadedUnit3 for 3.0, fmu_loader.LoadedUnit for 2.0."""
    cls = LoadedUnit3 if is_fmi3(interface.md) else LoadedUnit
    return cls(name, interface, extract_dir, log)


class LoadedUnit3:
    """One instantiated FMI 3.0 Co-Simulation FMU with vectorised get/set by value reference."""

    def __init__(self, name: str, interface, extract_dir: Path, log):
        from fmpy.fmi3 import FMU3Slave
        md = interface.md
        self.name = name
        self.md = md
        self._log = log
        self.slave = FMU3Slave(guid=md.instantiationToken, unzipDirectory=str(extract_dir),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.instantiated = False
        self.initialized = False
        self.messages: list[str] = []

    def _log_message(self, environment, status, category, message):
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        self.record(label, message.decode("utf-8", errors="replace") if message else "")

    def record(self, label: str, text: str) -> None:
        """A message of this unit: kept (the failure report quotes the last) and passed on."""
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def instantiate(self):
        # one logMessage callback per instance (FMI 3.0 messages are plain text, no proxy)
        self.slave.instantiate(loggingOn=False, eventModeUsed=False, earlyReturnAllowed=False,
                               logMessage=self._log_message)
        self.instantiated = True
        self._component = self.slave.component
        self._do_step = raw_function(self.slave, "fmi3DoStep")
        self._step_out = (c_bool(), c_bool(), c_bool(), c_double())
        self._step_refs = tuple(byref(x) for x in self._step_out)

    def begin_initialization(self, start: float, stop: float, values: dict):
        """Enter initialization mode (the 3.0 call carries the experiment), set parameters and
        start values."""
        self.slave.enterInitializationMode(startTime=start, stopTime=stop)
        self.initialized = True
        self.set_named(values)

    def end_initialization(self):
        self.slave.exitInitializationMode()   # no Event Mode: straight into Step Mode

    def set_named(self, values: dict):
        """Parameters and start values by FMI name (Enumerations as their integer, Strings as text)."""
        by_name = {v.name: v for v in self.md.modelVariables}
        groups: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            var = by_name[name]
            suffix = "String" if var.type == "String" else FMI3_FUNCTIONS[var.type][0]
            vrs, vals = groups.setdefault(suffix, ([], []))
            vrs.append(var.valueReference)
            vals.append(value)
        for suffix, (vrs, vals) in groups.items():
            getattr(self.slave, f"set{suffix}")(vrs, vals)

    def block(self, type_: str, vrs: list[int], buffer: np.ndarray | None = None):
        if type_ == "String":
            return StringBlock3(self.slave, vrs)
        return Block3(self.slave, type_, vrs, buffer)

    def do_step(self, t: float, h: float):
        status = self._do_step(self._component, t, h, True, *self._step_refs)
        if status > FMI3_WARNING:
            raise FMICallException(function="fmi3DoStep", status=status)
        if self._step_out[1].value:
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


class Block3:
    """fmu_loader.Block for FMI 3.0: preallocated buffers, one raw fmi3Get/Set call per use.

    ``type_`` is the master's name (Real, Integer, Enumeration, Boolean) or the FMI 3.0 one;
    ``view`` is a numpy view of the buffer (float64, int32, int64 or bool); ``buffer`` (a
    float64 array, Real blocks) is read into directly.
    """

    def __init__(self, slave, type_: str, vrs: list[int], buffer: np.ndarray | None = None):
        suffix, element = FMI3_FUNCTIONS[type_]
        self.slave = slave
        self.type = type_
        self.n = len(vrs)
        self.vr = (c_uint32 * self.n)(*vrs)
        ctype = element * self.n
        self.buf = ctype() if buffer is None else ctype.from_buffer(buffer)
        self.view = np.ctypeslib.as_array(self.buf)
        self._names = (f"fmi3Get{suffix}", f"fmi3Set{suffix}")
        self._get = raw_function(slave, self._names[0])
        self._set = raw_function(slave, self._names[1])
        self._component = slave.component

    def read(self) -> np.ndarray:
        """Fetch the current values into ``view`` (and return it, not a copy)."""
        status = self._get(self._component, self.vr, self.n, self.buf, self.n)
        if status > FMI3_WARNING:
            raise FMICallException(function=self._names[0], status=status)
        return self.view

    def get(self) -> np.ndarray:
        """Current values as float64 (a fresh array)."""
        return self.read().astype(float)

    def write(self) -> None:
        """Send the values held in ``view``."""
        status = self._set(self._component, self.vr, self.n, self.buf, self.n)
        if status > FMI3_WARNING:
            raise FMICallException(function=self._names[1], status=status)

    def set(self, values) -> None:
        self.view[:] = values
        self.write()


class StringBlock3:
    """String variables of an FMI 3.0 unit (``view``: a list of str), through fmpy's wrappers."""

    type = "String"

    def __init__(self, slave, vrs: list[int]):
        self.slave = slave
        self.vrs = list(vrs)
        self.n = len(vrs)
        self.view: list[str] = [""] * self.n

    def read(self) -> list:
        self.view[:] = self.slave.getString(self.vrs)
        return self.view

    def get(self) -> list:
        return list(self.read())

    def write(self) -> None:
        self.slave.setString(self.vrs, [str(v) for v in self.view])

    def set(self, values) -> None:
        self.view[:] = list(values)
        self.write()
