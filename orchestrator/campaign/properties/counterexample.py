"""Property 2, the counter-example: with PSPM off the same loops generate energy — the shipped
haptic_loop_pspm_off.yaml and the delayed-position loop (y = x_M(t − 0.3 s), hand let go), whose
oscillation grows at the rate of the LTI loop's rightmost root; with PSPM on they do not."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.common import HAPTIC_SIGNALS, PROJECT, SCENARIOS, STABILITY, TOL_J, say
from telecosim.orchestrator.campaign.energy import energy_terms, growth_rate
from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.common import md_table, pyplot
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.case_runs import extend
from telecosim.orchestrator.post.stability_checks import parameter_vector


def prop2_counterexample(res: Results, work: Path):
    """PSPM off: the shipped haptic_loop_pspm_off.yaml and the delayed-position loop
    (scenarios/stability/delayed_position_pspm_*.yaml), each against PSPM on."""
    pairs = [("haptic_loop", SCENARIOS / "haptic_loop_pspm_off.yaml", SCENARIOS / "haptic_loop.yaml"),
             ("delayed_position", STABILITY / "delayed_position_pspm_off.yaml", STABILITY / "delayed_position_pspm_on.yaml")]
    for label, off, on in pairs:
        for enabled, path in ((False, off), (True, on)):
            sig = HAPTIC_SIGNALS if label == "haptic_loop" else None
            over = {"plots": []}
            if sig:
                over["record"] = {"every": 0.001, "signals": sig}
            name = f"cx_{label}_{'on' if enabled else 'off'}"
            run = extend(path, over, work, name)
            e = energy_terms(run)
            x = np.abs(e["x"]).max(axis=1)
            speed = np.abs(run.get("master.v_M")).max(axis=1)
            t = e["t"]
            row = {"loop": label, "pspm": "on" if enabled else "off", "scenario": str(path.relative_to(PROJECT)),
                   "E0_J": e["E0"], "min_margin_J": float(e["margin"].min()),
                   "min_margin_time_s": float(t[int(np.argmin(e["margin"]))]),
                   "first_violation_s": float(t[np.argmax(e["margin"] < -TOL_J)]) if np.any(e["margin"] < -TOL_J) else None,
                   "final_stored_J": float(e["H"][-1]), "max_abs_x_first_2s_m": float(x[t <= 2].max()),
                   "max_abs_x_last_2s_m": float(x[t >= t[-1] - 2].max()),
                   "min_reservoir_J": float(e["E"].min()), "max_closure_J": float(np.abs(e["closure"]).max()),
                   "energy_scale_J": float(max(1.0, np.abs(e["W"]).max(), np.abs(e["H"]).max(), e["D"].max())),
                   "holds": bool(e["margin"].min() >= -TOL_J)}
            if label == "delayed_position" and not enabled:
                row.update(growth_rate_per_s=growth_rate(t, speed, t_from=3.0))
                row.update(lti_growth_rate_per_s=delayed_position_growth_lti(run.scenario))
            res.add("p2", row)
            step = max(1, len(t) // 3000)
            res.traces[name] = {"t": t[::step], "margin": e["margin"][::step], "x": x[::step],
                                "E": e["E"][::step], "W": e["W"][::step], "E0": e["E0"]}
            say(f"[2] {label} PSPM {row['pspm']}: min margin {row['min_margin_J']:.4g} J "
                f"({'holds' if row['holds'] else 'VIOLATED'}), |x| {row['max_abs_x_first_2s_m']:.3g} -> "
                f"{row['max_abs_x_last_2s_m']:.3g} m"
                + (f", growth {row['growth_rate_per_s']:.3f}/s (LTI {row['lti_growth_rate_per_s']:.3f}/s)"
                   if "growth_rate_per_s" in row else ""))


def delayed_position_growth_lti(scenario, order=10):
    """Rightmost root of M s² + (B + s_l B_h) s + K + s_l K_h − K e^{−sT_eff} (hand let go,
    Padé delay): the growth rate of the oscillation in delayed_position_pspm_off.yaml."""
    import control as ct
    m, op = scenario.units["master"], scenario.units["operator"]
    M, B, K = (parameter_vector(m, n)[0] for n in ("M", "B_M", "K_M"))
    sl = float(op.values.get("letgo_scale", 0.01))
    Kh, Bh = parameter_vector(op, "K_h")[0], parameter_vector(op, "B_h")[0]
    T = scenario.channels["uplink"].delay + 0.5 * m.step
    num, den = ct.pade(T, order)
    poly = np.polysub(np.polymul([M, B + sl * Bh, K + sl * Kh], den), K * np.asarray(num, dtype=float))
    return float(np.max(np.roots(poly).real))


def _summary(res: Results) -> list[dict]:
    return [{"property": f"2 counter-example {r['loop']} PSPM {r['pspm']}", "cases": 1,
             "passed": int(r["holds"]), "worst_margin": r["min_margin_J"],
             "unit": "J (expected < 0)" if r["pspm"] == "off" else "J (≥ 0)"} for r in res.rows.get("p2", [])]


def _figure(res: Results, out: Path) -> dict:
    if not res.rows.get("p2"):
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), constrained_layout=True)
    for col, loop in enumerate(("haptic_loop", "delayed_position")):
        for en, color in (("off", "tab:red"), ("on", "tab:blue")):
            tr = res.traces.get(f"cx_{loop}_{en}")
            if not tr:
                continue
            axes[0, col].plot(tr["t"], tr["margin"], color=color, lw=1.2, label=f"PSPM {en}: W + E₀")
            axes[1, col].semilogy(tr["t"], np.maximum(tr["x"], 1e-6), color=color, lw=1, label=f"PSPM {en}: max |x_M|")
        axes[0, col].axhline(0, color="k", ls="--", lw=0.8, label="bound (margin 0)")
        if loop == "delayed_position":
            axes[0, col].set_yscale("symlog", linthresh=1e-2)
        axes[0, col].set_title(f"{loop}: passivity margin at the operator port", fontsize=9)
        axes[1, col].set_title(f"{loop}: device excursion", fontsize=9)
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        axes[1, col].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("J")
    axes[1, 0].set_ylabel("m")
    fig.savefig(out / "p2_counterexample.png", dpi=100)
    plt.close(fig)
    return {"p2": "p2_counterexample.png"}


def _report(res: Results, files: dict) -> list[str]:
    if not res.rows.get("p2"):
        return []
    L = ["## 2. Counter-example: PSPM off", "",
         md_table(res.rows["p2"], ["loop", "pspm", "min_margin_J", "first_violation_s", "max_abs_x_first_2s_m",
                                   "max_abs_x_last_2s_m", "growth_rate_per_s", "lti_growth_rate_per_s", "max_closure_J"],
                  ["loop", "PSPM", "min margin J", "first violation s", "max|x| 0–2 s", "max|x| last 2 s",
                   "growth /s", "LTI growth /s", "closure J"]), ""]
    if "p2" in files:
        L += [f"![counter-example]({files['p2']})", ""]
    return L


PROPERTY = Property(key="2", title="the counter-example: PSPM off generates energy", part="2 counter-example",
                    run=lambda ctx: prop2_counterexample(ctx.results, ctx.work),
                    rows=_summary, figures=_figure, report=_report)
