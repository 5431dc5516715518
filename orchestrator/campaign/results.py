"""The campaign's results and how they are kept: results.json, plain data (never a pickle, so a
campaign folder from elsewhere can be rerendered without running anything from it).

The encoding is strict JSON: numpy arrays become ``{"__ndarray__": [...], "dtype": "<f8",
"shape": [...]}``, non-finite floats ``{"__float__": "nan"}``, mappings with keys that are not
strings (the step-scaling traces, keyed by the step) ``{"__items__": [[key, value], ...]}``, numpy
scalars plain numbers; tuples are written as lists. Decoding gives back equal values (floats are
written with repr, which round-trips exactly), so a report rendered from the file is the report
rendered from the run.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FILE = "results.json"
FORMAT = "telecosim-campaign-results"
VERSION = 1


@dataclass
class Results:
    rows: dict = field(default_factory=dict)      # table -> list of rows (p1, grid, steps, p2, ...)
    traces: dict = field(default_factory=dict)    # name -> traces for figures
    extra: dict = field(default_factory=dict)     # fmus (unit -> hash), fmus_changed
    timing: dict = field(default_factory=dict)    # part -> wall s

    def add(self, table, row):
        self.rows.setdefault(table, []).append(row)


class ResultsFileError(ValueError):
    """results.json is missing, unreadable or not a campaign's."""


def encode(obj):
    """`obj` as JSON-ready data (see the module docstring)."""
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj):
            return {k: encode(v) for k, v in obj.items()}
        return {"__items__": [[encode(k), encode(v)] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        return [encode(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError("arrays of Python objects are not stored")
        return {"__ndarray__": encode(obj.ravel().tolist()), "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else {"__float__": repr(v)}
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot store a {type(obj).__name__} in {FILE}")


def decode(data):
    """The inverse of `encode`."""
    if isinstance(data, list):
        return [decode(v) for v in data]
    if not isinstance(data, dict):
        return data
    if "__ndarray__" in data:
        return np.array(decode(data["__ndarray__"]), dtype=np.dtype(data["dtype"])).reshape(data["shape"])
    if "__float__" in data:
        if data["__float__"] not in ("nan", "inf", "-inf"):
            raise ResultsFileError(f"bad non-finite float {data['__float__']!r}")
        return float(data["__float__"])
    if "__items__" in data:
        return {decode(k): decode(v) for k, v in data["__items__"]}
    return {k: decode(v) for k, v in data.items()}


def save(folder: Path, res: Results, *, full: bool, seed: int, wall_s: float) -> Path:
    """Write folder/results.json: the results and how the campaign was run."""
    doc = {"format": FORMAT, "version": VERSION, "full": bool(full), "seed": int(seed), "wall_s": float(wall_s),
           "results": encode({"rows": res.rows, "traces": res.traces, "extra": res.extra, "timing": res.timing})}
    path = folder / FILE
    path.write_text(json.dumps(doc, allow_nan=False, ensure_ascii=False, separators=(",", ":")), encoding="utf-8")
    return path


def load(folder: Path) -> tuple[Results, dict]:
    """(results, {"full", "seed", "wall_s"}) from folder/results.json; ResultsFileError if it is
    missing or not a campaign's results. Nothing else in the folder is read."""
    path = folder / FILE
    if not path.is_file():
        hint = (f"; {folder / 'results.pickle'} is from an older campaign and is not loaded (unpickling a file "
                "can run arbitrary code): run the campaign again") if (folder / "results.pickle").exists() else ""
        raise ResultsFileError(f"{path} not found{hint}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, RecursionError, json.JSONDecodeError) as e:
        raise ResultsFileError(f"{path}: not readable as JSON: {e}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ResultsFileError(f"{path}: not a campaign's results (format must be '{FORMAT}')")
    if doc.get("version") != VERSION:
        raise ResultsFileError(f"{path}: format version {doc.get('version')!r}, this campaign reads {VERSION}")
    parts = ("rows", "traces", "extra", "timing")
    try:
        body = decode(doc.get("results"))
        meta = {"full": bool(doc.get("full")), "seed": int(doc.get("seed", 0)),
                "wall_s": float(doc.get("wall_s", 0.0))}
    except (TypeError, ValueError, KeyError, RecursionError) as e:
        raise ResultsFileError(f"{path}: malformed: {e!r}") from None
    if not isinstance(body, dict) or not all(isinstance(body.get(k), dict) for k in parts):
        raise ResultsFileError(f"{path}: 'results' must hold the mappings {', '.join(parts)}")
    return Results(**{k: body[k] for k in parts}), meta
