"""Property 4: the Hannaford–Ryu passivity observer rebuilt from the recorded τ_h and v_M, against
the exact check, and the energy flows per port — on property 1's haptic cases (no run of its own)."""
from __future__ import annotations

from telecosim.orchestrator.campaign.properties.base import Property
from telecosim.orchestrator.campaign.common import md_table
from telecosim.orchestrator.campaign.results import Results


def _summary(res: Results) -> list[dict]:
    obs = [r for r in res.rows.get("p1", []) if r["kind"] == "haptic" and "obs_error_J" in r]
    if not obs:
        return []
    return [{"property": "4 work rebuilt from samples = device's", "cases": len(obs),
             "passed": sum(r["rebuilt_ok"] for r in obs),
             "worst_margin": max(r["rebuilt_error_J"] for r in obs), "unit": "J (max |Σ τ_h Δx − W|)"},
            {"property": "4 observer consistent with exact check", "cases": len(obs),
             "passed": sum(r["obs_consistent"] for r in obs),
             "worst_margin": max(r["obs_error_J"] for r in obs), "unit": "J (max |E_obs − W|)"},
            {"property": "4 observer verdict = exact verdict (info)", "cases": len(obs),
             "passed": sum(r["obs_passive"] == r["holds"] for r in obs), "worst_margin": None,
             "unit": "disagreements: |margin| < observer error"}]


def _report(res: Results) -> list[str]:
    hs = [r for r in res.rows.get("p1", []) if "obs_error_J" in r]
    if not hs:
        return []
    return ["## 4. Passivity observer and energy flows", "",
            f"Over {len(hs)} haptic cases (record = device step): max |E_obs − W| = "
            f"{max(r['obs_error_J'] for r in hs):.3g} J (rectangle rule), {max(r['trap_error_J'] for r in hs):.3g} J "
            f"(trapezoid); the work rebuilt from the samples Σ τ_h(k)·Δx(k) matches the device's to "
            f"{max(r['rebuilt_error_J'] for r in hs):.2g} J; the observer's verdict agrees with the exact check in "
            f"{sum(r['obs_passive'] == r['holds'] for r in hs)} of {len(hs)}. Energy flows at the end of the 6 cases "
            "with the largest human work (W = Δstored + gap, Δstored = ΔKE + ΔS + ΔE):", "",
            md_table(sorted(hs, key=lambda r: -abs(r["final_work_J"]))[:6],
                     ["seed", "final_work_J", "final_stored_J", "E0_J", "final_dissipated_J", "final_harvested_J",
                      "final_gap_J", "max_closure_J"],
                     ["seed", "W J", "stored J", "E₀ J", "device damping D J", "PSPM harvest J", "gap J", "closure J"]), ""]


PROPERTY = Property(key="4", title="passivity observer and energy flows",
                    comes_with="1",      # computed on property 1's haptic cases
                    rows=_summary, report=lambda res, files: _report(res))
