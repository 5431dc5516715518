"""Static stability checks of a scenario (no unit is run): docs/stability.md, property 3.

Colgate & Schenkel (1997): a virtual spring K computed from position samples taken every T
seconds and held (zero-order hold) on a device with physical damping b is passive only if

    b > K T / 2        (per axis; with a virtual damper B as well: b > K T / 2 + |B|).

``sampled_data_warnings(scenario)`` applies it to every MasterDevice unit of a scenario:

- the device's own feedback spring K_M at the device's communication step, with its damping
  B_M (the condition the issue names: what a real device rendering K_M at that period needs).
  The simulated MasterDevice integrates its spring exactly (matrix exponential), so the
  simulation itself does not show this instability; the warning is about the device the
  scenario stands for;
- every Operator unit driving the device's tau_h directly: the scripted hand
  tau_h = K_h (x_d - x_M) - B_h v_M is computed from samples every operator step and held, so
  in the simulation it *is* a sampled spring K_h acting on the device
  (scenarios/stability/colgate_wall_*.yaml show the growth when b < K_h T / 2).

``layer_warnings(scenario)`` checks what a passivity layer's guarantee assumes of its parameters: every
unit whose unit.yaml implements the passivity-layer contract (fmus/contracts.py: PSPM, TDPA, the wave
layer) and drives a MasterDevice has the device's K_M and x0 and at most its B_M.
Both return human-readable lines (empty: nothing to report).
"""
from __future__ import annotations

from telecosim.fmus.spec import project_spec
from telecosim.orchestrator.core.resolve import read_interface

N_AXES = 4


def _model_name(unit) -> str:
    if unit.interface is not None:
        return unit.interface.md.modelName
    return unit.project_unit or unit.fmu


def parameter_vector(unit, name, size=N_AXES) -> list[float]:
    """Parameter `name` of a unit per element: scenario value, else the FMU's start value."""
    out = []
    for i in range(1, size + 1):
        key = f"{name}[{i}]"
        if key in unit.values:
            out.append(float(unit.values[key]))
            continue
        raw = (unit.parameters or {}).get(name) if unit.interface is None else None
        if raw is not None:           # an unresolved scenario: the file's own value
            out.append(float(raw[i - 1] if isinstance(raw, list) else raw))
            continue
        scalars = unit.interface.lookup(name) if unit.interface is not None else None
        if scalars is None:
            scalars = read_interface(unit.fmu_path).lookup(name) if unit.fmu_path.is_file() else None
        if scalars is None:
            raise KeyError(f"{unit.name}: no parameter {name}")
        out.append(float(scalars[i - 1].start if len(scalars) >= i else scalars[0].start))
    return out


def _drivers(scenario, unit_name, input_name):
    """Units whose outputs drive `unit_name.input_name` directly (no network channel)."""
    out = []
    for c in getattr(scenario, "connections", []):
        if c.target.unit == unit_name and c.target.name.split("[")[0] == input_name and c.channel is None:
            out.append(c.source.unit)
    return out


def sampled_data_margins(scenario) -> list[dict]:
    """One row per (MasterDevice, rendered spring, axis): b, K, T, K T / 2 and the margin b - K T / 2."""
    rows = []
    for name, unit in scenario.units.items():
        if _model_name(unit) != "MasterDevice":
            continue
        B, K = parameter_vector(unit, "B_M"), parameter_vector(unit, "K_M")
        for i in range(N_AXES):
            rows.append({"unit": name, "spring": f"{name}.K_M", "axis": i + 1, "b": B[i], "K": K[i],
                         "T": unit.step, "KT_2": K[i] * unit.step / 2, "margin": B[i] - K[i] * unit.step / 2,
                         "rendered_by": name})
        for src in _drivers(scenario, name, "tau_h"):
            op = scenario.units[src]
            if _model_name(op) != "Operator":
                continue
            Kh = parameter_vector(op, "K_h")
            for i in range(N_AXES):
                rows.append({"unit": name, "spring": f"{src}.K_h", "axis": i + 1, "b": B[i], "K": Kh[i],
                             "T": op.step, "KT_2": Kh[i] * op.step / 2, "margin": B[i] - Kh[i] * op.step / 2,
                             "rendered_by": src})
    return rows


