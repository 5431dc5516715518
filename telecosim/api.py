"""The Python API: load a scenario, run it, read a run; the same for a sweep (``docs/api.md``).

    import telecosim
    scenario = telecosim.load("experiment1", duration=12, **{"units.gripper.parameters.k_G": 4})
    run = telecosim.run(scenario)                      # in memory; telecosim.run(scenario, "out/") into a folder
    run.summary["shared_control"]["task_decay_rate"]   # the analyses the scenario asks for
    run.get("master.x_M")                              # (rows, 4) array; run.time is the time column
    telecosim.open_run("out/")                         # a finished run folder (Arrow or CSV recording)

Everything here wraps the one implementation the command line uses (the master core, the runner, the sweep);
the heavy modules are imported when a function is called, not with ``telecosim``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["load", "run", "open_run", "Run", "sweep", "Sweep"]


def load(source: str | Path | Mapping, *, origin: str | Path | None = None, **overrides: Any):
    """The resolved scenario of ``source`` with ``overrides`` applied; returns a ``Scenario``.

    ``source`` is a scenario file, the name of a shipped scenario (``"experiment1"``, ``"beyond/table_push"``) or a
    mapping in the scenario format (whose relative paths are taken relative to the folder of ``origin``, the file
    the mapping stands for; default: the current folder). ``overrides`` are fields by their dotted path
    (``duration=12``, ``**{"units.gripper.parameters.k_G": 4}``); they are merged over the scenario as its
    ``extends:`` merges a file over its base (a mapping value merges into the base's mapping). The FMUs it names
    are built where missing or stale. A bad scenario raises ``telecosim.errors.BadInput`` (a ``ValueError``)
    naming the file, the field and what was expected."""
    from telecosim import paths   # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.core.loading import load_scenario   # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.core.yamlsource import merge, tree_from_data   # lazy, as the others
    from telecosim.orchestrator.front.sweep import nested_override   # lazy: `import telecosim` loads nothing

    if not overrides:
        return load_scenario(source, origin=Path(origin) if origin else None)
    if isinstance(source, Mapping):   # merged as extends: merges (yamlsource.merge: !replace / Replace kept)
        base_origin = Path(origin) if origin else Path.cwd() / "scenario.yaml"
        tree = merge(tree_from_data(dict(source), base_origin), tree_from_data(nested_override(overrides), base_origin))
        return load_scenario(tree, origin=base_origin)
    path = paths.scenario_file(source).resolve()
    overlay = {"extends": str(path), **nested_override(overrides)}
    return load_scenario(overlay, origin=path.with_name(f"{path.stem}+overrides.yaml"))


@dataclass
class Run:
    """One run: what it recorded, its analyses and what the master reported.

    ``columns``: the recorded signals' names (``time`` first, vectors as ``name[1]`` …); ``data``: one row per
    sample; ``summary``: the scenario's analyses (``docs/scenarios.md``, *Summary analyses*); ``info``: the run's
    information (completed, error, failed_unit, timing, channel statistics …; for a run folder, its whole
    ``metadata.json``); ``folder``: the run folder, None for a run in memory."""

    columns: list[str]
    data: np.ndarray
    summary: dict
    info: dict
    folder: Path | None = None
    scenario: Any = field(default=None, repr=False)

    @property
    def completed(self) -> bool:
        """Whether the run reached its end (else ``info["error"]`` says why; the data up to then is kept)."""
        return bool(self.info.get("completed"))

    @property
    def time(self) -> np.ndarray:
        """The time of each row [s]."""
        return self.data[:, 0]

    def get(self, signal: str) -> np.ndarray:
        """The recorded values of ``signal`` (``"master.x_M"``: every element, (rows, n); ``"master.x_M[2]"`` or a
        scalar: (rows,)); a ``KeyError`` names the signals recorded."""
        from telecosim.orchestrator.core.recorder import column_block   # lazy: `import telecosim` loads nothing
        try:
            block = column_block(self.columns, self.data, signal)
        except (KeyError, ValueError) as e:
            known = sorted({c.split("[")[0] for c in self.columns[1:]})
            raise KeyError(f"{signal!r} is not recorded in this run; recorded: {', '.join(known)}") from e
        return block[:, 0] if signal in self.columns else block

    def to_pandas(self):
        """The recording as a ``pandas.DataFrame`` indexed by time (needs pandas: ``pip install 'telecosim[pandas]'``)."""
        try:
            import pandas as pd
        except ImportError as e:
            raise ImportError("Run.to_pandas needs pandas: pip install 'telecosim[pandas]'") from e
        return pd.DataFrame(self.data[:, 1:], index=pd.Index(self.data[:, 0], name="time"), columns=self.columns[1:])

    @property
    def figures(self) -> list[Path]:
        """The PNG figures of a run folder (plots, frames sheet, animation frame …); none for a run in memory."""
        return sorted(self.folder.glob("*.png")) if self.folder else []

    def plot(self, out: str | Path) -> list[Path]:
        """Write the scenario's plots (its ``plots:``) and one overview per unit into ``out``; returns the files."""
        # lazy: `import telecosim` loads nothing
        from telecosim.orchestrator.post.plots import scenario_plots, unit_overviews
        if self.scenario is None:
            raise ValueError("this run has no scenario to plot by (open_run of a folder: its figures are in .figures)")
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        return scenario_plots(self.scenario, self.columns, self.data, out) + unit_overviews(self.columns, self.data, out)


def run(scenario, out: str | Path | None = None, *, plots: bool = True, video: bool = False,
        format: str = "arrow") -> Run:
    """Run a scenario (from :func:`load`) to its end or to its first failure; returns its :class:`Run`.

    Without ``out`` the run is in memory (no file is written, the units' own files neither). With ``out``, a
    folder that must not exist or be empty, the run goes there as ``telecosim run --out`` writes it (the
    recording in ``format``, ``metadata.json``, the plots unless ``plots=False``, the animation with ``video``).
    A run that failed is returned too, with ``completed`` False."""
    from telecosim.orchestrator.core.loading import run_in_memory   # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.post.analysis import summarize   # lazy: `import telecosim` loads nothing
    if out is None:
        memory = run_in_memory(scenario)
        return Run(memory.columns, memory.data, summarize(scenario, memory.columns, memory.data), memory.summary,
                   None, scenario)
    from telecosim.orchestrator.core.recorder import new_run_dir   # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.front.runner import run_to_folder   # lazy: `import telecosim` loads nothing
    folder = new_run_dir(Path.cwd(), scenario.name, Path(out))
    run_to_folder(scenario, folder, ["telecosim.run"], plots=plots, video=video, record_format=format)
    result = open_run(folder)
    result.scenario = scenario
    return result


def open_run(folder: str | Path) -> Run:
    """A finished run folder (from ``telecosim run``, :func:`run` or a sweep) as a :class:`Run`; the recording
    in either format. A folder that is no run raises ``FileNotFoundError`` naming it."""
    # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.core.recorder import METADATA_FILE, load_signals
    folder = Path(folder)
    meta_path = folder / METADATA_FILE
    if not meta_path.is_file():
        raise FileNotFoundError(f"{folder}: not a run folder (no {METADATA_FILE})")
    info = json.loads(meta_path.read_text(encoding="utf-8"))
    columns, data = load_signals(folder)
    return Run(list(columns), data, info.get("summary", {}), info, folder)


@dataclass
class Sweep:
    """A sweep's runs: ``table`` has one row per run (its axis values, completed, error, the metrics of its
    summary and ``violates``, the bounds it violates, as ``summary.csv``); ``folder`` holds ``summary.csv``,
    ``report.md``, the figures and one folder per run, which :meth:`run` opens."""

    table: list[dict]
    folder: Path

    def run(self, index: int) -> Run:
        return open_run(self.folder / self.table[index]["folder"])


def sweep(path: str | Path, out: str | Path, *, workers: int = 1, log=None) -> Sweep:
    """Run the sweep file ``path`` into the folder ``out`` (resumable: runs done there are kept) on ``workers``
    local processes; returns its :class:`Sweep`. A bad sweep file raises ``BadInput`` before any run."""
    # lazy: `import telecosim` loads nothing
    from telecosim.orchestrator.front.sweep import parse_sweep, run_sweep, validate_base
    spec = parse_sweep(Path(path))
    validate_base(spec)
    from telecosim.orchestrator.post.sweep_report import metric_specs, unique_names, violations   # lazy, as above
    rows = run_sweep(spec, Path(out), workers=workers, log=log or (lambda *_: None))
    specs = unique_names(metric_specs(spec))
    return Sweep([{**row, "violates": violations(row, specs)} for row in rows], Path(out))
