"""The animation of a run (issue 17): frame count and size, the arm seen moving, skips and failures that
never fail the run."""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.post import animation, run_folder
from telecosim.orchestrator.post.animation import AnimationSettings, AnimationSkipped, animate_run, video_for_run
from telecosim.orchestrator.front.cli import build_parser
from telecosim.orchestrator.core.recorder import load_signals, write_recording
from telecosim.orchestrator.front.runner import load_scenario, run_to_folder

ROOT = Path(__file__).resolve().parents[2]
DURATION = 2.0     # the gripper starts 15 deg off its goal: it turns visibly in the first seconds


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, project_fmus):
    """A 2 s run of experiment 1 with the video on (default settings)."""
    out = tmp_path_factory.mktemp("robot_run")
    scenario = load_scenario({"extends": str(ROOT / "scenarios" / "experiment1.yaml"), "duration": DURATION},
                             origin=out / "short.yaml")
    meta = run_to_folder(scenario, out, ["test"], video=True)
    assert meta["completed"], meta.get("error")
    return out, meta


def _haptic_run(tmp_path):
    scenario = load_scenario({"extends": str(ROOT / "scenarios" / "haptic_loop.yaml"), "duration": 0.2},
                             origin=tmp_path / "short.yaml")
    out = tmp_path / "haptic"
    out.mkdir()
    notes = []
    meta = run_to_folder(scenario, out, ["test"], plots=False, video=True, video_note=notes.append)
    return out, meta, notes


def _decode(path: Path, size) -> np.ndarray:
    """(n, h, w, 3) RGB frames of an MP4 (ffmpeg) or a GIF (Pillow)."""
    w, h = size
    if path.suffix == ".gif":
        from PIL import Image, ImageSequence
        with Image.open(path) as im:
            return np.array([np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)])
    raw = subprocess.run([animation.ffmpeg_binary(), "-v", "error", "-i", str(path), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], check=True, capture_output=True).stdout
    assert len(raw) % (w * h * 3) == 0, "decoded bytes are whole frames of the expected size"
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3)


def _tcp_pixels(run_dir: Path, settings: AnimationSettings):
    """Display (column, row from the top) of the gripper TCP in the 3-D view at the first and last sample."""
    from mpl_toolkits.mplot3d import proj3d
    run = animation.RunData(run_dir)
    frames = animation._Frames(run, settings, animation.CellGeometry())
    samples = animation.frame_samples(run.t, settings)
    out = []
    for k in (samples[0], samples[-1]):
        frames.update(int(k))
        frames.render()          # sets the 3-D projection
        tcp = frames.geo.arms(frames.q_G[k], frames.q_C[k])[0][-1][:3, 3]
        x, y, _ = proj3d.proj_transform(*tcp, frames.ax3.get_proj())
        col, row = frames.ax3.transData.transform((x, y))
        out.append((int(round(col)), int(round(settings.height - row))))
    animation.plt.close(frames.fig)
    return out


def test_the_demo_run_gets_a_video_with_its_metadata(robot_run):
    run_dir, meta = robot_run
    video = meta["video"]
    assert (run_dir / video["file"]).is_file() and video["size"] == [800, 450]
    assert video["frames"] == int(DURATION / (AnimationSettings().speed / AnimationSettings().fps)) + 1
    assert "warnings" not in meta
    assert json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))["video"] == video


