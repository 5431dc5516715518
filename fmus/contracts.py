"""Interface contracts a unit can declare it meets (``implements:`` in its unit.yaml).

A contract names the variables a kind of unit must have, so that scenarios, checks and analyses can
swap one such unit for another without knowing which it is. The one contract today is the passivity
layer (docs/design.md §3.9): the operator-side unit between the link that carries the robot side's cue
and the MasterDevice (PSPM, TDPA, the wave-variable layer).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Port:
    name: str
    type: str
    causality: str
    size: int | None       # None: a scalar
    meaning: str


#: The passivity-layer contract. Over every device step, Δ(KE + S + stored_energy) ≤ ΔW_h, where KE and S
#: are the device's kinetic and spring energies and W_h the human's work: hence W_h(t) ≥ −(KE + S + E_L)(0),
#: the bound the `passivity` analysis checks. The layer's parameters K_M, B_M and x0 must be the device's
#: (B_M at most the device's): orchestrator/post/stability_checks.py warns otherwise.
PASSIVITY_LAYER = (
    Port("f", "Real", "input", 4, "the newest packet of the link from the robot side (a cue, N; a wave layer's wave)"),
    Port("packet_count", "Integer", "input", None, "that link's counter: a change means f is new"),
    Port("x_M", "Real", "input", 4, "device position after its step, m"),
    Port("v_M", "Real", "input", 4, "device velocity after its step, m/s"),
    Port("K_M", "Real", "parameter", 4, "the device's spring stiffness, N/m"),
    Port("B_M", "Real", "parameter", 4, "the device damping the layer may count on (at most the device's), N·s/m"),
    Port("x0", "Real", "parameter", 4, "the device's initial position, m"),
    Port("y_bar", "Real", "output", 4, "set-position of the device's spring (MasterDevice.y_bar), m"),
    Port("force", "Real", "output", 4, "additive force on the device (MasterDevice.f_layer), held over its next step, N"),
    Port("stored_energy", "Real", "output", None, "E_L >= 0: the energy the layer holds for the device, J"),
    Port("cue_rendered", "Real", "output", 4, "the cue the device renders: K_M y_bar for a set-point layer (its cue is "
         "the set-point f / K_M), K_M (y_bar - x0) + force for a force layer, N"),
)

CONTRACTS = {"passivity_layer": PASSIVITY_LAYER}


def contract_violations(contract: str, variables) -> list[str]:
    """What a unit's declared variables lack of ``contract`` (empty: it meets it)."""
    declared = {v.name: v for v in variables}
    problems = []
    for port in CONTRACTS[contract]:
        var = declared.get(port.name)
        want = f"{port.causality} {port.type}" + (f"[{port.size}]" if port.size else " scalar")
        if var is None:
            problems.append(f"'{port.name}' ({want}: {port.meaning}) is missing")
        elif (var.causality, var.type, var.size) != (port.causality, port.type, port.size):
            have = f"{var.causality} {var.type}" + (f"[{var.size}]" if var.size else " scalar")
            problems.append(f"'{port.name}' is {have}, the contract wants {want}")
    return problems
