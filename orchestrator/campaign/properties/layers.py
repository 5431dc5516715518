"""Property 7: every passivity layer keeps the operator port passive over the randomized haptic cases of
property 1, and each one's energy check removed does not (docs/stability.md, "Passivity layers compared").

Each random haptic case (cases.haptic_case: device, hand, cue, network) runs on the layers' base
(scenarios/stability/layers/haptic_loop.yaml) with each layer's variant file, its check on and off. The bound
is the layer-neutral one of the contract (docs/design.md §3.9): W_h(t) ≥ −(KE + S + E_L)(0)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.cases import haptic_case
from telecosim.orchestrator.campaign.common import STABILITY, TOL_J, md_table, pyplot, say
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.core.loading import load_variant, run_in_memory
from telecosim.orchestrator.core.yamlsource import Replace
from telecosim.orchestrator.post.analysis import passivity, transparency

LAYERS_DIR = STABILITY / "layers"
BASE = LAYERS_DIR / "haptic_loop.yaml"
ENERGIES = ["master.work_human", "master.kinetic_energy", "master.spring_energy", "layer.stored_energy"]
#: layer -> (its variant file, the unit whose input takes the case's cue, and whether that input is on the downlink)
LAYERS = {"pspm": ("pspm.yaml", "layer", True), "tdpa": ("tdpa.yaml", "layer", True),
          "wave": ("wave.yaml", "remote", False)}
SHARED_PARAMETERS = ("K_M", "B_M", "x0", "E_init", "E_min")   # the case's PSPM draws every layer takes


def layer_changes(case, layer: str, enabled: bool) -> dict:
    """The case's draws as changes over the layers' base and ``layer``'s variant: device, hand, network and
    cue as drawn; the layer's shared parameters as PSPM's were drawn; its check on or off."""
    over = case.over
    _, cue_unit, on_downlink = LAYERS[layer]
    drawn = over["units"]["pspm"]["parameters"]
    cue = dict(over["inputs"][0])
    cue["to"] = f"{cue_unit}.cue" if cue_unit == "remote" else "layer.f"
    if on_downlink:
        cue["counter"] = "layer.packet_count"
    else:                               # the wave layer: the cue applied at the remote, its wave on the downlink
        cue.pop("channel", None)
        cue.pop("counter", None)
    units = {"master": over["units"]["master"], "operator": over["units"]["operator"],
             "layer": {"parameters": {**{k: drawn[k] for k in SHARED_PARAMETERS}, "enabled": enabled}}}
    if not on_downlink:
        units["remote"] = {"step": cue["rate"]}   # it sends its wave at the case's cue rate: the downlink's draws
    return {"name": f"{case.name}_{layer}", "duration": over["duration"], "seed": over["seed"], "units": units,
            "channels": {"downlink": Replace(over["channels"]["downlink"])},   # whole, as cases.compose gives it
            "inputs": [cue], "plots": [], "summary": {}}


def run_layer(case, layer: str, enabled: bool) -> dict:
    """One case with one layer: the passivity bound's margin and how much of the cue the device rendered."""
    variant = LAYERS_DIR / LAYERS[layer][0]
    scenario = load_variant(BASE, variant, layer_changes(case, layer, enabled))
    result = run_in_memory(scenario)
    row = {"seed": case.seed, "layer": layer, "check": "on" if enabled else "off", "delay": case.info["delay"],
           "loss": case.info["loss"], "loss_model": case.info["loss_model"], "completed": result.summary["completed"]}
    if not result.summary["completed"]:
        return {**row, "min_margin_J": float("nan"), "holds": False, "error": result.summary.get("error")}
    bound = passivity(result.columns, result.data, ENERGIES)
    cue = "remote.cue" if LAYERS[layer][1] == "remote" else "layer.f"
    rendered = transparency(result.columns, result.data, {"cue": cue, "cue_rendered": "layer.cue_rendered"})
    return {**row, "min_margin_J": bound["min_margin_J"], "holds": bound["holds"],
            "cue_delivered_fraction": rendered["cue_delivered_fraction"]}


