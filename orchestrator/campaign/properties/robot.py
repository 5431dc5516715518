"""Property 6: robot-side stability over the delay × loss grid and the random robot cases — task
regulated, both bodies in view, joint limits respected, controllers never blind, finite — claimed
for round trips up to ROBOT_CLAIM_RT_S. Its cases run with property 1's (the same runs give both)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.common import ROBOT_CLAIM_RT_S, md_table, pyplot
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.results import Results


def _summary(res: Results) -> list[dict]:
    g = res.rows.get("grid", [])
    rr = [r for r in res.rows.get("p1", []) if r["kind"] == "robot"]
    rows = []
    for label, rs in (("grid", g), ("random cases", rr)):
        for inside in (True, False):
            sel = [r for r in rs if bool(r.get("in_claim", True)) == inside]
            if not sel:
                continue
            where = f"round trip ≤ {ROBOT_CLAIM_RT_S:g} s" if inside else f"beyond, round trip > {ROBOT_CLAIM_RT_S:g} s (info)"
            rows.append({"property": f"6 robot stability ({label}, {where})", "cases": len(sel),
                         "passed": sum(bool(r.get("robot_ok")) for r in sel),
                         "worst_margin": max(r.get("task_angle_max_deg", float("nan")) for r in sel),
                         "unit": "° (max task angle)"})
    return rows


def _figure(res: Results, out: Path) -> dict:
    g = res.rows.get("grid", [])
    if not g:
        return {}
    plt = pyplot()
    delays = sorted({r["delay"] for r in g})
    losses = sorted({r["loss"] for r in g})
    fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 1.4 * len(delays) + 2), 2 * (1.4 + 0.7 * len(losses))),
                             constrained_layout=True)
    for ax, key, title, cmap in ((axes[0], "task_angle_max_deg", "max true task angle ∠(s, s_d) [°]", "viridis"),
                                 (axes[1], "min_margin_J", "passivity margin min (W + E₀) [J], ≥ 0 required", "Greens")):
        Z = np.full((len(losses), len(delays)), np.nan)
        for r in g:
            Z[losses.index(r["loss"]), delays.index(r["delay"])] = r.get(key, np.nan)
        im = ax.imshow(Z, origin="lower", cmap=cmap, aspect="auto")
        fig.colorbar(im, ax=ax)
        for r in g:
            i, j = losses.index(r["loss"]), delays.index(r["delay"])
            ok = r.get("robot_ok") and r.get("passed")
            why = [] if ok else [w for w, f in (("task", r.get("task_regulated")), ("view", r.get("both_in_view")),
                                                ("limits", r.get("limits_respected")), ("blind", r.get("never_blind")),
                                                ("finite", r.get("finite")), ("passive", r.get("passed"))) if not f]
            text = f"{r.get(key, float('nan')):.3g}\n" + ("ok" if ok else "FAIL " + ",".join(why))
            text += f"\nlimit {100 * r.get('time_at_limit_fraction', 0):.0f}%"
            ax.text(j, i, text, ha="center", va="center", fontsize=7, color="k" if ok else "r",
                    bbox=dict(facecolor="white", alpha=0.6, lw=0))
        ax.set_xticks(range(len(delays)), [f"{d:g}" for d in delays])
        claimed = [k for k, d in enumerate(delays) if 2 * d <= ROBOT_CLAIM_RT_S + 1e-9]
        if claimed and claimed[-1] < len(delays) - 1:
            ax.axvline(claimed[-1] + 0.5, color="k", lw=2, ls="--")
            ax.text(claimed[-1] + 0.55, len(losses) - 0.55, "beyond the claim →", fontsize=7, va="top")
        ax.set_yticks(range(len(losses)), [f"{l:.0%}" for l in losses])
        ax.set_xlabel("one-way delay on both links [s] (jitter 10 %)")
        ax.set_ylabel("Bernoulli loss on both links")
        ax.set_title(title, fontsize=9)
    fig.suptitle("Robot-side stability map (robot_short.yaml, 12 s; ok = task regulated, both bodies in view, "
                 "limits respected, never blind, finite, passive)", fontsize=9)
    fig.savefig(out / "p6_stability_map.png", dpi=100)
    plt.close(fig)
    return {"p6": "p6_stability_map.png"}


def _report_grid(g, files: dict) -> list[str]:
    if not g:
        return []
    L = ["## 6. Robot-side stability over delay × loss", "",
         md_table(sorted(g, key=lambda r: (r["loss"], r["delay"])),
                  ["delay", "loss", "robot_ok", "passed", "task_angle_max_deg", "task_angle_p95_deg", "image_error_max",
                   "both_in_view", "limits_respected", "time_at_limit_fraction", "never_blind", "min_margin_J", "H_max"],
                  ["delay s", "loss", "robot ok", "passive", "task max °", "task p95 °", "image err", "in view",
                   "limits", "time at limit", "never blind", "margin J", "H max"]), ""]
    if "p6" in files:
        L += [f"![stability map]({files['p6']})", ""]
    return L


def _report_random(rr) -> list[str]:
    if not rr:
        return []
    return [f"Random robot cases (property 6 on the same runs as property 1), by round trip; the property is "
            f"claimed up to a round trip of {ROBOT_CLAIM_RT_S:g} s:", "",
            md_table(sorted(rr, key=lambda r: r["round_trip_s"]),
                     ["seed", "round_trip_s", "in_claim", "robot_ok", "task_angle_max_deg", "task_angle_p95_deg",
                      "both_in_view", "seen_fraction", "never_blind", "limits_respected", "time_at_limit_fraction",
                      "min_margin_J", "label"],
                     ["seed", "round trip s", "claimed", "robot ok", "task max °", "task p95 °", "in view",
                      "seen", "never blind", "limits", "time at limit", "margin J", "case"]), ""]


def _report_both(res: Results, files: dict) -> list[str]:
    return (_report_grid(res.rows.get("grid", []), files)
            + _report_random([r for r in res.rows.get("p1", []) if r["kind"] == "robot"]))


PROPERTY = Property(key="6", title="robot-side stability under the same network",
                    rows=_summary, figures=_figure, report=_report_both)
