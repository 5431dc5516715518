"""Running a scenario into a run folder: the one path every front end takes (the CLI, the sweep, the benchmarks
and the tests; nothing else in the project imports the CLI module).

- ``run_to_folder(scenario, run_dir)``: the run folder a user gets from ``telecosim run`` — metadata written first
  (marked incomplete), the streamed recording (``signals.arrows``, or ``signals.csv`` with ``record_format="csv"``),
  the summary of the scenario's analyses, the plots, the metadata completed last.

The names of the library a script starts from are here too, each implemented once below: ``load_scenario`` and
``run_in_memory`` (orchestrator/core/loading.py: the master core's), ``analyze_folder``, ``write_results`` and
``scenario_warnings`` (orchestrator/post/run_folder.py: what is read from a run).
"""
from __future__ import annotations

from pathlib import Path

from telecosim.orchestrator.core import interrupts, execution as master
from telecosim.orchestrator.core.loading import (MemoryRun, build_project_units, in_run_folder,  # noqa: F401
                                                 load_scenario, run_in_memory)
from telecosim.orchestrator.core.observers import Progress, RealtimePacer
from telecosim.orchestrator.core.recorder import (DEFAULT_FORMAT, METADATA_FILE, Recorder, base_metadata,
                                                  write_json_atomic)
from telecosim.orchestrator.core.scenario import Scenario
from telecosim.orchestrator.post.run_folder import (analyze_folder, mark_interrupted, scenario_warnings,  # noqa: F401
                                                    stages, write_results)

LOG_LINES_KEPT = 200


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
            mark_interrupted(meta, e, ["simulation", *stages(plots, video)])
            write_json_atomic(meta_path, meta)
        return meta
    summary["log"] = log_lines[-LOG_LINES_KEPT:]
    recorded = bool(recorder.rows_written and recorder.path.is_file())   # a failed write may have left no file
    return write_results(scenario, run_dir, meta, summary, recorded, plots=plots, video=video,
                         video_note=video_note, video_progress=video_progress)
