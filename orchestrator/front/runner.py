"""Loading a scenario and running it: the one path every front end takes.

The CLI, the sweep, the campaign, the export, the benchmarks and the tests all call
these functions; nothing else in the project imports the CLI module.

- ``load_scenario(source)``: parse a scenario file or an in-memory mapping, build the
  project FMUs it names when they are missing or stale, resolve it against them.
- ``run_in_memory(scenario)``: run it with a ``MemoryRecorder``; no files.
- ``run_to_folder(scenario, run_dir)``: the run folder a user gets from ``telecosim
  run`` — metadata written first (marked incomplete), the streamed recording
  (``signals.arrows``, or ``signals.csv`` with ``record_format="csv"``), the summary of
  the scenario's analyses, the plots, the metadata completed last.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from telecosim import paths
from telecosim.errors import BuildError
from telecosim.orchestrator.core import interrupts, execution as master
from telecosim.orchestrator.core.observers import Progress, RealtimePacer
from telecosim.orchestrator.core.recorder import (DEFAULT_FORMAT, METADATA_FILE, MemoryRecorder, Recorder,
                                                  base_metadata, write_json_atomic)
from telecosim.orchestrator.core.resolve import resolve_scenario
from telecosim.orchestrator.core.scenario import Scenario, parse_scenario

LOG_LINES_KEPT = 200


def load_scenario(source, build: bool = True, log=None, origin: Path | None = None) -> Scenario:
    """Parse (a path, a shipped scenario's name: :func:`telecosim.paths.scenario_file`, or a mapping with
    ``origin`` for its relative paths), build stale FMUs, resolve."""
    if isinstance(source, (str, Path)):
        source = paths.scenario_file(source)
    scenario = parse_scenario(source, origin)
    if build:
        build_project_units(scenario, log)
    return resolve_scenario(scenario)


def build_project_units(scenario: Scenario, log=None) -> None:
    """Build the project's FMUs that the scenario names, where missing or older than their sources."""
    from telecosim.fmus.builder import build_unit
    from telecosim.fmus.spec import project_spec
    for unit in scenario.units.values():
        if unit.project_unit:
            result = build_unit(project_spec(unit.project_unit), unit.fmu_path.parent)
            if result.rebuilt and log:
                log(f"built {result.path}")
    if scenario.native_loop:
        _build_native_loop(log)


def _build_native_loop(log=None) -> None:
    """The master's C loop where it is missing or stale (a fresh install): without it a run steps in Python."""
    from telecosim.orchestrator.core import native_loop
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


def scenario_warnings(scenario: Scenario) -> list[str]:
    """Checks that do not make a scenario invalid but that a user must hear about."""
    from telecosim.orchestrator.post.stability_checks import pspm_warnings, sampled_data_warnings
    return sampled_data_warnings(scenario) + pspm_warnings(scenario)


def _unit_folders(scenario: Scenario) -> list[Path]:
    return [Path(u.values[p]) for u in scenario.units.values() for p in u.run_folder_parameters if u.values.get(p)]


@dataclass
class MemoryRun:
    """A run's summary and its recorded signals, kept in memory."""

    scenario: Scenario
    summary: dict
    columns: list
    data: np.ndarray

    def get(self, label: str) -> np.ndarray:
        from telecosim.orchestrator.post.analysis import column_block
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
    recorder = MemoryRecorder(scenario)
    summary = master.run(in_run_folder(scenario, None), [recorder, *observers], log)
    return MemoryRun(scenario, summary, recorder.columns, recorder.data)


def run_to_folder(scenario: Scenario, run_dir: Path, command: list[str], *, log=None, progress=None,
                  realtime: bool = False, plots: bool = True, metadata: dict | None = None,
                  video: bool = False, video_note=None, video_progress: bool = False,
                  record_format: str = DEFAULT_FORMAT) -> dict:
    """Run into ``run_dir`` (which must exist); returns the metadata written to its metadata.json.

    ``log(unit, level, text)`` hears every unit message (the last 200 are kept in the
    metadata too); ``progress(ticks_done)`` is called about 200 times; with ``realtime``
    the run is paced to the wall clock and its deadline statistics are reported; ``metadata``
    adds entries of the caller's (e.g. the sweep's fingerprint of what ran); with ``video`` the run's
    animation is written after the plots (``telecosim.orchestrator.post.animation.video_for_run``: a failure there is a
    warning in the metadata, never a failed run; ``video_note(line)`` hears its one-line messages,
    ``video_progress`` shows a progress bar); ``record_format``: ``arrow`` or ``csv`` (orchestrator/core/recorder.py).
    """
    run_dir = Path(run_dir)
    meta = {**base_metadata(scenario, command, record_format), **(metadata or {})}
    meta_path = run_dir / METADATA_FILE
    write_json_atomic(meta_path, meta)
    log_lines = []

    def keep_log(unit, level, text):
        log_lines.append(f"[{unit}] {level}: {text}")
        if log is not None:
            log(unit, level, text)

    try:                # master.run handles a signal in the simulation itself; this one came before it
        recorder = Recorder.for_run(run_dir, scenario, realtime, record_format)
        observers = [recorder]
        if realtime:
            observers.append(RealtimePacer.for_scenario(scenario))
        if progress is not None:
            observers.append(Progress(progress, scenario.duration_ticks))
        summary = master.run(in_run_folder(scenario, run_dir), observers, keep_log)
    except KeyboardInterrupt as e:
        with interrupts.shielded():
            mark_interrupted(meta, e, ["simulation", *_stages(plots, video)])
            write_json_atomic(meta_path, meta)
        return meta
    summary["log"] = log_lines[-LOG_LINES_KEPT:]
    recorded = bool(recorder.rows_written and recorder.path.is_file())   # a failed write may have left no file
    return write_results(scenario, run_dir, meta, summary, recorded, plots=plots, video=video,
                         video_note=video_note, video_progress=video_progress)


