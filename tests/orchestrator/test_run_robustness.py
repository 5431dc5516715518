"""A run interrupted after its simulation, while its results are written (the summary, the plots, the video):
exit 1 as an interrupt, the recording kept, metadata.json complete and saying what was not done."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from processes import worker_processes_of

from telecosim.orchestrator.post.animation import ffmpeg_binary
from telecosim.orchestrator.core.recorder import load_signals

ROOT = Path(__file__).resolve().parents[2]

# The command as a user runs it, in a process whose chosen stage is slowed down (it says when it got there),
# so that the signal lands inside it. Everything else is the real run: FMUs, recording, plots, the encoder.
DRIVER = textwrap.dedent("""\
    import sys, time
    from pathlib import Path
    stage, marker, *command = sys.argv[1:]
    if stage == "plots":
        from telecosim.orchestrator.post import plots
        original = plots.unit_overviews
        def slowed(*args, **kwargs):
            Path(marker).touch()
            time.sleep(120)
            return original(*args, **kwargs)
        plots.unit_overviews = slowed
    else:
        from telecosim.orchestrator.post import animation
        original = animation._Frames.render
        def slowed(self):
            original(self)
            Path(marker).touch()
            time.sleep(1.0)
        animation._Frames.render = slowed
    from telecosim.orchestrator.front.cli import main
    sys.exit(main(command))
    """)


def start_run(scenario, run_dir):
    """`telecosim run` of ``scenario`` into ``run_dir`` in a session of its own (signals go to it alone)."""
    return subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.front.cli", "run", str(scenario), "--out",
                             str(run_dir), "--quiet", "--no-plots", "--no-video"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, encoding="utf-8", cwd=ROOT, start_new_session=True)


def wait_for_recording(proc, run_dir, timeout=240):
    """Until the run has recorded a while (its worker is busy), the run still alive."""
    deadline = time.monotonic() + timeout
    while not ((run_dir / "signals.arrows").is_file() and (run_dir / "signals.arrows").stat().st_size > 50_000):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run recorded nothing"
        time.sleep(0.1)


def interrupted_run(tmp_path, stage, env=None, options=()):
    """Run 2 s of experiment 1 to a folder (with ``options`` of ``telecosim run``); Ctrl-C (SIGINT to the
    process group, as a terminal sends it) once ``stage`` is reached. Returns (process, stderr, run folder,
    metadata)."""
    scenario = tmp_path / "short.yaml"
    split = "channels: {uplink: {delay: 0.002}, downlink: {delay: 0.003}}\n" if "--split" in options else ""
    scenario.write_text(f"extends: {ROOT / 'scenarios' / 'experiment1.yaml'}\nduration: 2.0\n{split}", encoding="utf-8")
    driver, marker, run_dir = tmp_path / "driver.py", tmp_path / "reached", tmp_path / "run"
    driver.write_text(DRIVER, encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(driver), stage, str(marker), "run", str(scenario), "--out",
                             str(run_dir), "--quiet", *options], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, cwd=ROOT, env={**os.environ, **(env or {})}, encoding="utf-8")
    deadline = time.monotonic() + 240
    while not marker.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"the run never reached its {stage}"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc, out + err, run_dir, json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))


def assert_interrupted(proc, err, run_dir, meta, stage_text, not_done):
    assert proc.returncode == 1, err
    assert "INCOMPLETE" in err and stage_text in err, err
    assert "Traceback" not in err and "animation failed" not in err, err
    assert meta["completed"] is False and not meta.get("warnings"), meta.get("warnings")
    assert meta["error"] == f"interrupted by the user (SIGINT) while {stage_text} (the simulation had completed)"
    assert meta["not_done"] == not_done
    assert meta["simulated_time_s"] == pytest.approx(2.0) and "channels" in meta, "the run's own entries are kept"
    assert meta["summary"]["passivity"]["holds"] is True, "the summary, taken before the plots, is kept"
    _, rows = load_signals(run_dir)
    assert len(rows) > 100 and rows[-1, 0] == pytest.approx(2.0), "the recording is whole"


def test_a_signal_while_the_plots_are_written_leaves_complete_metadata(tmp_path, project_fmus):
    proc, err, run_dir, meta = interrupted_run(tmp_path, "plots")
    assert_interrupted(proc, err, run_dir, meta, "writing the plots", ["plots", "video"])
    assert "plots" not in meta or meta["plots"] == []
    assert not list(run_dir.glob("animation.*"))


def test_a_signal_while_a_split_run_writes_its_plots_leaves_complete_metadata(tmp_path, project_fmus):
    """issue 24: the split coordinator wrote its plots outside runner.write_results: Ctrl-C there left the stub
    metadata.json (completed false, no summary, no not_done) and a traceback."""
    proc, err, run_dir, meta = interrupted_run(tmp_path, "plots", options=["--split"])
    assert_interrupted(proc, err, run_dir, meta, "writing the plots", ["plots"])
    assert meta["split"]["sides"] and meta["failed_side"] is None
    assert "plots" not in meta or meta["plots"] == []


def without_ffmpeg_on_the_path() -> dict:
    dirs = [d for d in os.environ.get("PATH", "").split(os.pathsep) if not (Path(d) / "ffmpeg").exists()]
    return {"PATH": os.pathsep.join(dirs)}


def _has_imageio_ffmpeg() -> bool:
    import importlib.util
    return importlib.util.find_spec("imageio_ffmpeg") is not None


ENCODERS = [pytest.param("gif", marks=pytest.mark.skipif(_has_imageio_ffmpeg(), reason="imageio-ffmpeg: always MP4")),
            pytest.param("mp4", marks=pytest.mark.skipif(ffmpeg_binary() is None, reason="no ffmpeg binary"))]


@pytest.mark.parametrize("encoder", ENCODERS)
def test_ctrl_c_at_the_video_stage_is_an_interrupt_not_a_failed_animation(tmp_path, project_fmus, encoder):
    """MP4: the terminal's SIGINT reaches ffmpeg too; it used to die first and the run said "the animation failed",
    exit 0. GIF: the run stopped with exit 1 but metadata.json said completed, a partial GIF left."""
    proc, err, run_dir, meta = interrupted_run(tmp_path, "video", without_ffmpeg_on_the_path() if encoder == "gif" else {})
    assert_interrupted(proc, err, run_dir, meta, "writing the video", ["video"])
    assert meta["plots"], "the plots were written before the video"
    assert "video" not in meta or meta["video"] is None
    assert not list(run_dir.glob("animation.*")), "the partial video is removed"
    left = [p for p in Path("/proc").iterdir() if p.name.isdigit() and str(run_dir).encode() in _cmdline(p)]
    assert not left, "no encoder left behind"


def _cmdline(proc_dir: Path) -> bytes:
    try:
        return (proc_dir / "cmdline").read_bytes()
    except OSError:
        return b""


@pytest.mark.parametrize("stage, target, not_done", [
    ("starting the simulation", "telecosim.orchestrator.front.runner.Recorder.for_run", ["simulation", "summary", "plots", "video"]),
    ("computing the summary", "telecosim.orchestrator.post.analysis.summarize", ["summary", "plots", "video"]),
    ("writing the plots", "telecosim.orchestrator.post.plots.scenario_plots", ["plots", "video"]),
    ("writing the video", "telecosim.orchestrator.post.run_folder.no_robot_side", ["video"]),   # its first question
])
def test_whatever_the_moment_of_the_signal_the_metadata_is_complete(tmp_path, project_fmus, monkeypatch, stage,
                                                                     target, not_done):
    """In process, the signal raised (as the handler does) from inside each stage of run_to_folder."""
    from telecosim.orchestrator.core import interrupts
    from telecosim.orchestrator.front.runner import load_scenario, run_to_folder

    def signalled(*args, **kwargs):
        raise interrupts.Interrupted(interrupts.HANDLED["SIGTERM"])
    monkeypatch.setattr(target, signalled)
    scenario = load_scenario({"extends": str(ROOT / "scenarios" / "haptic_loop.yaml"), "duration": 0.05},
                             origin=tmp_path / "short.yaml")
    meta = run_to_folder(scenario, tmp_path, ["test"], plots=True, video=True)
    written = json.loads((tmp_path / "metadata.json").read_text(encoding="utf-8"))
    assert written["error"] == meta["error"] and written["completed"] is False and written["not_done"] == not_done
    assert written["error"].startswith(f"terminated (SIGTERM) while {stage}")
    if stage != "starting the simulation":
        assert written["simulated_time_s"] == pytest.approx(0.05) and "channels" in written
        assert "(the simulation had completed)" in written["error"]


# -- a stalled Vision worker process: a bounded wait, then a clean failure naming the unit

STALL_TIMEOUT_S = 3.0




def test_a_stopped_vision_worker_fails_the_run_within_its_timeout(tmp_path, project_fmus):
    scenario = tmp_path / "long.yaml"
    scenario.write_text(f"extends: {ROOT / 'scenarios' / 'experiment1.yaml'}\nduration: 170.0\n"
                        f"units:\n  vision:\n    parameters: {{worker: 2, worker_timeout: {STALL_TIMEOUT_S}}}\n",
                        encoding="utf-8")
    run_dir = tmp_path / "run"
    proc = start_run(scenario, run_dir)
    try:
        wait_for_recording(proc, run_dir)
        (worker,) = worker_processes_of(proc.pid)
        os.kill(worker, signal.SIGSTOP)
        stopped = time.monotonic()
        out, err = proc.communicate(timeout=STALL_TIMEOUT_S + 60)
        waited = time.monotonic() - stopped
    finally:
        if proc.poll() is None:                        # the old code: it waits for the worker forever
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            for pid in worker_processes_of(proc.pid):
                os.kill(pid, signal.SIGKILL)
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err
    assert STALL_TIMEOUT_S <= waited < STALL_TIMEOUT_S + 30
    meta = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))
    assert meta["completed"] is False and meta["failed_unit"] == "vision"
    assert f"delivered nothing for {STALL_TIMEOUT_S:g} s" in meta["error"] and "stalled" in meta["error"]
    assert "unit 'vision'" in out + err
    _, rows = load_signals(run_dir)
    assert len(rows) > 10 and rows[-1, 0] == pytest.approx(meta["simulated_time_s"], abs=0.011), "the data is kept"
    assert not Path(f"/proc/{worker}").exists(), "the stalled worker was killed and reaped"


def test_the_metadata_records_the_base_texts_the_run_read_not_the_files_edited_since(tmp_path, project_fmus):
    """issue 24: scenario_bases re-read the bases when metadata.json was written, so an edit during start-up
    was recorded although the run (and the split sides, given the resolved scenario) ran the old text."""
    from telecosim.orchestrator.core.recorder import base_metadata
    from telecosim.orchestrator.front.runner import load_scenario
    base = tmp_path / "base.yaml"
    base.write_text(f"extends: {ROOT / 'scenarios' / 'experiment1.yaml'}\nduration: 2.0\n", encoding="utf-8")
    own = tmp_path / "short.yaml"
    own.write_text("extends: base.yaml\nseed: 3\n", encoding="utf-8")
    scenario = load_scenario(own, build=False)
    read = {f: Path(f).read_text(encoding="utf-8") for f in scenario.files}
    base.write_text(base.read_text(encoding="utf-8").replace("2.0", "5.0"), encoding="utf-8")
    own.write_text("extends: base.yaml\nseed: 4\n", encoding="utf-8")
    meta = base_metadata(scenario, ["run"])
    assert scenario.duration == 2.0 and scenario.seed == 3
    assert meta["scenario_text"] == read[own.resolve()]
    assert meta["scenario_bases"] == {str(f): t for f, t in read.items() if f != own.resolve()}
    assert "duration: 2.0" in meta["scenario_bases"][str(base.resolve())]


# -- a signal that lands while a Python unit steps: the interrupt, not that unit's failure

def test_a_sigterm_inside_a_python_units_step_is_the_interrupt_and_leaves_no_worker(tmp_path, project_fmus):
    """The Vision worker is stopped (SIGSTOP), so the run hangs inside the Vision unit's step, waiting for its
    frame; SIGTERM then lands in that step. issue 24: it was reported as "unit 'vision' failed ...
    Interrupted('terminated (SIGTERM)')", and the stopped worker outlived the run. Stepped by the Python loop
    (native_loop: false): in the native loop's stretch a signal is deferred to the stretch's end."""
    scenario = tmp_path / "long.yaml"
    scenario.write_text(f"extends: {ROOT / 'scenarios' / 'experiment1.yaml'}\nduration: 170.0\nnative_loop: false\n"
                        f"units:\n  vision:\n    parameters: {{worker: 2}}\n", encoding="utf-8")
    run_dir = tmp_path / "run"
    proc = start_run(scenario, run_dir)
    workers = set()
    try:
        wait_for_recording(proc, run_dir)
        workers = worker_processes_of(proc.pid)
        (worker,) = workers
        os.kill(worker, signal.SIGSTOP)
        time.sleep(1.0)                                # the run now waits in the Vision step for its frame
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
        left = [pid for pid in workers if Path(f"/proc/{pid}").exists()]   # at once: not reaped later by init
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for pid in workers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err and "unit 'vision'" not in out + err and "Interrupted(" not in err, err
    meta = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))
    assert meta["completed"] is False and meta["error"] == "terminated (SIGTERM)", meta["error"]
    assert meta["failed_unit"] is None and meta["failed_time"] is None
    _, rows = load_signals(run_dir)
    assert len(rows) > 10 and rows[-1, 0] == pytest.approx(meta["simulated_time_s"], abs=0.011), "the data is kept"
    assert not left, f"the run's worker process {left} outlived it"


def test_the_signal_noted_for_a_unit_failure_is_the_current_commands_only():
    """interrupts.signalled(): a signal raised inside handled() (what turns a unit's failure into the interrupt)
    is forgotten when the outermost handled() ends, so a later run in the same process blames its unit again."""
    from telecosim.orchestrator.core import interrupts
    with interrupts.handled():
        assert interrupts.signalled() is None
        with pytest.raises(interrupts.Interrupted):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        assert interrupts.signalled() == "terminated (SIGTERM)"
    assert interrupts.signalled() is None
