"""Base class of the Python-backed units: ``fmus/<role>/<Name>/{unit.yaml, unit.py}``.

A unit is declared in ``unit.yaml`` (see :mod:`telecosim.fmus.spec`) and implemented in
``unit.py`` by a class named like the unit, deriving from :class:`PyUnit`::

    from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit

    class MyUnit(PyUnit):
        def setup(self):                 # end of initialization mode
            if self.gain <= 0:
                raise ParameterError("gain", f"must be > 0, got {self.gain}")

        def step(self, t, h):            # one communication step [t, t + h]
            self.y = self.gain * self.u  # vector variables are numpy arrays

Every declared variable is an attribute of the instance, created from the
declaration (start value, or 0 / 0.0 / False):

* a vector (``size: n``) is a numpy array of n elements (float64, int32 or
  bool). The array object is fixed for the lifetime of the instance (the FMI
  getters and setters are bound to it); assigning to the attribute copies into
  it (``self.y = expr`` is ``self.y[:] = expr``), so a wrong shape fails at
  the assignment, naming the variable;
* a scalar is a plain ``float`` / ``int`` / ``bool``; assignments are
  converted to the declared type.

The scalars are registered with pythonfmu in declaration order, so
pythonfmu's value references are exactly ``UnitSpec.scalars[i].vr`` (checked).
Which scalars may be set follows FMI 2.0: parameters, inputs and variables
with an exact start before the end of initialization, inputs only afterwards.

Errors: no exception leaves a PyUnit into pythonfmu (pythonfmu turns one into
fmi2Fatal and corrupts its instance). An exception in ``setup``, ``step`` or
``teardown`` (or a bad get/set) is logged through the FMI logger with status
fmi2Error, naming the unit, instance, phase (and parameter, for a
:class:`ParameterError`), and the call fails: ``do_step`` returns False and
the FMU's front end (``fmus/fmi_python/export_shim.c``) returns fmi2Error for any
call during which an error was logged. After a failed ``setup`` or ``step``
the instance refuses further steps until fmi2Reset.

The declaration is read from the ``unit.yaml`` next to the module defining
the class: in the repository ``fmus/<role>/<Name>/unit.yaml``, inside an FMU
the copy in ``resources/telecosim/fmus/<role>/<Name>/``, so both run the same code.
"""
from __future__ import annotations

import sys
import threading
import traceback
from abc import abstractmethod
from functools import partial
from pathlib import Path

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

from telecosim.fmus.spec import SpecError, UnitSpec, load_spec

__all__ = ["ParameterError", "PyUnit", "UnitError"]

#: The attribute of ``sys`` through which the front end finds the instance pythonfmu created.
FRONT_END_REGISTRY = "_telecosim_fmu_instances"

_DTYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_, "String": object}
_CONVERT = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
_ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}
_PYTHONFMU_VARIABLE = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}

# Names a declared variable may not take (Fmi2Slave's instance attributes).
_RESERVED = frozenset({
    "vars", "instance_name", "resources", "visible", "log_queue", "guid", "author", "license",
    "version", "copyright", "modelName", "description", "default_experiment", "spec",
    "start_time", "stop_time", "resources_dir",
})


class UnitError(RuntimeError):
    """A unit cannot continue; the message says why."""


class ParameterError(UnitError, ValueError):
    """A parameter value is invalid. Raise it from ``setup`` naming the parameter."""

    def __init__(self, parameter: str, message: str):
        super().__init__(f"parameter '{parameter}': {message}")
        self.parameter = parameter


def _int32(value) -> int:
    v = int(value)
    if not -2**31 <= v < 2**31:
        raise OverflowError(f"{v} does not fit an fmi2Integer (int32)")
    return v


