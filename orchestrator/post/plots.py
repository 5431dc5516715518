"""PNG plots of a run: the scenario's panels plus one overview per unit."""
from __future__ import annotations

import re
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from telecosim.orchestrator.post.analysis import column_block, passivity  # noqa: E402

_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


def _signal_groups(columns):
    """Column indices grouped by vector signal: 'unit.var' -> [indices]."""
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(columns[1:], start=1):
        m = _ELEMENT.match(c)
        groups.setdefault(m["base"] if m else c, []).append(i)
    return groups


def _lines(ax, columns, data, label):
    block = column_block(columns, data, label)
    names = [c for c in columns if c == label or c.startswith(label + "[")]
    for k in range(block.shape[1]):
        ax.plot(data[:, 0], block[:, k], lw=1.0, label=names[k].split(".", 1)[1])


def _passivity_panel(ax, columns, data, labels):
    result = passivity(columns, data, labels)
    t = data[:, 0]
    ax.plot(t, column_block(columns, data, labels[0])[:, 0], lw=1.2, label="∫ τ_h·ẋ_M dt (human work)")
    ax.axhline(result["bound_J"], color="r", ls="--", lw=1.0,
               label=f"bound −(KE₀+spring₀+E_L₀) = {result['bound_J']:.3g} J")
    ax.plot(t, column_block(columns, data, labels[3])[:, 0], lw=1.0, alpha=0.7,
            label=f"layer energy E_L ({labels[3]})")
    ax.set_ylabel("J")
    ax.set_title(f"min margin {result['min_margin_J']:.3g} J at t = {result['min_margin_time_s']:.2f} s", fontsize=9)


def _stack(panel, columns, data, path):
    """One subplot per signal, shared time axis (the paper's Fig. 7/8 layout)."""
    n = len(panel.signals)
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.9 * n + 0.7), sharex=True, squeeze=False, constrained_layout=True)
    for ax, port in zip(axes[:, 0], panel.signals):
        _lines(ax, columns, data, port.label)
        ax.set_ylabel(port.label, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=4, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(panel.title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _image_plane(panel, columns, data, path):
    """Trajectories of point features (x, y pairs of a signal) on the normalized image plane."""
    fig, ax = plt.subplots(figsize=(6, 4.8), constrained_layout=True)
    for port in panel.signals:
        block = column_block(columns, data, port.label)
        for k in range(0, block.shape[1] - 1, 2):
            line, = ax.plot(block[:, k], block[:, k + 1], lw=1.0, label=f"{port.label} point {k // 2 + 1}")
            ax.plot(block[0, k], block[0, k + 1], "o", color=line.get_color(), ms=4)
            ax.plot(block[-1, k], block[-1, k + 1], "s", color=line.get_color(), ms=4)
    ax.set_xlabel("x (normalized)")
    ax.set_ylabel("y (normalized, down)")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{panel.title} (o start, s end)", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scenario_plots(scenario, columns, data, out_dir: Path) -> list[Path]:
    files = []
    for panel in scenario.plots:
        if panel.kind in ("stack", "image_plane"):
            path = Path(out_dir) / panel.file
            (_stack if panel.kind == "stack" else _image_plane)(panel, columns, data, path)
            files.append(path)
            continue
        fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
        if panel.kind == "passivity":
            _passivity_panel(ax, columns, data, [p.label for p in panel.signals])
        else:
            for port in panel.signals:
                _lines(ax, columns, data, port.label)
        ax.set_xlabel("time [s]")
        fig.suptitle(panel.title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc="best")
        path = Path(out_dir) / panel.file
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


def unit_overviews(columns, data, out_dir: Path, max_panels: int = 12) -> list[Path]:
    """One figure per unit: a subplot per recorded vector signal."""
    by_unit: dict[str, list[str]] = {}
    for label in _signal_groups(columns):
        by_unit.setdefault(label.split(".", 1)[0], []).append(label)
    files = []
    for unit, labels in by_unit.items():
        labels = labels[:max_panels]
        fig, axes = plt.subplots(len(labels), 1, figsize=(9, 1.9 * len(labels) + 0.6), sharex=True,
                                 squeeze=False, constrained_layout=True)
        for ax, label in zip(axes[:, 0], labels):
            _lines(ax, columns, data, label)
            ax.set_ylabel(label.split(".", 1)[1], fontsize=8)
            ax.grid(alpha=0.3)
            if len(ax.get_lines()) > 1:
                ax.legend(fontsize=6, ncol=4, loc="upper right")
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{unit}: recorded signals")
        path = Path(out_dir) / f"unit_{re.sub(r'[^A-Za-z0-9_-]', '_', unit)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        files.append(path)
    return files


def camera_frames_sheet(run_dir: Path, folders, count: int = 4) -> list[Path]:
    """A few of the camera frames a Vision unit saved (``folders``/*.png), side by side."""
    frames = sorted(p for folder in folders for p in Path(folder).glob("*.png"))
    if not frames:
        return []
    picks = [frames[k] for k in sorted(set(np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int)))]
    fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 3.4), squeeze=False, constrained_layout=True)
    for ax, path in zip(axes[0], picks):
        image = plt.imread(path)
        ax.imshow(image)
        ax.set_title(f"t = {float(path.stem.split('_t')[-1]):.2f} s", fontsize=9)
        ax.axis("off")
    fig.suptitle("camera frames: detected markers and estimated body axes")
    out = Path(run_dir) / "camera_frames.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return [out]
