"""The native FMU tests' helpers: the units and what the shared-layer tests do with each, read from their
unit.yaml (a new unit is covered without editing a list), and the exact mass-spring-damper response; the
FMUs are driven by the shared tests/helpers/fmu_driver.py."""
from __future__ import annotations

import math

import numpy as np

from fmu_driver import FmuDriver, expect_error, unpack  # noqa: F401 — re-exported for the native tests
from telecosim.fmus.builder.native import native_specs

SPECS = {s.name: s for s in native_specs()}
NATIVE_UNITS = tuple(SPECS)       # every native unit declared under fmus/<role>/


def _scalars(name, causality, type_="Real"):
    return [s for s in SPECS[name].scalars if s.causality == causality and s.type == type_]


def probes(name) -> tuple:
    """One Real output, parameter and input of the unit: its first of each (names; None when it has none)."""
    return tuple(next((s.name for s in _scalars(name, c)), None) for c in ("output", "parameter", "input"))


def start_of(name, scalar) -> float:
    return float(next(s.start for s in SPECS[name].scalars if s.name == scalar))


def perturbed_parameters(name) -> dict:
    """Every Real parameter with a non-zero default 1 % off it (within its declared range): a run that is not the
    default one, whose defaults a reset must bring back."""
    values = {}
    for s in _scalars(name, "parameter"):
        value = float(s.start) * 1.01
        value = min(value, s.max) if s.max is not None else value
        if s.start and value != float(s.start):
            values[s.name] = value
    return values


def bad_parameter(name) -> tuple | None:
    """A Real parameter and a value outside its declared min/max, which the unit must refuse when initialized;
    None when no Real parameter declares a range."""
    for s in _scalars(name, "parameter"):
        if s.min is not None:
            return s.name, s.min - 1.0
        if s.max is not None:
            return s.name, s.max + 1.0
    return None


def drive(name):
    """Non-trivial inputs for the unit, from its declared inputs: each Real one a small sinusoid of its own phase,
    each Integer one a count that rises every 5 steps, each Boolean one toggling."""
    reals = _scalars(name, "input")
    counts = _scalars(name, "input", "Integer")
    flags = _scalars(name, "input", "Boolean")

    def inputs(unit, k):
        unit.set({s.name: 0.001 * np.sin(0.02 * k + i) for i, s in enumerate(reals)})
        unit.set({s.name: k // 5 for s in counts})
        unit.set({s.name: k % 2 == 1 for s in flags})
    return inputs


class Unit(FmuDriver):
    """One instance of a native FMU (the shared driver of tests/helpers/fmu_driver.py)."""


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
