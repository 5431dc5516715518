"""Loading a scenario and running it in memory: what every front end (the CLI, the split run, the sweep, the
campaign, the export, the benchmarks and the tests) shares of the master core.

- ``load_scenario(source)``: parse a scenario file or an in-memory mapping, build the project FMUs it names when
  they are missing or stale (and the native loop, unless ``native_loop=False``), resolve it against them;
- ``load_variant(base, *overlays)``: a base file with overlays (variant files or mappings) merged on it in turn;
- ``run_in_memory(scenario)``: run it with a ``MemoryRecorder``; no files;
- ``build_project()``: build every unit and the master's native loop (the units' build knows nothing of the
  master above it).

A run into a folder, with its analyses and plots, is ``telecosim.orchestrator.front.runner.run_to_folder``.
Loading imports no part of the run (the master, the native loop, the FMU loader, the recorder): ``telecosim
validate`` loads a scenario and runs nothing.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from telecosim import paths
from telecosim.errors import BuildError
from telecosim.fmus.builder import DEFAULT_OUT, BuildResult, build_all, build_project_unit
from telecosim.orchestrator.core.resolve import resolve_scenario
from telecosim.orchestrator.core.scenario import Scenario, parse_scenario
from telecosim.orchestrator.core.yamlsource import Mapping, ScenarioError, load_yaml, merge, tree_from_data


def load_scenario(source, build: bool = True, log=None, origin: Path | None = None,
                  native_loop: bool = True) -> Scenario:
    """Parse (a path, a shipped scenario's name: :func:`telecosim.paths.scenario_file`, or a mapping with
    ``origin`` for its relative paths), build stale FMUs (and, with ``native_loop``, the master's C loop if the
    scenario steps in it), resolve."""
    if isinstance(source, (str, Path)):
        source = paths.scenario_file(source)
    scenario = parse_scenario(source, origin)
    if build:
        build_project_units(scenario, log, native_loop)
    return resolve_scenario(scenario)


def load_variant(base: Path, *overlays, log=None) -> Scenario:
    """The scenario file ``base`` with each overlay merged onto it in turn, as a file that ``extends:`` it would be
    (``!replace`` and ``Replace`` kept): an overlay is a file (a variant, such as those of
    scenarios/stability/layers/, naming no ``extends:``) or a mapping. Relative paths are the base's folder's."""
    base = Path(paths.scenario_file(base)).resolve()
    origin = base.with_name(f"{base.stem}+variant.yaml")
    tree = tree_from_data({}, origin)
    for overlay in overlays:
        layer = load_yaml(paths.scenario_file(overlay)) if isinstance(overlay, (str, Path)) \
            else tree_from_data(dict(overlay), origin)
        if not isinstance(layer, Mapping) or "extends" in layer:
            raise ScenarioError(origin, 0, "(overlay)", "a mapping of scenario fields without extends:", overlay)
        tree = merge(tree, layer)
    return load_scenario({**tree, "extends": str(base)}, log=log, origin=origin)


def build_project_units(scenario: Scenario, log=None, native_loop: bool = True) -> None:
    """Build the project's FMUs that the scenario names, where missing or older than their sources (a current
    one known by its stamp, no declaration parsed: ``build_project_unit``), and the native loop if asked."""
    for unit in scenario.units.values():
        if unit.project_unit:
            result = build_project_unit(unit.project_unit, unit.fmu_path.parent)
            if result.rebuilt and log:
                log(f"built {result.path}")
    if native_loop and scenario.native_loop:
        build_native_loop(log)


def build_native_loop(log=None) -> None:
    """The master's C loop where it is missing or stale (a fresh install): without it a run steps in Python."""
    from telecosim.orchestrator.core import native_loop   # lazy: the C loop and the FMU loader, a run's only
    if not isinstance(native_loop.load_library(), str):
        return
    try:
        library, rebuilt = native_loop.build()
    except BuildError as e:        # no C compiler: the run steps in Python and its summary says why
        if log:
            log(f"the native loop was not built: {e}")
        return
    if rebuilt and log:
        log(f"built {library}")


def build_project(out_dir: Path | None = None, names=None, force: bool = False, log=print) -> list[BuildResult]:
    """Build (incrementally) the named units, or every unit and the native loop; returns the units' results."""
    from telecosim.orchestrator.core import native_loop   # lazy: the C loop and the FMU loader, a run's only
    results = build_all(Path(out_dir) if out_dir else DEFAULT_OUT, names=names, force=force, log=log)
    if not names:
        library, rebuilt = native_loop.build(force=force)
        if log:
            log(f"{'built   ' if rebuilt else 'current '} {library}")
    return results


@dataclass
class MemoryRun:
    """A run's summary and its recorded signals, kept in memory."""

    scenario: Scenario
    summary: dict
    columns: list
    data: np.ndarray

    def get(self, label: str) -> np.ndarray:
        from telecosim.orchestrator.core.recorder import column_block   # lazy: the recorder is a run's
        return column_block(self.columns, self.data, label)


def in_run_folder(scenario: Scenario, run_dir: Path | None) -> Scenario:
    """The scenario with its units' folder parameters inside ``run_dir`` (None: "" — no files written)."""
    units = {}
    for name, unit in scenario.units.items():
        folders = {p: (str(Path(run_dir) / unit.values[p]) if run_dir is not None and unit.values.get(p) else "")
                   for p in unit.run_folder_parameters}
        units[name] = dataclasses.replace(unit, values={**unit.values, **folders}) if folders else unit
    return dataclasses.replace(scenario, units=units)


def run_in_memory(scenario: Scenario, log=None, observers=()) -> MemoryRun:
    """Run with an in-memory recorder (plus any other observers, after it); the units write no files."""
    from telecosim.orchestrator.core import execution   # lazy: the master, a run's only
    from telecosim.orchestrator.core.recorder import MemoryRecorder   # lazy: the recorder, a run's only
    recorder = MemoryRecorder(scenario)
    summary = execution.run(in_run_folder(scenario, None), [recorder, *observers], log)
    return MemoryRun(scenario, summary, recorder.columns, recorder.data)
