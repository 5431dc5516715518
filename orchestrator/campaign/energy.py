"""The energy books of the operator side (docs/stability.md, "The energy books"), the
Hannaford–Ryu observer rebuilt from the recorded samples, and one passivity table row per run."""
from __future__ import annotations

import numpy as np

from telecosim.models.passivity_observer import observed_energy

from telecosim.orchestrator.campaign.cases import Case
from telecosim.orchestrator.campaign.common import TOL_J, rnd
from telecosim.orchestrator.campaign.case_runs import Run
from telecosim.orchestrator.post.stability_checks import parameter_vector


def energy_terms(run: Run, master="master", pspm="pspm") -> dict:
    """Every energy of the operator side at every recorded instant (docs/stability.md, property 4).

    W: the human's work ∫τ_h·ẋ_M dt (master, exact for the held τ_h); KE; S: the spring energy with
    the set-point *now* held by PSPM, ½‖x_M − ȳ‖²_K; E: PSPM reservoir; D: true damping loss
    (master, exact); Hv: PSPM's harvest Σ B Δx²/h. With H = KE + S + E:
      margin  = W + E₀ (E₀ = H(0))                    ≥ 0: the passivity bound;
      closure = H − H(0) − W + D − Hv                 = 0 up to rounding: the books of the two units agree;
      gap     = D − Hv                                ≥ 0: harvest never exceeds the true loss;
    so margin = H + gap: what the human may take back is what is stored plus what PSPM did not harvest.
    """
    t = run.data[:, 0]
    W, KE = run.get1(f"{master}.work_human"), run.get1(f"{master}.kinetic_energy")
    D = run.get1(f"{master}.energy_dissipated")
    x, ybar = run.get(f"{master}.x_M"), run.get(f"{pspm}.y_bar")
    K = np.array(parameter_vector(run.scenario.units[master], "K_M"))
    S = 0.5 * ((x - ybar) ** 2) @ K
    E, Hv = run.get1(f"{pspm}.reservoir_energy"), run.get1(f"{pspm}.energy_harvested")
    H = KE + S + E
    E0 = float(H[0])
    return {"t": t, "W": W, "KE": KE, "S": S, "E": E, "D": D, "Hv": Hv, "H": H, "E0": E0,
            "margin": W + E0, "closure": (H - H[0]) - W + D - Hv, "gap": D - Hv, "x": x}


def observer(run: Run, terms: dict, master="master", operator="operator") -> dict | None:
    """Hannaford–Ryu passivity observer from the recorded τ_h and v_M:
    E_obs(n) = ΔT Σ_{k<n} τ_h(k)·v_M(k) (ΔT the record interval, which must be the device step).
    Also the trapezoid variant ΔT Σ τ_h(k)·(v(k) + v(k+1))/2 and the work rebuilt exactly from the
    samples, Σ τ_h(k)·(x(k+1) − x(k)) (τ_h is held over each device step)."""
    sc = run.scenario
    if operator not in sc.units or abs(sc.record_every - sc.units[master].step) > 1e-12:
        return None
    tau, v, x = run.get(f"{operator}.tau_h"), run.get(f"{master}.v_M"), terms["x"]
    h = sc.record_every
    zero = np.zeros(1)
    rect = observed_energy(tau, v, h)
    trap = np.concatenate([zero, np.cumsum(np.sum(tau[:-1] * (v[:-1] + v[1:]), axis=1)) * h / 2])
    rebuilt = np.concatenate([zero, np.cumsum(np.sum(tau[:-1] * np.diff(x, axis=0), axis=1))])
    W = terms["W"]
    return {"E_obs": rect, "E_trap": trap, "rebuilt": rebuilt,
            "obs_error_J": float(np.max(np.abs(rect - W))), "trap_error_J": float(np.max(np.abs(trap - W))),
            "rebuilt_error_J": float(np.max(np.abs(rebuilt - W))),
            "obs_min_margin_J": float(np.min(rect + terms["E0"])),
            "obs_passive": bool(np.min(rect + terms["E0"]) >= -TOL_J),
            "trap_passive": bool(np.min(trap + terms["E0"]) >= -TOL_J)}


def passivity_row(case: Case, run: Run, pspm_enabled=True) -> tuple[dict, dict]:
    """Table row and plot traces of one passivity case."""
    row = {"kind": case.kind, "seed": case.seed, "name": case.name, **case.info, "label": case.label,
           "completed": run.summary["completed"], "error": run.summary.get("error") or "",
           "wall_s": rnd(run.wall_s, 2)}
    if not run.summary["completed"] or len(run.data) < 2:
        row.update(passed=False, min_margin_J=float("nan"))
        return row, {}
    e = energy_terms(run)
    k = int(np.argmin(e["margin"]))
    scale = max(1.0, e["E0"], float(np.max(np.abs(e["W"]))), float(np.max(e["D"])))
    peak = np.maximum.accumulate(e["margin"])
    top = float(peak[-1])
    # how much of the margin built up so far the human took back at worst (1: the bound was reached)
    tightness = float(np.max(peak - e["margin"]) / top) if top > 0 else 0.0
    row.update(E0_J=e["E0"], bound_J=-e["E0"], min_margin_J=float(e["margin"][k]), min_margin_time_s=float(e["t"][k]),
               tightness=tightness,
               final_work_J=float(e["W"][-1]), final_stored_J=float(e["H"][-1]),
               final_dissipated_J=float(e["D"][-1]), final_harvested_J=float(e["Hv"][-1]),
               final_gap_J=float(e["gap"][-1]), min_gap_J=float(np.min(e["gap"])),
               max_closure_J=float(np.max(np.abs(e["closure"]))), energy_scale_J=scale,
               min_reservoir_J=float(np.min(e["E"])))
    obs = observer(run, e)
    if obs:
        row.update({k2: v for k2, v in obs.items() if not isinstance(v, np.ndarray)})
        # the observer may only disagree with the exact check where the exact margin is within its error
        row["obs_consistent"] = bool(obs["obs_passive"] == (row["min_margin_J"] >= -TOL_J)
                                     or abs(row["min_margin_J"]) <= obs["obs_error_J"])
        row["rebuilt_ok"] = bool(obs["rebuilt_error_J"] <= TOL_J * scale)
    holds = row["min_margin_J"] >= -TOL_J
    sound = row["min_gap_J"] >= -TOL_J * scale and row["max_closure_J"] <= TOL_J * scale
    row.update(holds=holds, books_balance=sound, passed=holds and sound if pspm_enabled else holds)
    step = max(1, len(e["t"]) // 1500)
    traces = {key: e[key][::step] for key in ("t", "W", "H", "gap", "E")}
    traces.update(E0=e["E0"], label=case.label, name=case.name)
    if obs:
        traces["E_obs"] = obs["E_obs"][::step]
    return row, traces


def growth_rate(t, amplitude, t_from=0.0, window=0.5):
    """Exponential rate of the envelope (max per window) by a least-squares fit of its log."""
    edges = np.arange(t_from, t[-1] - window + 1e-9, window)
    env = np.array([amplitude[(t >= a) & (t < a + window)].max() for a in edges])
    ok = env > 0
    return float(np.polyfit(edges[ok] + window / 2, np.log(env[ok]), 1)[0])
