"""Property 3: Colgate–Schenkel's sampled-data condition b > K T / 2 (telecosim.orchestrator.post.stability_checks) on every
shipped scenario, and a sampled wall (colgate_wall.yaml) in the time domain on both sides of it:
its energy grows exactly when the check warns."""
from __future__ import annotations

from pathlib import Path

from telecosim.orchestrator.campaign.common import PROJECT, SCENARIOS, STABILITY, md_table, pyplot, say
from telecosim.orchestrator.campaign.energy import growth_rate
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.case_runs import extend
from telecosim.orchestrator.core.loading import load_scenario
from telecosim.orchestrator.post.stability_checks import sampled_data_margins, sampled_data_warnings


def prop3_sampled_data(res: Results, work: Path, full: bool):
    """Colgate–Schenkel on every shipped scenario, and the sampled wall around b = K T / 2."""
    for path in sorted(SCENARIOS.glob("*.yaml")) + sorted(STABILITY.glob("*.yaml")):
        sc = load_scenario(path)
        rows = sampled_data_margins(sc)
        warnings = sampled_data_warnings(sc)
        worst = min(rows, key=lambda r: r["margin"] / max(r["b"], 1e-12)) if rows else None
        res.add("p3", {"scenario": str(path.relative_to(PROJECT)), "springs_checked": len(rows),
                       "warnings": len(warnings), "worst_spring": worst and f"{worst['spring']}[{worst['axis']}]",
                       "worst_b": worst and worst["b"], "worst_KT_2": worst and worst["KT_2"],
                       "worst_margin": worst and worst["margin"], "passes": not warnings})
        say(f"[3] {path.relative_to(PROJECT)}: {len(rows)} springs, {len(warnings)} warnings"
            + (f", worst {worst['spring']}[{worst['axis']}] b {worst['b']:g} vs KT/2 {worst['KT_2']:.3g}" if worst else ""))
    base = STABILITY / "colgate_wall.yaml"
    kt2 = 2000.0 * 0.002 / 2
    ratios = [0.8, 0.9, 0.95, 1.05, 1.1, 1.25] if full else [0.8, 1.25]
    for ratio in ratios:
        b = round(ratio * kt2, 4)
        run = extend(base, {"units": {"master": {"parameters": {"B_M": b}}}, "plots": []}, work,
                     f"wall_b{int(round(b * 1000)):05d}")
        x, v = run.get1("master.x_M[1]"), run.get1("master.v_M[1]")
        t = run.data[:, 0]
        energy = 0.5 * 0.3 * v ** 2 + 0.5 * 2000.0 * x ** 2
        rate = growth_rate(t, energy, 0.2, 0.1)
        res.add("p3_wall", {"b": b, "KT_2": kt2, "b_over_KT_2": ratio, "warned": bool(sampled_data_warnings(run.scenario)),
                            "energy_growth_rate_per_s": rate, "approx_rate_per_s": -(b - kt2) / 0.3,
                            "energy_start_J": float(energy[0]), "energy_end_J": float(energy[-1]),
                            "grows": bool(energy[-1] > energy[0])})
        res.traces[f"wall_{ratio}"] = {"t": t, "energy": energy, "b": b}
        say(f"[3] sampled wall b = {b:g} ({ratio:g} KT/2): energy {energy[0]:.2e} -> {energy[-1]:.2e} J, "
            f"rate {rate:+.3f}/s, warned {bool(sampled_data_warnings(run.scenario))}")


def _summary(res: Results) -> list[dict]:
    rows = []
    p3 = res.rows.get("p3", [])
    if p3:
        rows.append({"property": "3 Colgate–Schenkel, shipped scenarios", "cases": len(p3),
                     "passed": sum(r["passes"] for r in p3),
                     "worst_margin": min((r["worst_margin"] for r in p3 if r["worst_margin"] is not None), default=None),
                     "unit": "N·s/m (b − KT/2)"})
    wall = res.rows.get("p3_wall", [])
    if wall:
        rows.append({"property": "3 sampled wall: grows iff warned", "cases": len(wall),
                     "passed": sum(r["grows"] == r["warned"] for r in wall), "worst_margin": None, "unit": ""})
    return rows


def _figure(res: Results, out: Path) -> dict:
    walls = [(k, v) for k, v in res.traces.items() if k.startswith("wall_")]
    if not walls:
        return {}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6), constrained_layout=True)
    for k, tr in sorted(walls, key=lambda kv: kv[1]["b"]):
        ax.semilogy(tr["t"], tr["energy"], lw=1, label=f"b = {tr['b']:g} N·s/m ({tr['b'] / 2.0:.2f} KT/2)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("KE + ½K_w x² [J]")
    ax.set_title("2000 N/m wall sampled every 2 ms on a 0.3 kg device: KT/2 = 2 N·s/m", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    fig.savefig(out / "p3_sampled_wall.png", dpi=100)
    plt.close(fig)
    return {"p3": "p3_sampled_wall.png"}


def _report(res: Results, files: dict) -> list[str]:
    if not res.rows.get("p3"):
        return []
    L = ["## 3. Colgate–Schenkel b > K T / 2", "",
         md_table(res.rows["p3"], ["scenario", "springs_checked", "warnings", "worst_spring", "worst_b", "worst_KT_2",
                                   "worst_margin"],
                  ["scenario", "springs", "warnings", "tightest spring", "b", "KT/2", "b − KT/2"]), ""]
    if res.rows.get("p3_wall"):
        L += ["A 2000 N/m wall sampled every 2 ms (an Operator unit, `colgate_wall.yaml`), device 0.3 kg:", "",
              md_table(res.rows["p3_wall"], ["b", "b_over_KT_2", "warned", "energy_growth_rate_per_s", "approx_rate_per_s",
                                             "energy_start_J", "energy_end_J"],
                       ["b", "b / (KT/2)", "warned", "energy rate /s", "−(b − KT/2)/M", "E start J", "E end J"]), ""]
    if "p3" in files:
        L += [f"![sampled wall]({files['p3']})", ""]
    return L


PROPERTY = Property(key="3", title="Colgate–Schenkel b > K T / 2", part="3 sampled data",
                    run=lambda ctx: prop3_sampled_data(ctx.results, ctx.work, ctx.full),
                    rows=_summary, figures=_figure, report=_report)
