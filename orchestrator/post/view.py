"""A run folder as a Rerun recording (``.rrd``), to scrub through a run in the Rerun viewer.

``export_run(run_dir)`` writes ``run_dir/recording.rrd`` with everything on one timeline, ``sim_time``
(the simulated time, a duration in seconds):

- ``world``: z up; ``world/table`` and ``world/object`` (boxes of :class:`telecosim.models.cell.CellConfig`);
- ``world/gripper_arm/<frame>`` and ``world/camera_arm/<frame>``: the world pose (``Transform3D``) of every
  URDF link frame of both arms at the recorded joint angles (Pinocchio FK, as in the animation), with
  axes, and ``world/<arm>/skeleton``: the polyline through them;
- ``world/camera``: the camera frame F_C with its ``Pinhole`` (the intrinsics); ``world/camera/image``: the
  camera frames the Vision unit saved (``frames/*.png``, detections drawn), at their times;
  ``world/camera/image/p`` and ``.../p_d``: the image-plane features p and their goal p_d, in pixels;
- ``world/gripper/s``, ``world/gripper/s_d``: the measured object direction and its goal, from the TCP;
  ``world/gripper/cues``: the force cues f as arrows at the TCP along the directions they act on
  (f1 along Z_G, the approach; f3 along X_G, f4 along Y_G; the roll cue f2 is a moment, a signal only);
- ``signals/<unit>/<variable>``: every recorded signal (a vector as several series), every sample.

The 3-D poses are logged every ``pose_every`` s (0.05 s by default) of the recorded samples; the signals at
every sample. ``rerun-sdk`` is an optional dependency (``pip install 'telecosim[view]'``): only this module
imports it. ``telecosim view RUN`` writes the recording and opens the viewer.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from telecosim.models.poses import quat_from_matrix
from telecosim.orchestrator.post.animation import CellGeometry, RunData, missing_for_animation

RECORDING_FILE = "recording.rrd"
TIMELINE = "sim_time"
INSTALL_HINT = "pip install 'telecosim[view]' (or: pip install rerun-sdk)"
_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
_FRAME_TIME = re.compile(r"_t(?P<t>\d+(?:\.\d+)?)$")


class RerunMissing(RuntimeError):
    """rerun-sdk is not installed."""


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise RerunMissing(f"rerun-sdk is not installed: {INSTALL_HINT}") from None
    return rr


def _signal_groups(columns) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(columns[1:], start=1):
        m = _ELEMENT.match(c)
        groups.setdefault(m["base"] if m else c, []).append(i)
    return groups


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_from_matrix(R)     # (w, x, y, z)
    return np.array([x, y, z, w])


def export_run(run_dir, out: Path | None = None, pose_every: float = 0.05) -> Path:
    """Write the Rerun recording of the run in ``run_dir`` (default ``run_dir/recording.rrd``); returns its path.

    Raises :class:`RerunMissing` without rerun-sdk. A run without a robot side (or without its joint angles)
    gets the signals only.
    """
    rr = _rerun()
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / RECORDING_FILE
    run = RunData(run_dir)
    rec = rr.RecordingStream("telecosim", recording_id=f"{run.meta.get('scenario_name', 'run')}:{run_dir.name}")
    t = run.t

    # --- every recorded signal, every sample
    times = rr.TimeColumn(TIMELINE, duration=t)
    for label, idx in _signal_groups(run.columns).items():
        unit, _, var = label.partition(".")
        block = run.data[:, idx]
        rec.send_columns(f"signals/{unit}/{var}", indexes=[times],
                         columns=rr.Scalars.columns(scalars=block if block.shape[1] > 1 else block[:, 0]))

    if missing_for_animation(run) is None:
        _export_cell(rr, rec, run, CellGeometry(), pose_every)
    rec.save(out)      # flushes what was sent into the file
    rec.flush()
    return out


def _export_cell(rr, rec, run, geo, pose_every: float) -> None:
    """The cell on the timeline: the static scene once, then every ``pose_every`` s the arms' links, the
    camera, the image-plane features, s, s_d and the cues. Kept as one function (about 85 lines): each
    block is a few rr.log calls on the same per-sample arrays, which a split would only pass around."""
    cfg = geo.config
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    table = cfg.T_world_table()
    rec.log("world/table", rr.Boxes3D(centers=[table[:3, 3]], half_sizes=[np.asarray(cfg.table_size) / 2],
                                      colors=[(140, 102, 64)], fill_mode="solid"), static=True)
    T_WO = cfg.T_world_object()
    p_WO = run.get("SlaveCell", "p_WO")
    if p_WO is not None:
        T_WO[:3, 3] = p_WO[0]
    rec.log("world/object", rr.Boxes3D(centers=[T_WO[:3, 3]], half_sizes=[[cfg.object_size / 2] * 3],
                                       quaternions=[_quat_xyzw(T_WO[:3, :3])], colors=[(230, 50, 25)],
                                       fill_mode="solid"), static=True)

    # samples for the 3-D content: one every pose_every s (and the last)
    t_all = run.t
    dt = float(np.median(np.diff(t_all))) if len(t_all) > 1 else pose_every
    stride = max(1, int(round(pose_every / dt)))
    ks = np.unique(np.append(np.arange(0, len(t_all), stride), len(t_all) - 1))
    t = t_all[ks]
    times = rr.TimeColumn(TIMELINE, duration=t)
    q_G, q_C = run.get("SlaveCell", "q_G")[ks], run.get("SlaveCell", "q_C")[ks]
    G = [geo.link_poses(geo.base_G, q, geo.CHAIN_G) for q in q_G]
    C = [geo.link_poses(geo.base_C, q, geo.CHAIN_C) for q in q_C]
    for arm, chain, poses, color in (("gripper_arm", geo.CHAIN_G, G, (74, 111, 165)),
                                     ("camera_arm", geo.CHAIN_C, C, (106, 143, 74))):
        for j, frame in enumerate(chain):
            entity = f"world/{arm}/{frame}"
            rec.log(entity, rr.TransformAxes3D(0.06 if j == len(chain) - 1 else 0.03), static=True)
            rec.send_columns(entity, indexes=[times], columns=rr.Transform3D.columns(
                translation=np.array([P[j][:3, 3] for P in poses]),
                quaternion=np.array([_quat_xyzw(P[j][:3, :3]) for P in poses])))
        strips = np.array([[T[:3, 3] for T in P] for P in poses])            # (n, links, 3)
        rec.send_columns(f"world/{arm}/skeleton", indexes=[times],
                         columns=rr.LineStrips3D.columns(strips=list(strips)))
        rec.log(f"world/{arm}/skeleton", rr.LineStrips3D.from_fields(colors=[color], radii=[0.012]), static=True)

    # the camera: its pose, intrinsics, saved images, features
    T_WC = [P[-1] for P in C]
    rec.send_columns("world/camera", indexes=[times], columns=rr.Transform3D.columns(
        translation=np.array([T[:3, 3] for T in T_WC]), quaternion=np.array([_quat_xyzw(T[:3, :3]) for T in T_WC])))
    cam = cfg.camera
    rec.log("world/camera/image", rr.Pinhole(image_from_camera=cam.K, resolution=[cam.width, cam.height],
                                             camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.3),
            static=True)
    for png in sorted(set(run.run_dir.glob("*/frame_*.png"))):     # the Vision unit's frames_dir
        m = _FRAME_TIME.search(png.stem)
        if m is None:
            continue
        rec.set_time(TIMELINE, duration=float(m["t"]))
        rec.log("world/camera/image", rr.EncodedImage(path=png))
    rec.reset_time()
    p = run.get("CameraController", "p")
    if p is not None:
        uv = np.array([cam.pixels_from_normalized(row.reshape(-1, 2)) for row in p[ks]])   # (n, 2, 2)
        rec.send_columns("world/camera/image/p", indexes=[times],
                         columns=rr.Points2D.columns(positions=uv.reshape(-1, 2)).partition([uv.shape[1]] * len(ks)))
        rec.log("world/camera/image/p", rr.Points2D.from_fields(colors=[(255, 191, 0)], radii=[4.0]), static=True)
    p_d = run.parameter("CameraController", "p_d", (np.nan,) * 4)
    if np.all(np.isfinite(p_d)):
        rec.log("world/camera/image/p_d", rr.Points2D(cam.pixels_from_normalized(p_d.reshape(-1, 2)),
                                                      colors=[(0, 229, 255)], radii=[6.0]), static=True)

    # s, s_d and the cues at the TCP
    T_WG = [P[-1] for P in G]
    tcp = np.array([T[:3, 3] for T in T_WG])
    R = np.array([T[:3, :3] for T in T_WG])
    d = run.get("GripperController", "d")
    length = d[ks, 0] if d is not None else np.full(len(ks), 0.3)
    s_d = run.parameter("GripperController", "s_d", (0.0, 0.0, 1.0))
    s_d = s_d / np.linalg.norm(s_d)
    rec.send_columns("world/gripper/s_d", indexes=[times], columns=rr.Arrows3D.columns(
        origins=tcp, vectors=np.einsum("nij,j->ni", R, s_d) * length[:, None]))
    rec.log("world/gripper/s_d", rr.Arrows3D.from_fields(colors=[(20, 20, 20)]), static=True)
    s = run.get("GripperController", "s")
    if s is not None:
        rec.send_columns("world/gripper/s", indexes=[times], columns=rr.Arrows3D.columns(
            origins=tcp, vectors=np.einsum("nij,nj->ni", R, s[ks]) * length[:, None]))
        rec.log("world/gripper/s", rr.Arrows3D.from_fields(colors=[(214, 39, 40)]), static=True)
    f = run.get("ForceCues", "f")
    if f is not None:
        scale = 0.02   # m per N
        axes = (2, 0, 1)          # f1: Z_G (approach), f3: X_G, f4: Y_G
        vec = np.stack([R[:, :, a] * (f[ks, i] * scale)[:, None] for i, a in zip((0, 2, 3), axes)], axis=1)
        rec.send_columns("world/gripper/cues", indexes=[times], columns=rr.Arrows3D.columns(
            origins=np.repeat(tcp, 3, axis=0), vectors=vec.reshape(-1, 3)).partition([3] * len(ks)))
        rec.log("world/gripper/cues", rr.Arrows3D.from_fields(colors=[(255, 127, 14)]), static=True)


def open_viewer(path: Path) -> bool:
    """Start the Rerun viewer on ``path`` in the background where one can be shown; False otherwise."""
    import os
    import subprocess
    import sys
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    try:
        subprocess.Popen([sys.executable, "-m", "rerun", str(path)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        return False
    return True
