"""The sensitivity map of docs/experiments.md (Sensitivity): runs, or resumes, scenarios/sweeps/sensitivity.yaml into
OUT on two local workers, evaluates experiment 1's claims in every run (orchestrator/post/claims.py) and writes
docs/figures/sensitivity.png (which claims hold where) and docs/figures/sensitivity.csv (the same map, which
tests/experiments/test_sensitivity.py compares with a fresh sweep).

    python docs/figures/make_sensitivity.py OUT
"""
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

import telecosim  # noqa: E402
from telecosim.orchestrator.post.claims import CLAIM_NAMES, sensitivity_map  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SWEEP = ROOT / "scenarios" / "sweeps" / "sensitivity.yaml"
FIGURES = ROOT / "docs" / "figures"
CHOSEN = {"q_th_deg": 30.0, "E_init_J": 0.5, "K_h_N_per_m": 300.0}
SHORT = {"pushes end on the cue": "pushes", "image error <= 0.01": "image", "PSPM attenuates": "PSPM",
         "passive": "passive"}


def write_csv(points, path):
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(points[0]))
        writer.writeheader()
        writer.writerows(points)


def draw(points, path):
    """One panel per hand stiffness; per (q_th, E(0)) cell a 2 x 2 block, one square per claim: green holds,
    red fails; the experiments' chosen point framed."""
    stiffnesses = sorted({p["K_h_N_per_m"] for p in points})
    angles = sorted({p["q_th_deg"] for p in points})
    budgets = sorted({p["E_init_J"] for p in points})
    fig, axes = plt.subplots(1, len(stiffnesses), figsize=(5.6 * len(stiffnesses), 6.2), squeeze=False)
    for ax, k_h in zip(axes[0], stiffnesses):
        for p in (p for p in points if p["K_h_N_per_m"] == k_h):
            x, y = angles.index(p["q_th_deg"]), budgets.index(p["E_init_J"])
            for n, name in enumerate(CLAIM_NAMES):
                dx, dy = (n % 2) * 0.45 - 0.45, (1 - n // 2) * 0.45 - 0.45
                ax.add_patch(Rectangle((x + dx + 0.02, y + dy + 0.02), 0.41, 0.41,
                                       color="tab:green" if p[name] else "tab:red"))
                ax.text(x + dx + 0.225, y + dy + 0.225, SHORT[name], ha="center", va="center", fontsize=8,
                        color="white")
            if all(p[k] == v for k, v in CHOSEN.items()):
                ax.add_patch(Rectangle((x - 0.47, y - 0.47), 0.94, 0.94, fill=False, lw=2.5, color="black"))
        ax.set_xlim(-0.5, len(angles) - 0.5)
        ax.set_ylim(-0.5, len(budgets) - 0.5)
        ax.set_xticks(range(len(angles)), [f"{a:g}°" for a in angles])
        ax.set_yticks(range(len(budgets)), [f"{b:g} J" for b in budgets])
        ax.set_xlabel("q_th (cue zone of H)")
        ax.set_ylabel("E(0) (PSPM's initial energy)")
        ax.set_title(f"hand stiffness K_h = {k_h:g} N/m")
    fig.suptitle("Experiment 1's claims over its tuned values (projected-corner vision): green holds, red fails;\n"
                 "framed: the values the experiments use", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(out):
    rows = telecosim.sweep(SWEEP, out, workers=2, log=print).table
    points = sensitivity_map(rows)
    write_csv(points, FIGURES / "sensitivity.csv")
    draw(points, FIGURES / "sensitivity.png")
    for p in points:
        print(p)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