def sampled_data_warnings(scenario) -> list[str]:
    """Colgate–Schenkel b > K T / 2 for every MasterDevice of `scenario`: one line per violating
    spring (the axes with the same numbers grouped), empty when every rendered spring passes."""
    groups: dict = {}
    for r in sampled_data_margins(scenario):
        if r["margin"] > 0 or (r["K"] == 0 and r["b"] >= 0):
            continue
        groups.setdefault((r["unit"], r["spring"], r["rendered_by"], r["b"], r["K"], r["T"]), []).append(r["axis"])
    out = []
    for (unit, spring, by, b, K, T), axes in groups.items():
        ax = ",".join(str(a) for a in axes)
        if by == unit:
            what = f"its spring K_M[{ax}] = {K:g} N/m rendered every T = {T:g} s"
        else:
            what = f"the spring K_h[{ax}] = {K:g} N/m of unit '{by}' (sampled and held every T = {T:g} s)"
        out.append(f"unit '{unit}': {what} needs damping B_M[{ax}] > K T / 2 = {K * T / 2:.4g} N.s/m "
                   f"(Colgate–Schenkel), has {b:g}: the rendered spring is not passive")
    return out


def implements(unit, contract: str) -> bool:
    """Whether a scenario's unit is a project unit (by name, or an FMU built from one: its model name) whose
    unit.yaml declares ``contract``; a foreign FMU declares no contract."""
    try:
        spec = project_spec(_model_name(unit))
    except KeyError:
        return False
    return contract in spec.implements


def passivity_layers(scenario) -> list[tuple[str, str]]:
    """(layer, device) pairs: a unit implementing the passivity-layer contract (fmus/contracts.py) that drives a
    MasterDevice by its y_bar (-> y_bar) or its force (-> f_layer)."""
    drives = {("y_bar", "y_bar"), ("force", "f_layer")}
    pairs = []
    for c in getattr(scenario, "connections", []):
        if (c.source.name.split("[")[0], c.target.name.split("[")[0]) not in drives:
            continue
        layer, device = scenario.units[c.source.unit], scenario.units[c.target.unit]
        if implements(layer, "passivity_layer") and _model_name(device) == "MasterDevice":
            if (layer.name, device.name) not in pairs:
                pairs.append((layer.name, device.name))
    return pairs


# What the layer's guarantee assumes of its parameters against the device's (docs/design.md §3.9):
# the same spring and start, and no more damping than the device has (the layer counts on it).
LAYER_PARAMETER_RULES = (("K_M", lambda p, m: abs(p - m) <= 1e-12 * max(1.0, abs(m)), "equal"),
                         ("B_M", lambda p, m: p <= m, "be at most"),
                         ("x0", lambda p, m: abs(p - m) <= 1e-12, "equal"))


def layer_warnings(scenario) -> list[str]:
    """Every passivity layer's K_M, B_M and x0 against the MasterDevice it drives: one line per element that
    voids the layer's passivity guarantee, naming both units (empty when all hold)."""
    out = []
    for layer_name, device_name in passivity_layers(scenario):
        layer, device = scenario.units[layer_name], scenario.units[device_name]
        for name, holds, text in LAYER_PARAMETER_RULES:
            p, m = parameter_vector(layer, name), parameter_vector(device, name)
            for i in range(N_AXES):
                if not holds(p[i], m[i]):
                    out.append(f"unit '{layer_name}': {name}[{i + 1}] = {p[i]:g} must {text} unit "
                               f"'{device_name}' {name}[{i + 1}] = {m[i]:g}: the layer's passivity guarantee "
                               f"does not hold")
    return out
