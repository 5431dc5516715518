"""Property 1: PSPM passivity at the operator port, ∫τ_h·ẋ_M dt ≥ −E₀ at every recorded instant,
over seeded random haptic-only cases and short robot-cell cases, and the robot runs of the
delay × loss grid (whose robot-side numbers are property 6's). Each haptic case also runs with
PSPM off and with an over-harvesting PSPM: the mutations the check must catch (summarized with
property 2)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from telecosim.orchestrator.campaign.cases import grid_case, haptic_case, in_claim, robot_case
from telecosim.orchestrator.campaign.common import (GRID_DELAYS, GRID_DELAYS_BEYOND, GRID_LOSSES, QUICK_GRID, TOL_J,
                                                    say)
from telecosim.orchestrator.campaign.energy import passivity_row
from telecosim.orchestrator.campaign.properties.base import Context, Property
from telecosim.orchestrator.campaign.common import md_table, pyplot
from telecosim.orchestrator.campaign.results import Results
from telecosim.orchestrator.campaign.robot_properties import robot_row
from telecosim.orchestrator.campaign.case_runs import run_case

ROBOT_KEY = "6"    # selecting property 6 runs the grid here, with the random cases


def prop1_passivity(res: Results, work: Path, haptic_seeds, robot_seeds, grid, cases_dir: Path | None):
    """Property 1 (and 6 on the same robot runs): random cases with PSPM on; each haptic case
    also with PSPM off and with an over-harvesting PSPM (B_M 3× the device's) — the mutations the
    check must catch."""
    for i, seed in enumerate(haptic_seeds):
        _haptic(res, work, haptic_case(seed), f"{i + 1}/{len(haptic_seeds)}", cases_dir)
    robot_cases = [robot_case(s) for s in robot_seeds] + [grid_case(d, l) for d, l in grid]
    for i, case in enumerate(robot_cases):
        _robot(res, work, case, f"{i + 1}/{len(robot_cases)}", cases_dir)


def _haptic(res: Results, work: Path, case, count: str, cases_dir: Path | None):
    if cases_dir:
        case.write(cases_dir)
    run = run_case(case, work)
    row, tr = passivity_row(case, run)
    off_row, _ = passivity_row(case, run_case(case, work, {"units": {"pspm": {"parameters": {"enabled": False}}}},
                                              "_off"), pspm_enabled=False)
    b3 = [3.0 * b for b in [case.info["B_M"]] * 4]
    over_row, _ = passivity_row(case, run_case(case, work, {"units": {"pspm": {"parameters": {"B_M": b3}}}},
                                               "_overharvest"), pspm_enabled=False)
    row.update(pspm_off_min_margin_J=off_row.get("min_margin_J"), pspm_off_holds=off_row.get("holds"),
               overharvest_min_margin_J=over_row.get("min_margin_J"), overharvest_holds=over_row.get("holds"))
    res.add("p1", row)
    res.traces[case.name] = tr
    say(f"[1 haptic {count}] seed {case.seed}: margin {row['min_margin_J']:.3g} J "
        f"(bound {row.get('bound_J', float('nan')):.3g} J) {'ok' if row['passed'] else 'FAIL'}; "
        f"off {off_row.get('min_margin_J', float('nan')):.3g} J, over-harvest "
        f"{over_row.get('min_margin_J', float('nan')):.3g} J — {case.label} ({run.wall_s:.1f} s)")


def _robot(res: Results, work: Path, case, count: str, cases_dir: Path | None):
    if cases_dir:
        case.write(cases_dir)
    run = run_case(case, work)
    row, tr = passivity_row(case, run)
    row.update(robot_row(run))
    row["in_claim"] = in_claim(case)
    res.add("p1" if case.kind == "robot" else "grid", row)
    res.traces[case.name] = tr
    say(f"[1/6 {case.kind} {count}] {case.name}: margin {row['min_margin_J']:.3g} J "
        f"{'ok' if row['passed'] else 'FAIL'}; task max {row.get('task_angle_max_deg', float('nan')):.2f}°, "
        f"in view {row.get('both_in_view')}, limits {row.get('limits_respected')}, "
        f"robot {'ok' if row.get('robot_ok') else 'NOT OK'} — {case.label} ({run.wall_s:.1f} s)")


def _tightest_first(rows):
    """Violations first, then by the largest fraction of the margin taken back."""
    return sorted(rows, key=lambda r: (r["min_margin_J"] >= -TOL_J, -r.get("tightness", 0)))


def _summary(res: Results) -> list[dict]:
    p1, g = res.rows.get("p1", []), res.rows.get("grid", [])
    rows = []
    by_kind = [(kind, [r for r in p1 if r["kind"] == kind]) for kind in ("haptic", "robot")]
    for label, rs in by_kind + [("robot grid", g)]:
        if rs:
            rows.append({"property": f"1 PSPM passivity ({label})", "cases": len(rs),
                         "passed": sum(bool(r["passed"]) for r in rs),
                         "worst_margin": min(r["min_margin_J"] for r in rs), "unit": "J (≥ 0)"})
    hs = [r for r in p1 if r["kind"] == "haptic"]
    if not hs:
        return rows
    every = p1 + g
    rows.append({"property": "1 harvest ≤ true loss (all cases)", "cases": len(every),
                 "passed": sum(r.get("min_gap_J", -1) >= -TOL_J * r.get("energy_scale_J", 1) for r in every),
                 "worst_margin": min(r.get("min_gap_J", float("nan")) for r in every), "unit": "J (≥ 0)"})
    rows.append({"property": "1 energy closure (all cases)", "cases": len(every),
                 "passed": sum(r.get("max_closure_J", 1) <= TOL_J * r.get("energy_scale_J", 1) for r in every),
                 "worst_margin": -max(r.get("max_closure_J", float("nan")) for r in every), "unit": "−|residual| J"})
    rows.append({"property": "2 mutation PSPM off caught", "cases": len(hs),
                 "passed": sum(r.get("pspm_off_holds") is False for r in hs),
                 "worst_margin": min(r.get("pspm_off_min_margin_J", 0) for r in hs), "unit": "J (violations)"})
    rows.append({"property": "2 mutation over-harvest caught", "cases": len(hs),
                 "passed": sum(r.get("overharvest_holds") is False for r in hs),
                 "worst_margin": min(r.get("overharvest_min_margin_J", 0) for r in hs), "unit": "J (violations)"})
    return rows


def _figure_worst(res: Results, out: Path) -> dict:
    """Energy against the bound for the tightest haptic, robot and grid cases."""
    p1 = res.rows.get("p1", []) + res.rows.get("grid", [])

    def worst(kind, n):
        return _tightest_first([r for r in p1 if r["kind"] == kind and res.traces.get(r["name"])])[:n]

    sel = worst("haptic", 4) + worst("robot", 2) + worst("grid", 2)
    if not sel:
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(len(sel), 1, figsize=(9, 2.3 * len(sel)), constrained_layout=True, squeeze=False)
    for ax, r in zip(axes[:, 0], sel):
        tr = res.traces[r["name"]]
        ax.plot(tr["t"], tr["W"], lw=1.2, label="human work W = ∫τ_h·ẋ_M dt")
        ax.axhline(-tr["E0"], color="r", ls="--", lw=1, label=f"bound −E₀ = {-tr['E0']:.3g} J")
        ax.plot(tr["t"], tr["W"] + tr["E0"], lw=1, color="k", alpha=0.7, label="margin W + E₀ = stored + gap")
        ax.plot(tr["t"], tr["gap"], lw=1, color="g", alpha=0.7, label="harvest gap D − D_harv")
        if "E_obs" in tr:
            ax.plot(tr["t"], tr["E_obs"], lw=0.8, ls=":", color="m", label="observer E_obs")
        ax.set_title(f"{r['name']}: min margin {r['min_margin_J']:.3g} J, took back {100 * r.get('tightness', 0):.1f} % "
                     f"of the margin — {tr['label'][:100]}", fontsize=7)
        ax.set_ylabel("J")
        ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=5, fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    fig.savefig(out / "p1_worst_cases.png", dpi=100)
    plt.close(fig)
    return {"p1_worst": "p1_worst_cases.png"}


def _figure_margins(res: Results, out: Path) -> dict:
    """Margins of the haptic cases with PSPM on, off and over-harvesting, over delay × loss."""
    hs = [r for r in res.rows.get("p1", []) + res.rows.get("grid", []) if r["kind"] == "haptic" and r.get("completed")]
    if not hs:
        return {}
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    on = np.array([r["min_margin_J"] for r in hs])
    off = np.array([r.get("pspm_off_min_margin_J", np.nan) for r in hs], dtype=float)
    over = np.array([r.get("overharvest_min_margin_J", np.nan) for r in hs], dtype=float)
    delay = np.array([r["delay"] for r in hs])
    ax = axes[0]
    ax.scatter(delay, on, s=12, label="PSPM on", color="tab:blue")
    ax.scatter(delay, off, s=12, marker="x", label="PSPM off", color="tab:red")
    ax.scatter(delay, over, s=12, marker="+", label="PSPM over-harvesting (B×3)", color="tab:orange")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_xlabel("cue delay [s]")
    ax.set_ylabel("min over t of W + E₀ [J]")
    ax.set_title(f"{len(hs)} haptic cases: passivity margin (≥ 0 required)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = axes[1]
    loss = np.array([r["loss"] for r in hs])
    sc = ax.scatter(delay, loss, c=np.log10(np.maximum(on, 1e-12)), s=16, cmap="viridis")
    bad = off < -TOL_J
    ax.scatter(delay[bad], loss[bad], s=50, facecolors="none", edgecolors="r", label="PSPM off violates")
    fig.colorbar(sc, ax=ax, label="log10 margin, PSPM on [J]")
    ax.set_xlabel("cue delay [s]")
    ax.set_ylabel("stationary loss")
    ax.set_title("cases over delay × loss", fontsize=9)
    ax.legend(fontsize=7)
    fig.savefig(out / "p1_margins.png", dpi=100)
    plt.close(fig)
    return {"p1_margins": "p1_margins.png"}


def _report_tightest(p1) -> list[str]:
    L = []
    for kind in ("haptic", "robot"):
        rs = _tightest_first([r for r in p1 if r["kind"] == kind])
        if not rs:
            continue
        L += [f"### {kind} cases: {len(rs)}, {sum(bool(r['passed']) for r in rs)} passed — the 8 tightest", "",
              "`took back` = the largest fraction of the margin built up so far that the human recovered "
              "(1 = the bound was reached).", "",
              md_table(rs[:8], ["seed", "min_margin_J", "bound_J", "tightness", "min_gap_J", "max_closure_J",
                                "obs_error_J", "pspm_off_min_margin_J", "label"],
                       ["seed", "margin J", "bound J", "took back", "min gap J", "closure J", "observer err J",
                        "PSPM off J", "case"]), ""]
    return L


def _report_coverage(hs) -> list[str]:
    if not hs:
        return []
    cues = sorted({r["cue"] for r in hs})
    return ["Coverage of the haptic cases: delay "
            f"{min(r['delay'] for r in hs):.2f}–{max(r['delay'] for r in hs):.2f} s, "
            f"stationary loss up to {max(r['loss'] for r in hs):.0%}, "
            f"{sum(r['order'] == 'reorder' for r in hs)} with reordering, "
            f"{sum(r['jitter'] > 0 for r in hs)} with jitter, cues: " + ", ".join(
                f"{c} ({sum(r['cue'] == c for r in hs)})" for c in cues) + ".", "",
            f"Mutations: PSPM off violates the bound in {sum(r.get('pspm_off_holds') is False for r in hs)} of {len(hs)} "
            f"cases (worst {min(r.get('pspm_off_min_margin_J', 0) for r in hs):.3g} J); an over-harvesting PSPM in "
            f"{sum(r.get('overharvest_holds') is False for r in hs)} of {len(hs)} "
            f"(worst {min(r.get('overharvest_min_margin_J', 0) for r in hs):.3g} J).", ""]


class Passivity(Property):
    key = "1"
    title = "PSPM passivity at the operator port"
    part = "1+6 random cases and grid"

    def selected(self, keys) -> bool:
        return self.key in keys or ROBOT_KEY in keys

    def run(self, ctx: Context) -> None:
        grid = ([(d, l) for l in GRID_LOSSES for d in GRID_DELAYS + GRID_DELAYS_BEYOND] if ctx.full else QUICK_GRID)
        mine = self.key in ctx.keys
        prop1_passivity(ctx.results, ctx.work, ctx.seeds("haptic") if mine else [], ctx.seeds("robot") if mine else [],
                        grid if ROBOT_KEY in ctx.keys else [], ctx.cases_dir)

    def rows(self, res: Results) -> list[dict]:
        return _summary(res)

    def figures(self, res: Results, out: Path) -> dict:
        return {**_figure_worst(res, out), **_figure_margins(res, out)}

    def report(self, res: Results, files: dict) -> list[str]:
        p1 = res.rows.get("p1", [])
        if not p1:
            return []
        L = ["## 1. PSPM passivity at the operator port", "",
             "∫τ_h·ẋ_M dt ≥ −E₀ at every recorded instant (E₀ = KE(0) + ½‖x(0) − ȳ(0)‖²_K + E(0)); "
             "`margin` = min over t of W + E₀. `gap` = true damping loss − PSPM harvest (≥ 0), "
             "`closure` = the energy books of MasterDevice and PSPM (= 0 up to rounding). "
             "Each haptic case also runs with PSPM off and with PSPM harvesting 3× the device damping "
             "(mutations the check must catch).", ""]
        L += _report_tightest(p1) + _report_coverage([r for r in p1 if r["kind"] == "haptic"])
        if "p1_margins" in files:
            L += [f"![margins]({files['p1_margins']})", ""]
        if "p1_worst" in files:
            L += ["Energy against the bound for the tightest cases (violations first, then the largest fraction of "
                  "the margin taken back):", "",
                  f"![worst cases]({files['p1_worst']})", ""]
        return L


PROPERTY = Passivity()