def write_results(scenario: Scenario, run_dir: Path, meta: dict, summary: dict, recorded: bool, *,
                  plots: bool = True, video: bool = False, video_note=None, video_progress: bool = False) -> dict:
    """After the simulation: its ``summary`` into the metadata ``meta``, then (with a ``recorded`` recording) the
    analyses, the plots and the video, and metadata.json written complete — also when a signal (Ctrl-C,
    SIGTERM, SIGHUP) lands in any of them: then ``completed`` is false, the error names the stage and
    ``not_done`` the stages left (the command exits 1). Returns ``meta``."""
    meta_path = Path(run_dir) / METADATA_FILE
    stages = _stages(plots, video)
    try:
        meta.update(summary)
        if recorded:
            analyze_folder(scenario, run_dir, plots, into=meta, not_done=stages)
        else:
            meta["plots"] = []
            stages.clear()                      # nothing to analyze or show
        if "video" in stages:
            from telecosim.orchestrator.post.animation import video_for_run
            write_json_atomic(meta_path, meta)      # the video reads the metadata (which unit is which)
            entries = video_for_run(run_dir, progress=video_progress, note=video_note or (lambda line: None))
            if entries.get("warnings"):
                entries["warnings"] = meta.get("warnings", []) + entries["warnings"]
            meta.update(entries)
            _done(stages, "video")
        write_json_atomic(meta_path, meta)
    except KeyboardInterrupt as e:
        with interrupts.shielded():
            if "simulated_time_s" not in meta:  # the signal came before the run's summary was taken in
                meta.update(summary)
            mark_interrupted(meta, e, stages)
            write_json_atomic(meta_path, meta)
    return meta


STAGE_TEXT = {"simulation": "starting the simulation", "summary": "computing the summary",
              "plots": "writing the plots", "video": "writing the video"}


def _stages(plots: bool, video: bool) -> list[str]:
    return [s for s, wanted in (("summary", True), ("plots", plots), ("video", video)) if wanted]


def mark_interrupted(meta: dict, error: KeyboardInterrupt, not_done: list[str]) -> None:
    """A run's metadata after a signal while its results were written: incomplete, why and during which
    stage (after the run's own error, if it had one), and the stages not done (``not_done``)."""
    what = interrupts.reason(error) + (f" while {STAGE_TEXT[not_done[0]]}" if not_done else "")
    if meta.get("completed"):
        what += " (the simulation had completed)"
    meta.update(completed=False, error=f"{meta['error']}; then {what}" if meta.get("error") else what,
                not_done=list(not_done))


def analyze_folder(scenario: Scenario, run_dir: Path, plots: bool = True, into: dict | None = None,
                   not_done: list | None = None) -> dict:
    """The scenario's analyses of a run folder's signals, and its plots: {"summary", "plots"}, entered into
    ``into`` (the run's metadata) as each is done, "summary" and "plots" then taken off ``not_done``: what an
    interrupt leaves is known."""
    from telecosim.orchestrator.post import analysis
    from telecosim.orchestrator.post import plots as plotting
    from telecosim.orchestrator.core.recorder import load_signals
    out = {} if into is None else into
    not_done = [] if not_done is None else not_done
    columns, data = load_signals(run_dir)
    out["summary"] = analysis.summarize(scenario, columns, data)
    _done(not_done, "summary")
    files = []
    if plots:
        files = (plotting.scenario_plots(scenario, columns, data, run_dir)
                 + plotting.unit_overviews(columns, data, run_dir)
                 + plotting.camera_frames_sheet(run_dir, _unit_folders(in_run_folder(scenario, run_dir))))
    out["plots"] = [f.name for f in files]
    _done(not_done, "plots")
    return out


def _done(stages: list, stage: str) -> None:
    if stage in stages:
        stages.remove(stage)