def prop7_layers(ctx) -> None:
    for seed in ctx.seeds("haptic"):
        case = haptic_case(seed)
        for layer in LAYERS:
            for enabled in (True, False):
                row = run_layer(case, layer, enabled)
                ctx.results.add("p7", row)
        mine = [r for r in ctx.results.rows["p7"] if r["seed"] == seed]
        say(f"[7] haptic {seed}: " + ", ".join(f"{r['layer']} {r['check']} {r['min_margin_J']:.3g} J"
                                               for r in mine))


def _summary(res) -> list[dict]:
    rows = res.rows.get("p7", [])
    out = []
    for layer in LAYERS:
        on = [r for r in rows if r["layer"] == layer and r["check"] == "on"]
        off = [r for r in rows if r["layer"] == layer and r["check"] == "off"]
        if on:
            out.append({"property": f"7 {layer} passive (its check on)", "cases": len(on),
                        "passed": sum(r["holds"] for r in on), "worst_margin": min(r["min_margin_J"] for r in on),
                        "unit": "J (≥ 0)"})
        if off:
            out.append({"property": f"7 mutation {layer} check off caught", "cases": len(off),
                        "passed": sum(not r["holds"] for r in off),
                        "worst_margin": min(r["min_margin_J"] for r in off), "unit": "J (violations)"})
    return out


def _figure(res, out: Path) -> dict:
    rows = res.rows.get("p7", [])
    if not rows:
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(1, len(LAYERS), figsize=(4.2 * len(LAYERS), 3.6), sharey=True, constrained_layout=True)
    for ax, layer in zip(np.atleast_1d(axes), LAYERS):
        for check, marker, color in (("on", "o", "tab:blue"), ("off", "x", "tab:red")):
            mine = [r for r in rows if r["layer"] == layer and r["check"] == check]
            margin = np.array([r["min_margin_J"] for r in mine], dtype=float)
            ax.scatter([r["delay"] for r in mine], np.sign(margin) * np.log10(1 + np.abs(margin) / TOL_J),
                       marker=marker, s=14, color=color, label=f"check {check}")
        ax.axhline(0, color="k", lw=0.8, ls="--")
        ax.set_title(layer, fontsize=9)
        ax.set_xlabel("downlink delay [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("sign · log10(1 + |min margin| / 1e-9 J)")
    axes[0].legend(fontsize=7)
    fig.savefig(out / "p7_layers.png", dpi=100)
    plt.close(fig)
    return {"p7": "p7_layers.png"}


def _report(res, files: dict) -> list[str]:
    rows = res.rows.get("p7", [])
    if not rows:
        return []
    table = []
    for layer in LAYERS:
        for check in ("on", "off"):
            mine = [r for r in rows if r["layer"] == layer and r["check"] == check]
            delivered = [r["cue_delivered_fraction"] for r in mine if "cue_delivered_fraction" in r]
            table.append({"layer": layer, "check": check, "cases": len(mine),
                          "hold": sum(r["holds"] for r in mine), "worst_margin_J": min(r["min_margin_J"] for r in mine),
                          "median_delivered": float(np.nanmedian(delivered)) if delivered else float("nan")})
    L = ["## 7. Every passivity layer, and each one's check removed", "",
         "The randomized haptic cases of property 1 on `scenarios/stability/layers/haptic_loop.yaml`, each with every "
         "layer's variant, its energy check on and off (the counterfactual).", "",
         md_table(table, ["layer", "check", "cases", "hold", "worst_margin_J", "median_delivered"],
                  ["layer", "energy check", "cases", "bound holds", "worst margin J", "median cue delivered"]), ""]
    if "p7" in files:
        L += [f"![layers]({files['p7']})", ""]
    return L


PROPERTY = Property(key="7", title="every passivity layer passive on the random cases; each check removed is not",
                    part="7 layers", run=prop7_layers, rows=_summary, figures=_figure, report=_report)
