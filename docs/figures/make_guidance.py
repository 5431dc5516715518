"""The guidance figure of docs/experiments.md (Guidance): scenarios/variants/experiment1_guidance.yaml run in memory,
pushing λ3 (its script) and λ4 (the same script on axis 4), each with the hand that yields on the axes it does not
push (off_axis_scale 0.1, the scenario's) and with the stiff hand of the experiments (1): H, the pushed axis' and
the largest off-axis cue's device position, the push shaded. Prints each run's H peak and off-axis travel.

    python docs/figures/make_guidance.py       # writes docs/figures/guidance.png (four runs, about 15 s)
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory  # noqa: E402
from telecosim.orchestrator.post.analysis import column_block  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
GUIDANCE = ROOT / "scenarios" / "variants" / "experiment1_guidance.yaml"
HANDS = {"yielding hand (off_axis_scale 0.1)": 0.1, "stiff hand (off_axis_scale 1, the experiments')": 1.0}
PUSHES = {3: ("λ3 (down)", 3), 4: ("λ4 (sideways)", 2)}     # push axis -> name, 0-based off axis drawn


def run(push_axis, off_axis_scale):
    operator = {"parameters": {"off_axis_scale": off_axis_scale},
                "script": [{"t": 3.0, "axis": push_axis, "move": 0.03, "duration": 1.0}]}
    scenario = load_scenario({"extends": GUIDANCE.name, "units": {"operator": operator}},
                             origin=GUIDANCE.with_name("guidance_figure.yaml"))
    result = run_in_memory(scenario)
    block = lambda name: column_block(result.columns, result.data, name)
    return result.data[:, 0], block("cues.H")[:, 0], block("master.x_M"), block("operator.push_stage")[:, 0]


def main():
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for column, (push_axis, (name, off_axis)) in enumerate(PUSHES.items()):
        ax_H, ax_push, ax_off = axes[:, column]
        for (label, scale), style in zip(HANDS.items(), ("-", "--")):
            t, H, x_M, stage = run(push_axis, scale)
            pushing = np.isin(stage, (1, 2))
            print(f"{name}, {label}: H max {H.max():.4f} J, off-axis |x_M{off_axis + 1}| max "
                  f"{100 * np.abs(x_M[pushing, off_axis]).max():.2f} cm")
            ax_H.plot(t, H, style, color="black", label=label)
            ax_push.plot(t, 100 * x_M[:, push_axis - 1], style, color="tab:blue", label=label)
            ax_off.plot(t, 100 * x_M[:, off_axis], style, color="tab:orange", label=label)
        for ax in (ax_H, ax_push, ax_off):
            ax.axvspan(t[pushing][0], t[pushing][-1], color="tab:blue", alpha=0.07, lw=0)
        ax_H.set_title(f"timed push of {name}, 3 cm for 15 s (shaded)")
        ax_H.set_ylabel("H [J]")
        ax_push.set_ylabel(f"x_M{push_axis} [cm] (pushed)")
        ax_off.set_ylabel(f"x_M{off_axis + 1} [cm] (off axis)")
        ax_off.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=8, loc="center left")
    fig.suptitle("The off-axis cues steer the arm away from the limit when the hand yields to them", fontsize=11)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "figures" / "guidance.png", dpi=110)


if __name__ == "__main__":
    main()
