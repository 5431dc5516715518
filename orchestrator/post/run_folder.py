"""What a run leaves in its folder after the simulation: the summary of the scenario's analyses, the plots, the
video and the completed metadata.json, written stage by stage so that a signal in any stage leaves a folder that
says what is missing. Shared by the run of one process (``telecosim.orchestrator.front.runner.run_to_folder``)
and the split run (``telecosim.orchestrator.split.run.run_split_to_folder``)."""
from __future__ import annotations

from pathlib import Path

from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.loading import in_run_folder
from telecosim.orchestrator.core.recorder import METADATA_FILE, load_signals, write_json_atomic
from telecosim.orchestrator.core.scenario import Scenario
from telecosim.orchestrator.post import analysis
from telecosim.orchestrator.post.stability_checks import layer_warnings, sampled_data_warnings


# Parameters kept for the scenarios users already wrote, warned about at validate and run:
# (project unit, parameter) -> what to write instead.
DEPRECATED_PARAMETERS = {("Vision", "worker_thread"): "worker: 1 (a worker thread)"}


def scenario_warnings(scenario: Scenario) -> list[str]:
    """Checks that do not make a scenario invalid but that a user must hear about."""
    return sampled_data_warnings(scenario) + layer_warnings(scenario) + deprecation_warnings(scenario)


def deprecation_warnings(scenario: Scenario) -> list[str]:
    """A deprecated parameter the scenario sets: where, and what to write instead."""
    return [f"{unit.parameters.file_of(name) or scenario.path}:{unit.parameters.line_of(name)}: "
            f"units.{unit.name}.parameters.{name} is deprecated: write {instead}"
            for unit in scenario.units.values() for (kind, name), instead in DEPRECATED_PARAMETERS.items()
            if unit.project_unit == kind and name in (unit.parameters or {})]


def _unit_folders(scenario: Scenario) -> list[Path]:
    return [Path(u.values[p]) for u in scenario.units.values() for p in u.run_folder_parameters if u.values.get(p)]


def write_results(scenario: Scenario, run_dir: Path, meta: dict, summary: dict, recorded: bool, *,
                  plots: bool = True, video: bool = False, video_note=None, video_progress: bool = False) -> dict:
    """After the simulation: its ``summary`` into the metadata ``meta``, then (with a ``recorded`` recording) the
    analyses, the plots and the video, and metadata.json written complete — also when a signal (Ctrl-C,
    SIGTERM, SIGHUP) lands in any of them: then ``completed`` is false, the error names the stage and
    ``not_done`` the stages left (the command exits 1). Returns ``meta``."""
    meta_path = Path(run_dir) / METADATA_FILE
    not_done = stages(plots, video)
    try:
        meta.update(summary)
        if recorded:
            analyze_folder(scenario, run_dir, plots, into=meta, not_done=not_done)
        else:
            meta["plots"] = []
            not_done.clear()                      # nothing to analyze or show
        if "video" in not_done:
            write_json_atomic(meta_path, meta)      # the video reads the metadata (which unit is which)
            entries = _video(run_dir, meta, video_progress, video_note or (lambda line: None))
            if entries.get("warnings"):
                entries["warnings"] = meta.get("warnings", []) + entries["warnings"]
            meta.update(entries)
            _done(not_done, "video")
        write_json_atomic(meta_path, meta)
    except KeyboardInterrupt as e:
        with interrupts.shielded():
            if "simulated_time_s" not in meta:  # the signal came before the run's summary was taken in
                meta.update(summary)
            mark_interrupted(meta, e, not_done)
            write_json_atomic(meta_path, meta)
    return meta


ROBOT_UNIT = "SlaveCell"     # the FMU whose arms an animation draws (orchestrator/post/animation.py)


def unit_roles(meta: dict) -> dict[str, str]:
    """FMU name (``SlaveCell``, ...) -> the scenario's instance name, from ``metadata.json``'s ``fmus``."""
    roles = {}
    for name, info in meta.get("fmus", {}).items():
        roles.setdefault(Path(str(info.get("fmu", ""))).stem, name)
    return roles


def no_robot_side(meta: dict) -> str | None:
    """Why the run's metadata alone rules its animation out (no robot side), else None."""
    return None if ROBOT_UNIT in unit_roles(meta) else f"no robot side: no {ROBOT_UNIT} unit"


def video_skipped(reason: str, note) -> dict:
    """The metadata entries of a run not animated, ``note`` told why."""
    note(f"video: skipped ({reason})")
    return {"video": None, "video_skipped": reason}


def _video(run_dir: Path, meta: dict, progress: bool, note) -> dict:
    """The video's metadata entries; a run without a robot side is told so without the animation's machinery."""
    reason = no_robot_side(meta)
    if reason:
        return video_skipped(reason, note)
    # lazy: the video needs matplotlib's animation and the renderer, only for a run with a robot side
    from telecosim.orchestrator.post.animation import video_for_run
    return video_for_run(run_dir, progress=progress, note=note)


STAGE_TEXT = {"simulation": "starting the simulation", "summary": "computing the summary",
              "plots": "writing the plots", "video": "writing the video"}


def stages(plots: bool, video: bool) -> list[str]:
    """The stages after the simulation, in their order (the summary always; the plots and the video if asked)."""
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
    out = {} if into is None else into
    not_done = [] if not_done is None else not_done
    columns, data = load_signals(run_dir)
    out["summary"] = analysis.summarize(scenario, columns, data)
    _done(not_done, "summary")
    files = []
    if plots:
        from telecosim.orchestrator.post import plots as plotting   # lazy: matplotlib, only when plots are drawn
        files = (plotting.scenario_plots(scenario, columns, data, run_dir)
                 + plotting.unit_overviews(columns, data, run_dir)
                 + plotting.camera_frames_sheet(run_dir, _unit_folders(in_run_folder(scenario, run_dir))))
    out["plots"] = [f.name for f in files]
    _done(not_done, "plots")
    return out


def _done(not_done: list, stage: str) -> None:
    if stage in not_done:
        not_done.remove(stage)
