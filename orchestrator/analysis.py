"""Numbers computed from a run's recorded signals (the run summary).

Scenario form::

    summary:
      passivity: [master.work_human, master.kinetic_energy, master.spring_energy, pspm.reservoir_energy]

Each key names one analysis of ANALYSES; its value lists the recorded signals
it reads. Nothing in the scenario is evaluated as code.
"""
from __future__ import annotations

import numpy as np


def column_block(columns: list[str], data: np.ndarray, label: str) -> np.ndarray:
    """The columns of a (vector) signal `unit.var` or `unit.var[i]` as an (N, k) array."""
    exact = [i for i, c in enumerate(columns) if c == label]
    if not exact:
        exact = [i for i, c in enumerate(columns) if c.startswith(label + "[")]
    if not exact:
        raise KeyError(f"signal '{label}' was not recorded")
    return data[:, exact]


def passivity(columns, data, labels) -> dict:
    """Passivity at the operator port (DESIGN.md §3).

    ∫₀ᵗ τ_h·ẋ dt ≥ −(½ẋ(0)ᵀMẋ(0) + ½‖x(0) − ȳ(0)‖²_K + E(0)) for all t.
    Returns the bound, the smallest margin (work − bound) and when it occurs.
    """
    work, kinetic, spring, reservoir = (column_block(columns, data, lab)[:, 0] for lab in labels)
    bound = 0.0 - (kinetic[0] + spring[0] + reservoir[0])
    margin = work - bound
    k = int(np.argmin(margin))
    return {"bound_J": float(bound), "min_margin_J": float(margin[k]), "min_margin_time_s": float(data[k, 0]),
            "final_work_J": float(work[-1]), "final_reservoir_J": float(reservoir[-1]),
            "holds": bool(margin[k] >= -1e-9)}


ANALYSES = {"passivity": passivity}


def summarize(scenario, columns, data) -> dict:
    """Run every analysis the scenario asks for; a missing signal is reported, not fatal."""
    out = {}
    spec = scenario.summary or {}
    for name, labels in spec.items():
        try:
            out[name] = ANALYSES[name](columns, data, labels)
        except (KeyError, IndexError, ValueError) as e:
            out[name] = {"error": str(e)}
    return out
