"""docs/figures/beyond_visual_orbit.png from three run folders of scenarios/beyond/visual_orbit.yaml: the
scenario, its counterfactual (w_visual_quality 0) and the counterfactual with the camera objective
(null_objective 1). Columns: the visual term's w H (ForceCues.H_terms[4]), the cues f, the gripper markers
seen (and valid_G), the visual-quality index of the true poses (models/visual_quality.py).

    telecosim run scenarios/beyond/visual_orbit.yaml --out A --no-video
    (the same with cues.w_visual_quality: 0 -> B; and camera.null_objective: 1 -> C)
    .venv/bin/python docs/figures/make_beyond_visual_orbit.py A B C
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from telecosim.models.cost_terms import CellKinematics  # noqa: E402
from telecosim.models.visual_quality import VisualQualityTerm  # noqa: E402
from telecosim.orchestrator.core.recorder import load_signals  # noqa: E402


def load(run):
    columns, data = load_signals(Path(run))      # either recording format
    return {name: data[:, i] for i, name in enumerate(columns)}


def block(d, name, n):
    return np.column_stack([d[f"{name}[{i}]"] for i in range(1, n + 1)])


def index_of_true_poses(d, every=10):
    kin, term = CellKinematics(), VisualQualityTerm()
    q_G, q_C = block(d, "cell.q_G", 6), block(d, "cell.q_C", 6)
    rows = range(0, len(q_G), every)
    return d["time"][::every], np.array([term.evaluate(kin.configuration(q_G[i], q_C[i]))[0].H for i in rows])


def main(runs, out=Path(__file__).with_name("beyond_visual_orbit.png")):
    titles = ["visual cue (w = 2)", "no visual cue (w = 0)", "no cue, camera objective (null_objective 1)"]
    fig, axes = plt.subplots(4, len(runs), figsize=(5 * len(runs), 9), sharex=True, squeeze=False)
    for col, (run, title) in enumerate(zip(runs, titles)):
        d = load(run)
        t = d["time"]
        axes[0, col].set_title(title, fontsize=10)
        axes[0, col].plot(t, d["cues.H_terms[4]"], color="tab:red")
        axes[0, col].set_ylabel("w H_visual [J]")
        axes[1, col].plot(t, block(d, "cues.f", 4), lw=1)
        axes[1, col].legend([f"f{i}" for i in range(1, 5)], fontsize=7, loc="upper left")
        axes[1, col].set_ylabel("cues f [N]")
        axes[2, col].plot(t, d["vision.markers_G"], label="markers_G")
        axes[2, col].plot(t, d["vision.valid_G"], "--", label="valid_G")
        axes[2, col].set_ylim(-0.2, 2.4)
        axes[2, col].legend(fontsize=7, loc="lower left")
        axes[2, col].set_ylabel("gripper seen")
        ti, H = index_of_true_poses(d)
        axes[3, col].semilogy(ti, np.maximum(H, 1e-4))
        axes[3, col].set_ylabel("index H (true poses) [J]")
        axes[3, col].set_xlabel("time [s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.suptitle("Visual orbit (lambda_3 < 0, over the object): the visual-quality cue and the camera objective")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print(out)


if __name__ == "__main__":
    main(sys.argv[1:])
