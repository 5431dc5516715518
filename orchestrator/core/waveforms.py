"""Scripted input waveforms, built from plain data (never evaluated as code).

A signal is a function of time (and of the sample index, for the per-packet
sign flip) returning a vector of the target's length. Scenario form::

    signal: {type: sine, amplitude: 2.0, frequency: 5.0}
    signal: {type: sum, terms: [{type: steps, times: [1, 3], values: [0.5, -0.5]}, ...]}

Every numeric field may be a scalar (broadcast) or a vector of the target's length.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from telecosim.orchestrator.core.yamlsource import Mapping, ScenarioError, finite_number, number_expected

# type -> (required fields, optional fields with defaults)
SIGNAL_FIELDS = {
    "constant": ({"value"}, {}),
    "steps": ({"times", "values"}, {"initial": 0.0}),
    "table": ({"times", "values"}, {"interpolation": "linear"}),
    "sine": ({"amplitude", "frequency"}, {"phase": 0.0, "offset": 0.0, "start": 0.0}),
    "square": ({"amplitude", "frequency"}, {"offset": 0.0, "start": 0.0}),
    "chirp": ({"amplitude", "f0", "f1", "duration"}, {"start": 0.0}),
    "noise": ({"std"}, {"mean": 0.0, "start": 0.0}),
    "alternating": ({"amplitude"}, {"start": 0.0}),
    "sum": ({"terms"}, {}),
}


@dataclass
class Signal:
    kind: str
    fields: dict
    size: int
    terms: list | None = None
    rng: np.random.Generator | None = None

    def value(self, t: float, sample: int) -> np.ndarray:
        """Value at time t; `sample` counts the samples taken so far (for `alternating`)."""
        return self.values(np.array([t], dtype=float), np.array([sample]))[0]

    def values(self, times: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """Row k: the value at times[k] for the sample count samples[k], as K calls of ``value`` in order
        would give (each element by the same IEEE operations; ``noise`` draws row by row)."""
        f = self.fields
        t = np.asarray(times, dtype=float)[:, None]
        rows = len(t)
        if self.kind == "sum":
            return sum((term.values(times, samples) for term in self.terms), np.zeros((rows, self.size)))
        if self.kind == "constant":
            return np.tile(f["value"], (rows, 1))
        if self.kind == "steps":
            out = np.tile(f["initial"], (rows, 1))
            for time, val in zip(f["times"], f["values"]):
                out[t[:, 0] >= time] = val
            return out
        if self.kind == "table":
            times_, values = f["times"], f["values"]
            if f["interpolation"] == "hold":
                return values[np.maximum(0, np.searchsorted(times_, t[:, 0], side="right") - 1)]
            return np.stack([np.interp(t[:, 0], times_, values[:, i]) for i in range(self.size)], axis=1)
        active = t >= f["start"]
        tau = t - f["start"]
        if self.kind == "sine":
            return f["offset"] + active * f["amplitude"] * np.sin(2 * math.pi * f["frequency"] * tau + f["phase"])
        if self.kind == "square":
            return f["offset"] + active * f["amplitude"] * np.sign(np.sin(2 * math.pi * f["frequency"] * tau) + 1e-300)
        if self.kind == "chirp":
            # linear chirp f0 -> f1 over `duration`, then holds f1
            tc = np.minimum(tau, f["duration"])
            rate = (f["f1"] - f["f0"]) / f["duration"]
            phase = 2 * math.pi * (f["f0"] * tc + 0.5 * rate * tc ** 2 + f["f1"] * np.maximum(tau - f["duration"], 0))
            return active * f["amplitude"] * np.sin(phase)
        if self.kind == "noise":
            draw = self.rng.standard_normal((rows, self.size))  # drawn every sample, active or not: determinism
            return active * (f["mean"] + f["std"] * draw)
        if self.kind == "alternating":
            sign = np.where(np.asarray(samples)[:, None] % 2 == 0, 1.0, -1.0)
            return active * f["amplitude"] * sign
        raise AssertionError(self.kind)


_finite = finite_number


def _vector(raw, size, file, line, field):
    if isinstance(raw, list):
        if len(raw) != size or not all(map(_finite, raw)):
            raise ScenarioError(file, line, field, f"a list of {size} finite numbers", raw)
        return np.array(raw, dtype=float)
    if not _finite(raw):
        raise ScenarioError(file, line, field, f"{number_expected(raw)} or a list of {size} of them", raw)
    return np.full(size, float(raw))


def parse_signal(raw, size: int, file, field: str, rng_factory) -> Signal:
    """Validate a signal mapping for a target of `size` elements."""
    line = raw.line if isinstance(raw, Mapping) else 0
    if not isinstance(raw, dict):
        raise ScenarioError(file, line, field, "a mapping with a 'type'", raw)
    kind = raw.get("type")
    if not isinstance(kind, str) or kind not in SIGNAL_FIELDS:
        raise ScenarioError(file, line, f"{field}.type", f"one of {sorted(SIGNAL_FIELDS)}", kind)
    required, optional = SIGNAL_FIELDS[kind]
    missing = required - set(raw)
    if missing:
        raise ScenarioError(file, line, field, f"fields {sorted(missing)} for type '{kind}'")
    unknown = set(raw) - required - set(optional) - {"type"}
    if unknown:
        raise ScenarioError(file, raw.line_of(sorted(unknown)[0]), field,
                            f"only fields {sorted(required | set(optional))} for type '{kind}'", sorted(unknown))
    fields = {}
    lines = raw.line_of
    if kind == "sum":
        terms = raw["terms"]
        if not isinstance(terms, list) or not terms:
            raise ScenarioError(file, lines("terms"), f"{field}.terms", "a non-empty list of signals", terms)
        parsed = [parse_signal(t, size, file, f"{field}.terms[{i}]", rng_factory) for i, t in enumerate(terms)]
        return Signal(kind, fields, size, terms=parsed)
    for name in required | set(optional):
        value = raw.get(name, optional.get(name))
        where = f"{field}.{name}"
        if name == "interpolation":
            if value not in ("linear", "hold"):
                raise ScenarioError(file, lines(name), where, "'linear' or 'hold'", value)
            fields[name] = value
        elif name == "times":
            if (not isinstance(value, list) or not value or not all(map(_finite, value))
                    or any(b < a for a, b in zip(value, value[1:]))):
                raise ScenarioError(file, lines(name), where, "a non-empty, non-decreasing list of finite times",
                                    value)
            fields[name] = np.array(value, dtype=float)
        elif name == "values":
            if not isinstance(value, list):
                raise ScenarioError(file, lines(name), where, "a list with one value per time", value)
            fields[name] = np.array([_vector(v, size, file, lines(name), where) for v in value])
        else:
            fields[name] = _vector(value, size, file, lines(name), where)
    if "times" in fields and len(fields["times"]) != len(fields["values"]):
        raise ScenarioError(file, lines("values"), f"{field}.values",
                            f"{len(fields['times'])} values (one per time)", len(fields["values"]))
    for name in ("frequency", "duration", "std"):
        if name in fields and np.any(fields[name] < 0) or (name == "duration" and name in fields and np.any(fields[name] <= 0)):
            raise ScenarioError(file, lines(name), f"{field}.{name}", "a non-negative value" if name != "duration" else "a positive value", raw.get(name))
    return Signal(kind, fields, size, rng=rng_factory() if kind == "noise" else None)
