"""Drive a native FMU through fmpy's FMU2Slave, by variable name, with the log captured."""
from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real,
                       fmi2ValueReference)

FMI2_ERROR = 3
NATIVE_UNITS = ("MasterDevice", "Operator", "PSPM")
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def unpack(fmu: Path, directory: Path) -> Path:
    """fmpy.extract the .fmu into ``directory`` (once)."""
    directory = Path(directory)
    if not (directory / "modelDescription.xml").exists():
        directory.mkdir(parents=True, exist_ok=True)
        extract(str(fmu), str(directory))
    return directory


class Unit:
    """One instance of a native FMU. ``unit['x_M']`` reads a vector (or scalar) by name."""

    def __init__(self, fmu: Path, unzipdir: Path, instance_name: str = "unit"):
        self.unzipdir = unpack(fmu, unzipdir)
        self.md = read_model_description(str(self.unzipdir))
        self.name = instance_name
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=self.callbacks)
        self._arrays: dict = {}

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode()))

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= FMI2_ERROR]

    # -- names -> value references
    def names(self, name: str) -> list[str]:
        if name in self.vr:
            return [name]
        out, k = [], 1
        while f"{name}[{k}]" in self.vr:
            out.append(f"{name}[{k}]")
            k += 1
        if not out:
            raise KeyError(name)
        return out

    def vrs(self, name: str) -> list[int]:
        return [self.vr[n] for n in self.names(name)]

    def set(self, **values) -> None:
        for name, value in values.items():
            names = self.names(name)
            vals = list(np.broadcast_to(np.asarray(value), (len(names),)).tolist())
            refs = [self.vr[n] for n in names]
            kind = self.type[names[0]]
            if kind == "Real":
                self.fmu.setReal(refs, [float(v) for v in vals])
            elif kind == "Integer":
                self.fmu.setInteger(refs, [int(v) for v in vals])
            else:
                self.fmu.setBoolean(refs, [bool(v) for v in vals])

    def __getitem__(self, name: str):
        names = self.names(name)
        refs = [self.vr[n] for n in names]
        kind = self.type[names[0]]
        if kind == "Real":
            vals = self.fmu.getReal(refs)
        elif kind == "Integer":
            vals = self.fmu.getInteger(refs)
        else:
            vals = self.fmu.getBoolean(refs)
        if name in self.vr:
            return vals[0]
        return np.array(vals)

    # -- fast Real access for the closed loops (prebuilt ctypes arrays)
    def real_reader(self, *names: str):
        refs = [r for n in names for r in self.vrs(n)]
        vr = (fmi2ValueReference * len(refs))(*refs)
        out = (fmi2Real * len(refs))()
        fn, comp, n = self.fmu.fmi2GetReal, self.fmu.component, len(refs)

        def read():
            fn(comp, vr, n, out)
            return np.frombuffer(out, dtype=np.float64).copy()
        return read

    def real_writer(self, *names: str):
        refs = [r for n in names for r in self.vrs(n)]
        vr = (fmi2ValueReference * len(refs))(*refs)
        buf = (fmi2Real * len(refs))()
        fn, comp, n = self.fmu.fmi2SetReal, self.fmu.component, len(refs)

        def write(values):
            buf[:] = [float(x) for x in values]
            fn(comp, vr, n, buf)
        return write

    # -- life cycle
    def initialize(self, start_time: float = 0.0, **params) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def reset(self) -> None:
        self.fmu.reset()
        self.messages.clear()

    def close(self) -> None:
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def expect_error(call, *args) -> FMICallException:
    """The call must fail with fmi2Error (not crash, not another status)."""
    try:
        call(*args)
    except FMICallException as e:
        assert e.status == FMI2_ERROR, f"{e.function} returned {e.status}, expected fmi2Error"
        return e
    raise AssertionError("call succeeded, expected fmi2Error")


def msd_response(m, b, k, x0, v0, force, t):
    """Exact mass-spring-damper m x'' + b x' + k x = force (constant), x(0) = x0, x'(0) = v0.
    Returns (x(t), v(t)) as arrays."""
    t = np.asarray(t, dtype=float)
    if k == 0:
        if b == 0:
            return x0 + v0 * t + 0.5 * force / m * t ** 2, v0 + force / m * t
        vinf = force / b
        decay = np.exp(-b / m * t)
        return (x0 + vinf * t + (v0 - vinf) * m / b * (1 - decay), vinf + (v0 - vinf) * decay)
    xe = force / k
    e0 = x0 - xe
    wn = math.sqrt(k / m)
    zeta = b / (2 * math.sqrt(k * m))
    if zeta < 1:
        sigma, wd = zeta * wn, wn * math.sqrt(1 - zeta * zeta)
        c, s, ex = np.cos(wd * t), np.sin(wd * t), np.exp(-sigma * t)
        a1 = (v0 + sigma * e0) / wd
        e = ex * (e0 * c + a1 * s)
        v = ex * (-sigma * (e0 * c + a1 * s) + (-e0 * wd * s + a1 * wd * c))
    elif zeta == 1:
        ex = np.exp(-wn * t)
        a1 = v0 + wn * e0
        e = ex * (e0 + a1 * t)
        v = ex * (a1 - wn * (e0 + a1 * t))
    else:
        r = wn * math.sqrt(zeta * zeta - 1)
        r1, r2 = -zeta * wn + r, -zeta * wn - r
        c1 = (v0 - r2 * e0) / (r1 - r2)
        c2 = e0 - c1
        e = c1 * np.exp(r1 * t) + c2 * np.exp(r2 * t)
        v = c1 * r1 * np.exp(r1 * t) + c2 * r2 * np.exp(r2 * t)
    return xe + e, v
