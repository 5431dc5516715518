"""Property 1's residuals and the step: the same case (haptic_loop.yaml, 20 s) at device/PSPM/operator
steps of 2, 1 and 0.5 ms — the harvest gap (second order), the observer's error (first order), the
energy closure (rounding) and the trajectory's convergence."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.common import HAPTIC_BASE, HAPTIC_SIGNALS, md_table, pyplot, say
from telecosim.orchestrator.campaign.energy import energy_terms, observer
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.case_runs import extend


def step_scaling(res: Results, work: Path, steps=(0.002, 0.001, 0.0005)):
    """The same case (haptic_loop.yaml, 20 s) at device/PSPM/operator steps of 2, 1, 0.5 ms."""
    runs = {}
    for h in steps:
        over = {"base_step": h, "units": {u: {"step": h} for u in ("master", "pspm", "operator")},
                "record": {"every": h, "signals": HAPTIC_SIGNALS}, "plots": []}
        name = f"steps_{int(round(h * 1e6)):05d}us"
        run = extend(HAPTIC_BASE, over, work, name)
        assert run.summary["completed"], run.summary["error"]
        e = energy_terms(run)
        obs = observer(run, e)
        runs[h] = (run, e)
        row = {"step_s": h, "min_margin_J": float(e["margin"].min()), "max_closure_J": float(np.abs(e["closure"]).max()),
               "final_dissipated_J": float(e["D"][-1]), "final_harvested_J": float(e["Hv"][-1]),
               "final_gap_J": float(e["gap"][-1]), "gap_relative": float(e["gap"][-1] / e["D"][-1]),
               "observer_error_J": obs["obs_error_J"], "trapezoid_error_J": obs["trap_error_J"],
               "rebuilt_error_J": obs["rebuilt_error_J"], "final_work_J": float(e["W"][-1]), "wall_s": run.wall_s}
        res.add("steps", row)
        say(f"[1 steps] h = {h * 1e3:g} ms: gap {row['final_gap_J']:.3e} J ({row['gap_relative']:.2e} of D), "
            f"observer error {row['observer_error_J']:.2e} J, closure {row['max_closure_J']:.1e} J")
    finest = min(steps)
    _, ef = runs[finest]
    for row in res.rows["steps"]:
        _, e = runs[row["step_s"]]
        grid_t = np.arange(0, min(e["t"][-1], ef["t"][-1]) + 1e-9, max(steps))
        xi = np.array([np.interp(grid_t, e["t"], e["x"][:, k]) for k in range(4)])
        xf = np.array([np.interp(grid_t, ef["t"], ef["x"][:, k]) for k in range(4)])
        row["x_difference_to_finest_m"] = float(np.max(np.abs(xi - xf)))
    res.traces["steps"] = {h: {k: runs[h][1][k][:: max(1, len(runs[h][1]["t"]) // 4000)] for k in ("t", "gap", "closure")}
                           for h in steps}


def _figure(res: Results, out: Path) -> dict:
    st = res.rows.get("steps", [])
    if not st:
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    h = np.array([r["step_s"] for r in st]) * 1e3
    ax = axes[0]
    for key, lab in (("final_gap_J", "harvest gap D − D_harv (t = 20 s)"), ("observer_error_J", "observer max |E_obs − W| (rectangle)"),
                     ("trapezoid_error_J", "observer max |E_trap − W| (trapezoid)"),
                     ("x_difference_to_finest_m", "max |x_h − x_0.5ms| [m]"), ("max_closure_J", "energy closure max |r|")):
        pts = [(hh, r[key]) for hh, r in zip(h, st) if r[key] > 0]
        ax.loglog([a for a, _ in pts], [b for _, b in pts], "o-", label=lab)
    ax.loglog(h, st[0]["final_gap_J"] * (h / h[0]) ** 2, "k:", lw=0.8, label="∝ h²")
    ax.loglog(h, st[0]["observer_error_J"] * (h / h[0]), "k--", lw=0.8, label="∝ h")
    ax.set_xticks(h, [f"{x:g}" for x in h])
    ax.minorticks_off()
    ax.set_xlabel("device / PSPM / operator step h [ms]")
    ax.set_ylabel("J (or m)")
    ax.set_title("haptic_loop.yaml at 2, 1, 0.5 ms: residuals vs step", fontsize=9)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3, which="both")
    ax = axes[1]
    for hh, tr in res.traces.get("steps", {}).items():
        ax.plot(tr["t"], tr["gap"], lw=1, label=f"gap, h = {hh * 1e3:g} ms")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("D − D_harv [J]")
    ax.set_title("harvest gap over the run", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.savefig(out / "p1_step_scaling.png", dpi=100)
    plt.close(fig)
    return {"steps": "p1_step_scaling.png"}


def _report(res: Results, files: dict) -> list[str]:
    st = res.rows.get("steps", [])
    if not st:
        return []
    L = ["### Discretization residuals and the step", "",
         "`haptic_loop.yaml` (20 s, 150 ms ± 20 ms, bursty loss) at device/PSPM/operator steps of 2, 1 and 0.5 ms:", "",
         md_table(st, ["step_s", "min_margin_J", "final_gap_J", "gap_relative", "observer_error_J", "trapezoid_error_J",
                       "rebuilt_error_J", "max_closure_J", "x_difference_to_finest_m"],
                  ["h [s]", "margin J", "harvest gap J", "gap / D", "observer err J", "trapezoid err J",
                   "rebuilt work err J", "closure J", "max |x_h − x_0.5ms| m"]), ""]
    if len(st) >= 2:
        r = [st[i]["final_gap_J"] / st[i + 1]["final_gap_J"] for i in range(len(st) - 1)]
        o = [st[i]["observer_error_J"] / st[i + 1]["observer_error_J"] for i in range(len(st) - 1)]
        L += [f"Halving the step divides the harvest gap by {', '.join(f'{x:.2f}' for x in r)} and the observer error "
              f"by {', '.join(f'{x:.2f}' for x in o)}.", ""]
    if "steps" in files:
        L += [f"![step scaling]({files['steps']})", ""]
    return L


PROPERTY = Property(key="1", title="discretization residuals of property 1 against the step", part="1 step scaling",
                    run=lambda ctx: step_scaling(ctx.results, ctx.work), figures=_figure, report=_report)
