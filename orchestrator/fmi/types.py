"""The variable types a connection carries and the conversion between two of them (FMI 2.0 and 3.0).

Type names are the master's: FMI 2.0's (Real, Integer, Boolean, String, Enumeration) and, for FMI 3.0, its own
names of the others (Float32, Int8..Int64 but Int32, UInt8..UInt64, Binary, Clock); an FMI 3.0 Float64 is a
Real and an Int32 an Integer (``fmu_loader.normalize_types``). No fmpy here: validation (resolve.py) reads it
before any FMU is loaded.

A connection from type S to type T is
- exact when every value of S is a value of T (a wider integer, a float that holds every integer of S exactly,
  Float32 -> Real, Boolean -> a number as 0/1);
- lossy when some values of S are not values of T: they are converted by ``convert`` (a float to an integer is
  rounded to the nearest, ties to even; a value outside T's range fails the run, never wraps; Real -> Float32
  rounds to the nearest float32; a number to a Boolean is ``value != 0``). A scenario asks for it with
  ``types: convert`` on the connection;
- impossible otherwise (a text and a number, two different enumerations, a Clock): always refused.

FMI 3.0 Clocks (``clock_refusal``). A Clock carries no value: it is never connected, recorded or set (a
connection from or to a Clock is refused). The variables it clocks (``clocks="vr"``) carry their type's values
by the rules above, changing only at the clock's ticks: a clocked output is a value held between ticks (to
a plain input, to a clocked one, recorded: all allowed), a clocked input is set at its clock's ticks (from a
plain or a clocked output, or a scripted signal) and is never read. telecosim handles time-based periodic
Clocks only, so a clocked variable is used only when its FMU has Event Mode (``hasEventMode``) and each of its
clocks has ``intervalVariability`` constant (with an ``intervalDecimal``) or fixed (an input Clock's interval
the scenario's, else the FMU's): telecosim activates an input Clock at its ticks, an output Clock is the
FMU's (raised at its ticks, read with fmi3GetClock). An aperiodic (changing, countdown), triggered or tunable
clock is refused where a variable it clocks is used.
"""
from __future__ import annotations

import numpy as np

#: integer type -> (lowest, highest) value
INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
                  "UInt16": (0, 2**16 - 1), "Integer": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
                  "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
#: float type -> the integers it holds exactly, |n| <= 2**bits (its significand)
FLOAT_SIGNIFICAND = {"Real": 53, "Float32": 24}
NUMPY = {"Real": np.float64, "Float32": np.float32, "Int8": np.int8, "UInt8": np.uint8, "Int16": np.int16,
         "UInt16": np.uint16, "Integer": np.int32, "UInt32": np.uint32, "Int64": np.int64, "UInt64": np.uint64,
         "Boolean": np.bool_}
NUMBERS = tuple(NUMPY)
HELD_IN_PYTHON = ("String", "Binary")          # texts and byte strings: never recorded, never on a channel
WIDE_INTEGERS = ("Int64", "UInt64")            # more than float64 holds exactly (2**53)
FMI3_NAME = {"Real": "Float64", "Integer": "Int32"}


def label(type_: str) -> str:
    """The type as FMI 3.0 names it (Real is Float64, Integer Int32); FMI 2.0's other names are the same."""
    return FMI3_NAME.get(type_, type_)


def _holds(target: str, low: int, high: int) -> bool:
    if target in INTEGER_RANGES:
        lo, hi = INTEGER_RANGES[target]
        return lo <= low and high <= hi
    if target in FLOAT_SIGNIFICAND:
        return max(-low, high) <= 2 ** FLOAT_SIGNIFICAND[target]
    return False


def conversion(source: str, target: str) -> str | None:
    """'exact', 'lossy' or None (no conversion: refused) for a connection from ``source`` to ``target``."""
    if source == target:
        return "exact"
    if source not in NUMBERS or target not in NUMBERS:
        return None                                  # String, Binary, Enumeration, Clock: only to their own type
    if source == "Boolean":
        return "exact"
    if target == "Boolean":
        return "lossy"
    if source in INTEGER_RANGES:
        return "exact" if _holds(target, *INTEGER_RANGES[source]) else "lossy"
    return "exact" if source == "Float32" and target == "Real" else "lossy"


def convert(values: np.ndarray, source: str, target: str, what: str) -> np.ndarray:
    """``values`` of type ``source`` as values of ``target`` (see the module's rules); ValueError naming
    ``what`` (the source signal) for a value outside the target's range."""
    if target == "Boolean":
        return values != 0
    if target in FLOAT_SIGNIFICAND:
        out = np.asarray(values).astype(NUMPY[target])
        if not np.all(np.isfinite(out)):
            raise ValueError(f"{what} = {values[~np.isfinite(out)][0]} overflows {label(target)}")
        return out
    integral = values if np.issubdtype(np.asarray(values).dtype, np.integer) else np.rint(values)
    low, high = INTEGER_RANGES[target]
    outside = [v for v in integral.tolist() if not low <= v <= high]
    if outside:
        raise ValueError(f"{what} = {outside[0]:g} is outside {label(target)}'s range [{low}, {high}]"
                         if isinstance(outside[0], float) else
                         f"{what} = {outside[0]} is outside {label(target)}'s range [{low}, {high}]")
    return np.asarray(integral).astype(NUMPY[target])


#: the Clocks' intervalVariability that telecosim activates (time-based, periodic, interval known at the start)
PERIODIC = ("constant", "fixed")


def clock_refusal(clock, has_event_mode: bool) -> str | None:
    """Why telecosim cannot activate ``clock`` (a Clock variable) at its ticks, or None when it can."""
    if not has_event_mode:
        return "its FMU has no Event Mode (hasEventMode is not true): its clocks never tick in Co-Simulation"
    if clock.causality not in ("input", "output"):
        return f"{clock.name} is a {clock.causality} Clock (telecosim handles input and output Clocks)"
    if clock.intervalVariability not in PERIODIC:
        return (f"{clock.name} has intervalVariability {clock.intervalVariability!r} (telecosim activates periodic "
                f"clocks: {' or '.join(PERIODIC)})")
    if clock.intervalVariability == "constant" and not (clock.intervalDecimal or 0) > 0:
        return f"{clock.name} is a constant Clock without a positive intervalDecimal"
    return None


def clocks_of(variable) -> list:
    """The Clock variables that clock ``variable`` (its ``clocks`` attribute; none for a plain variable)."""
    return list(getattr(variable, "clocks", None) or ())