@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_frame_count_size_and_the_arm_moving(robot_run, fmt, tmp_path):
    if fmt == "mp4" and animation.ffmpeg_binary() is None:
        pytest.skip("no ffmpeg binary")
    run_dir = tmp_path / "run"
    shutil.copytree(robot_run[0], run_dir, ignore=shutil.ignore_patterns("animation.*", "frames"))
    settings = AnimationSettings(fps=10, speed=1.0, width=640, height=360, format=fmt)
    info = animate_run(run_dir, settings, progress=False)
    assert info["file"] == f"animation.{fmt}"
    expected = int(round(DURATION * settings.fps / settings.speed)) + 1        # t = 0, 0.1, ..., 2.0
    assert info["frames"] == expected
    frames = _decode(run_dir / info["file"], (640, 360))
    assert frames.shape == (expected, 360, 640, 3)
    first, last = frames[0].astype(int), frames[-1].astype(int)
    # the gripper TCP moved in the 3-D view: the pictures differ around where it was and where it is
    (c0, r0), (c1, r1) = _tcp_pixels(run_dir, settings)
    assert abs(c0 - c1) + abs(r0 - r1) >= 3, "the TCP moves on screen in this run"
    for c, r in ((c0, r0), (c1, r1)):
        window = np.abs(last - first)[r - 3:r + 4, c - 3:c + 4].sum(axis=2)
        assert window.max() > 60, f"no change at the TCP's pixel ({c}, {r})"
    # ... while the table (static, drawn once in the background) stays the same in its middle
    grey = np.abs(last - first).sum(axis=2)
    assert grey.mean() < 30


def test_a_run_without_the_joint_angles_is_skipped_with_the_signal_named(robot_run, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    shutil.copy(robot_run[0] / "metadata.json", run_dir)
    header, data = load_signals(robot_run[0])
    keep = [i for i, c in enumerate(header) if not c.startswith("cell.q_C[")]
    write_recording(run_dir, [header[i] for i in keep], data[:, keep])
    with pytest.raises(AnimationSkipped, match=r"cell\.q_C"):
        animate_run(run_dir, progress=False)
    notes = []
    assert video_for_run(run_dir, progress=False, note=notes.append)["video_skipped"].startswith("signals not recorded")
    assert len(notes) == 1 and "cell.q_C" in notes[0] and not list(run_dir.glob("animation.*"))


def test_the_haptic_loop_skips_the_video_with_a_one_line_note(tmp_path):
    out, meta, notes = _haptic_run(tmp_path)
    assert meta["completed"] and meta["video"] is None
    assert meta["video_skipped"] == "no robot side: no SlaveCell unit"
    assert notes == ["video: skipped (no robot side: no SlaveCell unit)"]
    assert not list(out.glob("animation.*"))


def test_a_failing_animation_is_a_warning_and_the_run_still_succeeds(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("encoder exploded")
    monkeypatch.setattr(animation, "animate_run", broken)
    monkeypatch.setattr(run_folder, "no_robot_side", lambda meta: None)   # the animation asked, as with a robot side
    out, meta, notes = _haptic_run(tmp_path)
    assert meta["completed"] and meta["video"] is None
    assert meta["warnings"] == ["animation failed: RuntimeError: encoder exploded"]
    assert json.loads((out / "metadata.json").read_text(encoding="utf-8"))["warnings"] == meta["warnings"]
    assert len(notes) == 1 and notes[0].startswith("warning:")


def test_the_cli_has_no_video_and_view():
    p = build_parser()
    assert p.parse_args(["run", "s.yaml", "--no-video"]).no_video
    assert not p.parse_args(["run", "s.yaml"]).no_video
    args = p.parse_args(["view", "runs/x", "--no-open"])
    assert args.run == "runs/x" and args.no_open


def test_frame_samples_cover_the_run_at_the_video_rate():
    t = np.round(np.arange(0, 12.505, 0.01), 10)
    k = animation.frame_samples(t, AnimationSettings(fps=10, speed=4))
    assert t[k[0]] == 0 and t[k[-1]] == t[-1] and len(k) == 32          # 0, 0.4, ..., 12.4, then 12.5
    assert np.allclose(np.diff(t[k])[:-1], 0.4)


def test_save_frame_writes_the_video_frame_before_a_time(robot_run, tmp_path):
    from PIL import Image
    t = animation.save_frame(robot_run[0], 1.0, tmp_path / "still.png")
    assert t == pytest.approx(0.8)           # frames every 0.4 s by default
    with Image.open(tmp_path / "still.png") as im:
        assert im.size == (800, 450)