class PyUnit(Fmi2Slave):
    """A pythonfmu slave whose interface is its ``unit.yaml``. See the module docstring."""

    #: The declaration, relative to the directory of the module defining the class.
    SPEC_FILE = "unit.yaml"

    # ------------------------------------------------------------------ API
    def setup(self) -> None:
        """Called at the end of initialization mode: validate parameters
        (raise :class:`ParameterError`), compute initial outputs."""

    @abstractmethod
    def step(self, t: float, h: float) -> bool | None:
        """Advance from ``t`` to ``t + h``: read inputs, write outputs.
        Return False (not None) to reject the step (fmi2Discard)."""

    def teardown(self) -> None:
        """Called by fmi2Terminate."""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # The defining module is in sys.modules now (it is being executed), not
        # necessarily later: the FMU's entry module imports units in isolation.
        cls._pyunit_dir = Path(sys.modules[cls.__module__].__file__).resolve().parent

    @classmethod
    def unit_spec(cls) -> UnitSpec:
        """The declaration of this unit (loaded once per class)."""
        spec = cls.__dict__.get("_pyunit_spec")
        if spec is None:
            path = cls._pyunit_dir / cls.SPEC_FILE
            spec = load_spec(path)
            if spec.kind != "python":
                raise SpecError(f"{path}: field 'kind': expected 'python' for a PyUnit, got {spec.kind!r}")
            if spec.name != cls.__name__:
                raise SpecError(f"{path}: the unit class must be named like the unit: "
                                f"class {spec.name}(PyUnit), got {cls.__name__}")
            cls._pyunit_spec = spec
        return spec

    # ------------------------------------------------------------- creation
    def __init__(self, **kwargs):
        kwargs.setdefault("instance_name", type(self).__name__)
        super().__init__(**kwargs)
        spec = type(self).unit_spec()
        d = self.__dict__
        d["spec"] = spec
        d["resources_dir"] = Path(self.resources) if self.resources else None
        d["start_time"] = 0.0
        d["stop_time"] = None
        d["modelName"] = spec.name
        d["description"] = spec.description
        d["_pyunit_error"] = None
        d["_pyunit_in_init"] = False     # between fmi2EnterInitializationMode and its exit
        d["_pyunit_stale"] = True        # values set since the outputs were last computed
        d["_pyunit_arrays"] = arrays = {}
        d["_pyunit_scalars"] = scalars = {}
        for var in spec.variables:
            if var.name in _RESERVED or var.name.startswith("_") or hasattr(type(self), var.name):
                raise SpecError(f"{spec.source_dir / self.SPEC_FILE}: variable '{var.name}' clashes with "
                                f"an attribute of {type(self).__name__} (PyUnit/Fmi2Slave); rename it")
            start = var.start if var.start is not None else (_ZERO[var.type],) * var.length
            if var.size:
                arrays[var.name] = d[var.name] = np.array(start, dtype=_DTYPES[var.type])
            else:
                convert = _int32 if var.type == "Integer" else _CONVERT[var.type]
                scalars[var.name] = convert
                d[var.name] = convert(start[0])
        self._pyunit_register(spec)
        self._pyunit_announce()

    def _pyunit_announce(self) -> None:
        """Hands this instance to the FMU's front end, if it is waiting for one in this thread.

        The front end (``fmus/fmi_python/export_shim.c``, the fast path) puts ``None`` under the
        calling thread's id in the process-wide dict ``sys._telecosim_fmu_instances`` just before
        pythonfmu creates the instance (fmi2Instantiate, fmi2Reset), and takes the entry out right
        after. A unit created any other way (in Python, by a test) is not registered."""
        registry = getattr(sys, FRONT_END_REGISTRY, None)
        key = threading.get_ident()
        if registry is not None and key in registry and registry[key] is None:
            registry[key] = self

    def _pyunit_register(self, spec: UnitSpec) -> None:
        d = self.__dict__
        getters = {t: {} for t in _DTYPES}
        setters_init = {t: {} for t in _DTYPES}   # before the end of initialization
        setters_run = {t: {} for t in _DTYPES}    # in step mode: inputs only
        names = {}
        for s in spec.scalars:
            if s.index is not None:
                array = d[s.base]
                getter = partial(array.item, s.index)
                setter = partial(array.__setitem__, s.index)
            else:
                getter = partial(d.__getitem__, s.base)
                setter = partial(self._pyunit_set_scalar, s.base, d["_pyunit_scalars"][s.base])
            settable_init = s.causality in ("parameter", "input") or s.initial == "exact"
            var = _PYTHONFMU_VARIABLE[s.type](
                s.name, start=s.start, causality=Fmi2Causality[s.causality],
                variability=Fmi2Variability[s.variability],
                initial=Fmi2Initial[s.initial] if s.initial and s.causality != "input" else None,
                description=s.description, getter=getter, setter=setter if settable_init else None)
            self.register_variable(var, nested=False)
            if var.value_reference != s.vr:
                raise SpecError(f"{spec.name}: pythonfmu gave '{s.name}' valueReference "
                                f"{var.value_reference}, the declaration {s.vr}")
            getters[s.type][s.vr] = getter
            if settable_init:
                setters_init[s.type][s.vr] = setter
            if s.causality == "input":
                setters_run[s.type][s.vr] = setter
            names[s.vr] = s
        d["_pyunit_scalar_by_vr"] = names
        d["_pyunit_getters"] = getters
        d["_pyunit_setters_run"] = setters_run
        d["_pyunit_setters"] = setters_init
        d["_pyunit_get_plans"] = {}          # tuple(vrs) -> Plan, per type (_pyunit_plan)
        d["_pyunit_set_plans"] = {}          # emptied when the settable set changes

    def _pyunit_plan(self, type_: str, vrs, setting: bool):
        """The accesses of one get/set of ``vrs``, as runs of consecutive elements of one array.

        A master gets and sets the same value references every step: the plan is made once
        per list of them and then moves whole slices (``array[a:b].tolist()``, ``array[a:b] =
        values[i:j]``: the same values the per-scalar getters and setters move). None when a
        value reference is unknown, of another type or not settable now: the per-scalar path
        then reports it precisely."""
        d = self.__dict__
        plans = d["_pyunit_set_plans" if setting else "_pyunit_get_plans"]
        key = (type_, tuple(vrs))
        plan = plans.get(key)
        if plan is None and key not in plans:
            plan = plans[key] = self._pyunit_make_plan(type_, key[1], setting)
        return plan

    def _pyunit_make_plan(self, type_, vrs, setting):
        d = self.__dict__
        allowed = d["_pyunit_setters" if setting else "_pyunit_getters"][type_]
        names = d["_pyunit_scalar_by_vr"]
        runs = []            # [array or None, first index (or scalar name), end, position in vrs]
        for position, vr in enumerate(vrs):
            s = names.get(vr)
            if s is None or s.type != type_ or vr not in allowed:
                return None
            last = runs[-1] if runs else None
            if s.index is not None:
                array = d[s.base]
                if last is not None and last[0] is array and last[2] == s.index:
                    last[2] += 1
                else:
                    runs.append([array, s.index, s.index + 1, position])
            else:
                runs.append([None, s.base, d["_pyunit_scalars"][s.base], position])
        return tuple((array, a, b, position, position + (b - a if array is not None else 1))
                     for array, a, b, position in runs)

    def _pyunit_get_planned(self, plan) -> list:
        d = self.__dict__
        out = []
        for array, a, b, _, _ in plan:
            if array is None:
                out.append(d[a])
            else:
                out += array[a:b].tolist()
        return out

    def _pyunit_set_planned(self, plan, values) -> None:
        d = self.__dict__
        for array, a, b, i, j in plan:
            if array is None:
                d[a] = b(values[i])           # b: the scalar's conversion
            else:
                array[a:b] = values[i:j]

    def _pyunit_set_scalar(self, name, convert, value):
        self.__dict__[name] = convert(value)

    def __setattr__(self, name, value):
        d = self.__dict__
        arrays = d.get("_pyunit_arrays")
        if arrays is not None:
            array = arrays.get(name)
            if array is not None:
                if type(value) is np.ndarray and value.shape == array.shape:   # the common case, fast
                    array[...] = value
                    return
                value = np.asarray(value)
                if value.shape not in ((), array.shape):
                    raise ValueError(f"{type(self).__name__}.{name}: expected shape {array.shape} "
                                     f"(or a scalar), got {value.shape}")
                array[...] = value
                return
            convert = d["_pyunit_scalars"].get(name)
            if convert is not None:
                d[name] = convert(value)
                return
        object.__setattr__(self, name, value)

    # -------------------------------------------------------------- logging
    def log_error(self, message: str) -> None:
        """Log through the FMI logger with status fmi2Error (the call then fails)."""
        self.log(message, Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

    def log_info(self, message: str) -> None:
        self.log(message, Fmi2Status.ok)

    def _pyunit_fail(self, where: str, exc: BaseException, sticky: bool = False) -> None:
        head = f"{self.modelName} instance '{self.instance_name}': {where} failed: "
        if isinstance(exc, UnitError):
            text = head + str(exc)
        else:
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip()
            text = f"{head}{type(exc).__name__}: {exc}\n{tb}"
        if sticky:
            self.__dict__["_pyunit_error"] = f"{where} failed: {type(exc).__name__}: {exc}"
        self.log_error(text)

    # ---------------------------------------------------- pythonfmu protocol
    # Every method the export library calls catches everything (see module doc).
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.__dict__["start_time"] = float(start_time)
            self.__dict__["stop_time"] = None if stop_time is None else float(stop_time)
        except Exception as exc:  # noqa: BLE001
            self._pyunit_fail("fmi2SetupExperiment", exc)

    def enter_initialization_mode(self):
        self.__dict__["_pyunit_stale"] = True       # outputs not yet computed from the values set
        self.__dict__["_pyunit_in_init"] = True

    def exit_initialization_mode(self):
        d = self.__dict__
        d["_pyunit_setters"] = d["_pyunit_setters_run"]
        d["_pyunit_set_plans"] = {}
        d["_pyunit_in_init"] = False
        if d["_pyunit_stale"] or d["_pyunit_error"] is not None:
            self._pyunit_setup("setup (fmi2ExitInitializationMode)")
        d["_pyunit_stale"] = False

    def _pyunit_setup(self, where: str) -> None:
        try:
            self.setup()
            self.__dict__["_pyunit_error"] = None
        except Exception as exc:  # noqa: BLE001
            self._pyunit_fail(where, exc, sticky=True)

    def _pyunit_refresh(self) -> None:
        """In initialization mode, outputs are read: compute them from the values set so far.

        FMI 2.0 allows a master to read outputs between fmi2EnterInitializationMode and
        fmi2ExitInitializationMode (libcosim and OMSimulator propagate them); they must then be
        valid, so setup() runs now (and again at the exit only if a value was set since)."""
        d = self.__dict__
        if d["_pyunit_stale"]:
            d["_pyunit_stale"] = False
            self._pyunit_setup("setup (outputs read in initialization mode)")

    def do_step(self, current_time, step_size):
        error = self.__dict__["_pyunit_error"]
        if error is not None:
            self.log_error(f"{self.modelName} instance '{self.instance_name}': fmi2DoStep refused: "
                           f"the instance is in error state ({error}); fmi2Reset it")
            return False
        try:
            return self.step(current_time, step_size) is not False
        except Exception as exc:  # noqa: BLE001
            self._pyunit_fail(f"step(t={current_time!r}, h={step_size!r})", exc, sticky=True)
            return False

    def terminate(self):
        try:
            self.teardown()
        except Exception as exc:  # noqa: BLE001
            self._pyunit_fail("teardown (fmi2Terminate)", exc)

    def _pyunit_access_error(self, call, type_, vrs, exc, values=None):
        """Explain a failed get/set precisely; ``call`` like 'fmi2GetReal'."""
        names = self.__dict__["_pyunit_scalar_by_vr"]
        setting = values is not None
        for vr in vrs:
            s = names.get(vr)
            if s is None:
                why = f"valueReference {vr} does not exist"
            elif s.type != type_:
                why = f"valueReference {vr} ('{s.name}') is {s.type}, not {type_}"
            elif setting and s.causality == "parameter":
                why = f"'{s.name}' is a fixed parameter: it cannot be set after initialization"
            elif setting and vr not in self.__dict__["_pyunit_setters"][type_]:
                why = f"'{s.name}' is a{'n' if s.causality[0] in 'aeiou' else ''} {s.causality}: it cannot be set"
            else:
                continue
            break
        else:
            why = f"{type(exc).__name__}: {exc}"
        self.log_error(f"{self.modelName} instance '{self.instance_name}': {call} failed: {why}")

    def _pyunit_get(self, type_, vrs):
        if self.__dict__["_pyunit_in_init"]:
            self._pyunit_refresh()
        get = self.__dict__["_pyunit_getters"][type_]
        try:
            return [get[vr]() for vr in vrs]
        except Exception as exc:  # noqa: BLE001
            self._pyunit_access_error(f"fmi2Get{type_}", type_, vrs, exc)
            return [_ZERO[type_]] * len(vrs)

    def _pyunit_set(self, type_, vrs, values):
        self.__dict__["_pyunit_stale"] = True
        put = self.__dict__["_pyunit_setters"][type_]
        try:
            for vr, value in zip(vrs, values):
                put[vr](value)
        except Exception as exc:  # noqa: BLE001
            self._pyunit_access_error(f"fmi2Set{type_}", type_, vrs, exc, values)

    # Real is the hot path (one call per direction per step): inlined, by plan.
    def get_real(self, vrs):
        if self.__dict__["_pyunit_in_init"]:
            self._pyunit_refresh()
        try:
            plan = self._pyunit_plan("Real", vrs, False)
            if plan is not None:
                return self._pyunit_get_planned(plan)
            get = self.__dict__["_pyunit_getters"]["Real"]
            return [get[vr]() for vr in vrs]
        except Exception as exc:  # noqa: BLE001
            self._pyunit_access_error("fmi2GetReal", "Real", vrs, exc)
            return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        self.__dict__["_pyunit_stale"] = True
        try:
            plan = self._pyunit_plan("Real", vrs, True)
            if plan is not None:
                return self._pyunit_set_planned(plan, values)
            put = self.__dict__["_pyunit_setters"]["Real"]
            for vr, value in zip(vrs, values):
                put[vr](value)
        except Exception as exc:  # noqa: BLE001
            self._pyunit_access_error("fmi2SetReal", "Real", vrs, exc, values)

    # ------------------------------------------- the front end's fast path
    # fmus/fmi_python/export_shim.c calls these directly (no pythonfmu, no per-scalar objects) for
    # fmi2Get/Set Real, Integer and Boolean in step mode: the master's value references and values
    # as memoryviews over its C arrays (format 'd', or 'i' for both fmi2Integer and fmi2Boolean),
    # valid during the call only (never keep them). The plan is the one get_real / set_real use,
    # so the values moved are the ones pythonfmu's path moves, bit for bit.
    def _pyunit_fast_plan(self, type_, vrs, setting):
        """The plan of ``vrs`` (a memoryview of the master's value references); None when one
        of them is unknown, of another type or not settable: pythonfmu's path then reports it.
        None also for getting a Boolean vector (numpy's bools are not fmi2Boolean ints), and when
        the unit overrides the method pythonfmu's path would call (``get_real``, ...): it runs."""
        method = f"{'set' if setting else 'get'}_{type_.lower()}"
        if getattr(type(self), method, None) is not getattr(PyUnit, method):
            return None
        try:
            plan = self._pyunit_plan(type_, vrs.tolist(), setting)
        except Exception:  # noqa: BLE001 — the slow path reports whatever is wrong
            return None
        if plan is not None and type_ == "Boolean" and not setting and any(run[0] is not None for run in plan):
            return None
        return plan

    def _pyunit_fast_get(self, plan, out) -> bool:
        """The values of ``plan`` into ``out``. False: the front end takes pythonfmu's path
        instead (which then reports the error)."""
        d = self.__dict__
        try:
            for array, a, b, i, j in plan:
                if array is None:
                    out[i] = d[a]
                else:
                    out[i:j] = array[a:b]
        except Exception:  # noqa: BLE001
            return False
        return True

    def _pyunit_fast_set(self, plan, values) -> bool:
        """``values`` into the variables of ``plan``. False: as for _pyunit_fast_get."""
        d = self.__dict__
        d["_pyunit_stale"] = True
        try:
            values = np.frombuffer(values, values.format)
            for array, a, b, i, j in plan:
                if array is None:
                    d[a] = b(values[i])           # b: the scalar's conversion
                else:
                    array[a:b] = values[i:j]
        except Exception:  # noqa: BLE001
            return False
        return True

    def get_integer(self, vrs):
        return self._pyunit_get("Integer", vrs)

    def set_integer(self, vrs, values):
        self._pyunit_set("Integer", vrs, values)

    def get_boolean(self, vrs):
        return self._pyunit_get("Boolean", vrs)

    def set_boolean(self, vrs, values):
        self._pyunit_set("Boolean", vrs, [bool(v) for v in values])

    def get_string(self, vrs):
        return self._pyunit_get("String", vrs)

    def set_string(self, vrs, values):
        self._pyunit_set("String", vrs, [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in values])
