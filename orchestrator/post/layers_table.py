"""The passivity layers side by side, from the summary.csv of a layers sweep (scenarios/sweeps/layers_*.yaml):
per layer and energy check, how many runs hold the passivity bound, the worst margin, and how much of the cue
the device rendered (median and worst share, median error ratio). docs/stability.md ("Passivity layers
compared") holds the tables this prints; tests/stability/test_layers_compared.py checks they are what the
sweeps give.

    python -m telecosim.orchestrator.post.layers_table SWEEP_FOLDER [SWEEP_FOLDER ...] [--figure OUT.png]

The figure: per sweep, the worst margin over the losses against the delay axis and the median share of the cue
delivered, a line per layer and check.
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from telecosim.orchestrator.post.sweep_report import PASSIVITY_TOLERANCE_J

CHECK_AXIS = "units.layer.parameters.enabled"
HEADERS = ["layer", "energy check", "runs", "bound holds", "worst margin J", "cue delivered (median, worst)",
           "error ratio (median)"]


def rows_of(summary_csv: Path) -> list[dict]:
    with open(summary_csv, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def layer_rows(rows: list[dict]) -> list[list[str]]:
    """One table row per (variant, check), in the sweep's order."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["variant"], r[CHECK_AXIS]), []).append(r)
    out = []
    for (variant, check), runs in groups.items():
        margin = np.array([float(r["passivity.min_margin_J"]) for r in runs])
        share = np.array([float(r["transparency.cue_delivered_fraction"]) for r in runs])
        error = np.array([float(r["transparency.cue_error_ratio"]) for r in runs])
        holds = int(np.sum(margin >= -PASSIVITY_TOLERANCE_J))
        out.append([variant, "on" if check == "true" else "off", str(len(runs)), f"{holds} of {len(runs)}",
                    f"{margin.min():.3g}", f"{np.median(share):.3f}, {share.min():.3f}", f"{np.median(error):.3f}"])
    return out


def markdown(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def table(folder: Path) -> str:
    return markdown(layer_rows(rows_of(Path(folder) / "summary.csv")))


def delay_axis(rows: list[dict]) -> str:
    return next(k for k in rows[0] if k.endswith(".delay"))


def figure(folders: list[Path], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(folders), figsize=(5.2 * len(folders), 6.4), squeeze=False,
                             constrained_layout=True)
    for col, folder in enumerate(folders):
        rows = rows_of(Path(folder) / "summary.csv")
        axis = delay_axis(rows)
        groups: dict = {}
        for r in rows:
            groups.setdefault((r["variant"], r[CHECK_AXIS]), []).append(r)
        for (variant, check), runs in groups.items():
            delays = sorted({float(r[axis]) for r in runs})
            at = lambda d, key, how: how([float(r[key]) for r in runs if float(r[axis]) == d])
            style = dict(ls="-" if check == "true" else "--", marker="o" if check == "true" else "x",
                         label=f"{variant} check {'on' if check == 'true' else 'off'}")
            margin = [at(d, "passivity.min_margin_J", min) for d in delays]
            axes[0, col].plot(delays, np.sign(margin) * np.log10(1 + np.abs(margin) / PASSIVITY_TOLERANCE_J), **style)
            axes[1, col].plot(delays, [at(d, "transparency.cue_delivered_fraction", np.median) for d in delays], **style)
        axes[0, col].axhline(0, color="r", lw=0.8, ls=":")
        axes[0, col].set_title(f"{Path(folder).name}: worst margin over the losses", fontsize=9)
        axes[0, col].set_ylabel("sign · log10(1 + |margin| / 1e-9 J)")
        axes[1, col].set_title("median share of the cue delivered", fontsize=9)
        axes[1, col].set_xlabel(f"{axis} [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
        axes[0, col].legend(fontsize=7)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    args = list(argv if argv is not None else sys.argv[1:])
    out = None
    if "--figure" in args:
        k = args.index("--figure")
        out = Path(args[k + 1])
        del args[k:k + 2]
    for folder in args:
        print(f"{Path(folder).name}:\n\n{table(Path(folder))}\n")
    if out is not None:
        figure([Path(a) for a in args], out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
