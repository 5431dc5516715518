"""An animation of a robot-side run: the cell in motion next to its camera image and its signals.

``animate_run(run_dir)`` reads a run folder (its recording, ``metadata.json``) and writes
``animation.mp4`` (``animation.gif`` where no ffmpeg binary is found; ``save_frame`` writes one frame as a
PNG) with, per video frame:

- a 3-D view of both Viper S850 arms, drawn through the origins of every URDF link frame at the recorded
  joint angles (Pinocchio forward kinematics of ``models/viper850.urdf`` through
  :class:`telecosim.models.kinematics.ArmKinematics`, placed on the bases of :class:`telecosim.models.cell.CellConfig`), the
  table and the object, the camera's viewing frustum, the gripper's measured object direction s and its
  goal s_d (both from the TCP, drawn in the world through the gripper's orientation);
- the camera image re-rendered from the recorded poses (:class:`telecosim.models.marker_detection.RenderedMarkerVision`,
  the renderer and detector of the Vision unit: markers, detections, estimated body axes), with the image
  features p (dots) and their goal p_d (rings) on it;
- the haptic device: per DOF its handle position x_M and the force cue f as an arrow;
- the main signals with a time cursor.

Which unit plays which role comes from the FMUs named in ``metadata.json`` (``SlaveCell``,
``GripperController``, ...), so instance names do not matter. The arms' joint angles (``q_G``, ``q_C`` of
the SlaveCell) are required: a run without them (the haptic loop alone, or a scenario that does not
record them) is skipped with a one-line reason (:class:`AnimationSkipped`). Everything else is drawn when
recorded and left out otherwise.

Cheap by default (:class:`AnimationSettings`): 800 x 450 pixels, 10 frames per second of video, one
frame every ``speed / fps`` s of simulated time (``speed`` = 4: the video runs 4x faster than the run).
MP4 (H.264) goes through matplotlib's ``FFMpegWriter`` with the first ffmpeg found on the PATH or in the
``imageio-ffmpeg`` package; without one, a GIF is written with Pillow (bigger and slower).
"""
from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from telecosim.models.poses import inverse
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.recorder import METADATA_FILE, load_signals
from telecosim.orchestrator.post.analysis import column_block
from telecosim.orchestrator.post.run_folder import no_robot_side, unit_roles, video_skipped

VIDEO_STEM = "animation"
_CELL_REQUIRED = ("q_G", "q_C")


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display), imported when a frame is first drawn: not with this
    module, whose first question (``missing_for_animation``) needs none of it, and which a run without a robot
    side asks only that (matplotlib and pyplot cost ~0.4 s of a process's start)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def __getattr__(name):          # ``animation.plt``, as when pyplot was imported with the module (PEP 562)
    if name == "plt":
        return pyplot()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class AnimationSkipped(Exception):
    """The run cannot be animated (no robot side, a needed signal not recorded); the message says why."""


@dataclass(frozen=True)
class AnimationSettings:
    fps: float = 10.0
    """Video frames per second."""
    speed: float = 4.0
    """Simulated seconds per video second (one frame every speed / fps simulated seconds)."""
    width: int = 800
    height: int = 450
    camera_image: bool = True
    """Re-render the camera image (~5 ms a frame); False leaves the inset out."""
    format: str = "auto"
    """'auto' (MP4 if an ffmpeg binary is found, else GIF), 'mp4' or 'gif'."""


def ffmpeg_binary() -> str | None:
    """An ffmpeg executable: on the PATH, else the one shipped by the ``imageio-ffmpeg`` package, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:   # not installed, or no binary for this platform
        return None


# ------------------------------------------------------------------------------------- the run's data


def unit_parameters(meta: dict, name: str) -> dict:
    """The parameters the scenario gives unit ``name``: its own text's, then those of the scenarios it
    extends (``scenario_bases``) for names it does not set; {} if none or unreadable."""
    import yaml
    texts = [meta.get("scenario_text") or ""] + list((meta.get("scenario_bases") or {}).values())
    out: dict = {}
    for text in texts:
        try:
            raw = yaml.safe_load(text) or {}
            found = (raw.get("units") or {}).get(name, {}).get("parameters") or {}
        except Exception:      # a tag of the scenario language (e.g. !replace) or a malformed text
            found = {}
        for key, value in dict(found).items():
            out.setdefault(key, value)
    return out


class RunData:
    """The recorded signals of a run folder, by label; ``get`` gives None for a signal not recorded."""

    def __init__(self, run_dir: Path, columns=None, data=None):
        self.run_dir = Path(run_dir)
        meta_path = self.run_dir / METADATA_FILE
        self.meta = json.loads(meta_path.read_text(encoding="utf-8")) if meta_path.exists() else {}
        if columns is None:
            columns, data = load_signals(self.run_dir)
        self.columns, self.data = list(columns), np.asarray(data, dtype=float)
        self.t = self.data[:, 0]
        self.roles = unit_roles(self.meta)

    def label(self, role: str, var: str) -> str | None:
        unit = self.roles.get(role)
        return f"{unit}.{var}" if unit else None

    def get(self, role: str, var: str) -> np.ndarray | None:
        label = self.label(role, var)
        if label is None:
            return None
        try:
            return column_block(self.columns, self.data, label)
        except KeyError:
            return None

    def parameter(self, role: str, name: str, default):
        unit = self.roles.get(role)
        value = unit_parameters(self.meta, unit).get(name) if unit else None
        return np.asarray(default if value is None else value, dtype=float)


def missing_for_animation(run: RunData) -> str | None:
    """Why ``run`` cannot be animated, or None."""
    reason = no_robot_side(run.meta)
    if reason:
        return reason
    missing = [run.label("SlaveCell", v) for v in _CELL_REQUIRED if run.get("SlaveCell", v) is None]
    if missing:
        return "signals not recorded: " + ", ".join(missing) + " (add them to the scenario's record list)"
    if len(run.t) < 2:
        return "fewer than two recorded samples"
    return None


# ----------------------------------------------------------------------------------------- geometry


class CellGeometry:
    """World-frame link origins of both arms at given joint angles (Pinocchio FK of the URDF)."""

    CHAIN_G = ("base_link", "link1", "link2", "link3", "link4", "link5", "link6", "flange", "tool_changer",
               "gripper_tcp")
    CHAIN_C = CHAIN_G[:-1] + ("camera_optical",)

    def __init__(self, config=None):
        # lazy: Pinocchio (~150 ms) only when there is a cell to draw (a run without one: missing_for_animation)
        from telecosim.models.cell import CellConfig
        from telecosim.models.kinematics import ArmKinematics
        self.config = cfg = config if config is not None else CellConfig()
        frames = tuple(dict.fromkeys(self.CHAIN_G + self.CHAIN_C))
        self.kin = ArmKinematics(cfg.urdf_path, frames)
        self.base_G, self.base_C = cfg.T_world_gripper_base(), cfg.T_world_camera_base()

    def link_poses(self, base: np.ndarray, q, chain) -> list[np.ndarray]:
        """World 4x4 poses of the frames of ``chain`` at joint angles q."""
        out = []
        for frame in chain:
            R, p = self.kin.placement(q, frame)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, p
            out.append(base @ T)
        return out

    def arms(self, q_G, q_C):
        """(gripper poses, camera poses) along ``CHAIN_G`` / ``CHAIN_C``; the last is F_G / F_C."""
        return self.link_poses(self.base_G, q_G, self.CHAIN_G), self.link_poses(self.base_C, q_C, self.CHAIN_C)

    def frustum(self, T_WC: np.ndarray, depth: float) -> np.ndarray:
        """(N, 3) polyline of the viewing frustum to ``depth`` m (NaN rows break the line)."""
        cam = self.config.camera
        w, h = cam.width - 0.5, cam.height - 0.5
        corners = [cam.back_project(u, v, depth) for u, v in ((-0.5, -0.5), (w, -0.5), (w, h), (-0.5, h))]
        C = T_WC[:3, 3]
        P = [T_WC[:3, :3] @ c + C for c in corners]
        nan = np.full(3, np.nan)
        pts = [P[0], P[1], P[2], P[3], P[0], nan]
        for p in P:
            pts += [C, p, nan]
        return np.array(pts)


def box_faces(T: np.ndarray, size) -> list[np.ndarray]:
    """The 6 faces (4 world corners each) of a box of ``size`` centred at pose T."""
    hx, hy, hz = np.asarray(size, dtype=float) / 2
    c = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    w = c @ T[:3, :3].T + T[:3, 3]
    idx = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
    return [w[list(f)] for f in idx]


# ----------------------------------------------------------------------------------------- drawing

# a parallel gripper sketched in F_G: two fingers 6 cm apart ending at the TCP, on a 4 cm palm
_FINGERS = np.array([[0, -0.03, 0], [0, -0.03, -0.06], [0, 0.03, -0.06], [0, 0.03, 0], [np.nan] * 3,
                     [0, 0, -0.06], [0, 0, -0.10]])


class _Frames:
    """The figure and its artists; ``update(k)`` moves them to sample k."""

    def __init__(self, run: RunData, settings: AnimationSettings, geometry: CellGeometry):
        self.run, self.s, self.geo = run, settings, geometry
        cfg = geometry.config
        self.q_G, self.q_C = run.get("SlaveCell", "q_G"), run.get("SlaveCell", "q_C")
        self.s_meas = run.get("GripperController", "s")
        self.d = run.get("GripperController", "d")
        self.s_d = run.parameter("GripperController", "s_d", (0.0, 0.0, 1.0))
        self.f = run.get("ForceCues", "f")
        self.x_M = run.get("MasterDevice", "x_M")
        self.p = run.get("CameraController", "p")
        self.p_d = run.parameter("CameraController", "p_d", (np.nan,) * 4)
        p_WO = run.get("SlaveCell", "p_WO")
        self.T_WO = cfg.T_world_object()
        if p_WO is not None:
            self.T_WO[:3, 3] = p_WO[0]
        dpi = 100
        self.animated = []       # drawn every frame over the background (blitting); the rest is drawn once
        self.fig = fig = pyplot().figure(figsize=(settings.width / dpi, settings.height / dpi), dpi=dpi)
        fig.patch.set_facecolor("white")
        self._scene(fig.add_axes((-0.04, -0.05, 0.58, 1.08), projection="3d"))
        self.ax_img = None
        if settings.camera_image:
            self._camera_inset(fig.add_axes((0.525, 0.51, 0.28, 0.45)))
        self._device(fig.add_axes((0.83, 0.53, 0.16, 0.41)))
        self._signals(fig, (0.60, 0.07, 0.385, 0.40))
        self.title = fig.text(0.01, 0.97, "", fontsize=9, va="top", animated=True)
        self.animated.append(self.title)
        self.background = None

    # --- panels
    def _scene(self, ax):
        self.ax3 = ax
        ax.set_proj_type("persp", focal_length=0.6)
        ax.view_init(elev=24, azim=-58)
        lim = ((-0.35, 1.35), (-0.55, 1.65), (0.0, 1.3))
        ax.set_xlim(*lim[0])
        ax.set_ylim(*lim[1])
        ax.set_zlim(*lim[2])
        ax.set_box_aspect([b - a for a, b in lim], zoom=1.0)
        ax.tick_params(labelsize=5, pad=-2)
        ax.set_zticks([0.0, 0.5, 1.0])
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.pane.set_alpha(0.15)
        cfg = self.geo.config
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection   # matplotlib's 3-D patches: with pyplot, when drawn
        ax.add_collection3d(Poly3DCollection(box_faces(cfg.T_world_table(), cfg.table_size), facecolor=(0.75, 0.6, 0.45, 0.5),
                                             edgecolor=(0.4, 0.3, 0.2, 0.6), lw=0.4))
        ax.add_collection3d(Poly3DCollection(box_faces(self.T_WO, (cfg.object_size,) * 3), facecolor=(0.9, 0.2, 0.1, 0.9),
                                             edgecolor="k", lw=0.3))
        kw = dict(lw=3.0, marker="o", ms=3, solid_capstyle="round", animated=True)
        self.arm_G, = ax.plot([], [], [], color="#4a6fa5", label="gripper arm", **kw)
        self.arm_C, = ax.plot([], [], [], color="#6a8f4a", label="camera arm", **kw)
        self.fr, = ax.plot([], [], [], color="#6a8f4a", lw=0.7, alpha=0.8, label="camera frustum", animated=True)
        self.line_s, = ax.plot([], [], [], color="#d62728", lw=1.6, label="s (object direction)", animated=True)
        self.line_sd, = ax.plot([], [], [], color="k", lw=1.0, ls="--", label="s_d (goal of s)", animated=True)
        self.fingers, = ax.plot([], [], [], color="#2b4468", lw=1.6, animated=True)
        ax.legend(loc="upper left", fontsize=6, frameon=False, bbox_to_anchor=(0.04, 0.93))
        self.animated += [self.arm_G, self.arm_C, self.fingers, self.fr, self.line_s, self.line_sd]

    def _camera_inset(self, ax):
        # lazy: the marker renderer and detector (~70 ms) only with the camera inset (settings.camera_image)
        from telecosim.models.marker_detection import RenderedMarkerVision
        from telecosim.models.render import RenderConfig
        self.ax_img = ax
        cfg = self.geo.config
        vision = self.run.parameter("Vision", "seed", 0) if "Vision" in self.run.roles else 0
        # the Vision unit's renderer and detector, cheaper: no supersampling (the inset is shown at a third of
        # the image size) and detection in the regions around the last estimates
        self.vision = RenderedMarkerVision(cfg.camera, seed=int(vision), render_config=RenderConfig(supersample=1),
                                           roi_tracking=True, roi_max_age=math.inf, blur_px=0.0, noise_std=0.0)
        self.img_size = (int(self.s.width * 0.28), int(self.s.width * 0.28 * cfg.camera.height / cfg.camera.width))
        self.img = ax.imshow(np.zeros((self.img_size[1], self.img_size[0], 3), np.uint8),
                             extent=(-0.5, cfg.camera.width - 0.5, cfg.camera.height - 0.5, -0.5),
                             interpolation="nearest", animated=True)
        self.feat, = ax.plot([], [], "o", color="#ffbf00", ms=3.5, mec="k", mew=0.4, animated=True)
        self.animated += [self.img, self.feat]
        if np.all(np.isfinite(self.p_d)):
            uv = self._pixels(self.p_d)
            self.animated.append(ax.plot(uv[:, 0], uv[:, 1], "o", mfc="none", mec="#00e5ff", ms=6, mew=0.9,
                                         animated=True)[0])   # over the image
        ax.set_xlim(-0.5, cfg.camera.width - 0.5)
        ax.set_ylim(cfg.camera.height - 0.5, -0.5)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("camera (re-rendered): markers, detections; p ●, p_d ○", fontsize=6, pad=2)
        self._primed = False
        self.cam_geo = CellGeometry(cfg)   # camera_image may run in a thread: its own Pinocchio data

    def _pixels(self, p) -> np.ndarray:
        cam = self.geo.config.camera
        return cam.pixels_from_normalized(np.asarray(p, dtype=float).reshape(-1, 2))

    def _device(self, ax):
        self.ax_dev = ax
        ax.set_title("device: x_M ● and cue f →", fontsize=6, pad=2)
        names = ("1 approach", "2 roll about s", "3 along X_G", "4 along Y_G")
        ax.set_xlim(-1.25, 1.25)
        ax.set_ylim(-0.75, 3.6)
        ax.set_xticks([])
        ax.set_yticks([])
        for k in range(4):
            ax.plot([-1, 1], [3 - k, 3 - k], color="0.8", lw=2, zorder=0)
            ax.text(-1.2, 3 - k + 0.22, names[k], fontsize=5, color="0.3")
        self.x_scale = 1.0
        if self.x_M is not None:
            self.x_scale = max(float(np.nanmax(np.abs(self.x_M))), 1e-6)
        self.f_scale = max(float(np.nanmax(np.abs(self.f))), 1e-6) if self.f is not None else 1.0
        self.handles, = ax.plot([], [], "o", color="#4a6fa5", ms=4, animated=True)
        self.arrows = [ax.annotate("", xy=(0, 3 - k), xytext=(0, 3 - k), animated=True,
                                   arrowprops=dict(arrowstyle="-|>", color="#d62728", lw=1.3, mutation_scale=7))
                       for k in range(4)]
        self.animated += [self.handles, *self.arrows]
        ax.text(1.22, -0.65, f"full scale: f {self.f_scale:.3g} N, x_M {self.x_scale:.3g}", fontsize=5, ha="right")

    def _signals(self, fig, rect):
        candidates = [("GripperController", "s", "s"), ("CameraController", "p", "p"), ("ForceCues", "f", "f [N]"),
                      ("ForceCues", "H", "H [J]"), ("MasterDevice", "lambda", "λ")]
        panels = [(self.run.get(r, v), name) for r, v, name in candidates]
        panels = [(block, name) for block, name in panels if block is not None][:4]
        x0, y0, w, h = rect
        self.cursors = []
        n = max(len(panels), 1)
        step = max(1, len(self.run.t) // 1500)          # a line of 1500 points is plenty at this size
        t = self.run.t[::step]
        for i, (block, name) in enumerate(panels):
            ax = fig.add_axes((x0, y0 + h * (n - 1 - i) / n, w, h / n * 0.92))
            ax.plot(t, block[::step], lw=0.7)
            ax.set_xlim(self.run.t[0], self.run.t[-1])
            ax.set_ylabel(name, fontsize=6, labelpad=1)
            ax.tick_params(labelsize=5, pad=1, length=2)
            ax.grid(alpha=0.3, lw=0.4)
            if i < n - 1:
                ax.tick_params(labelbottom=False)
            else:
                ax.set_xlabel("time [s]", fontsize=6, labelpad=1)
            self.cursors.append(ax.axvline(self.run.t[0], color="k", lw=0.8, animated=True))
        self.animated += self.cursors

    # --- one frame
    def update(self, k: int, image: np.ndarray | None = None) -> None:
        """Move every artist to sample k (``image``: the inset's :meth:`camera_image` if already made)."""
        t = self.run.t[k]
        G, C = self.geo.arms(self.q_G[k], self.q_C[k])
        pts = np.array([T[:3, 3] for T in G])
        self.arm_G.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        pts = np.array([T[:3, 3] for T in C])
        self.arm_C.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        T_WG, T_WC = G[-1], C[-1]
        fr = self.geo.frustum(T_WC, 0.25)
        self.fr.set_data_3d(fr[:, 0], fr[:, 1], fr[:, 2])
        tcp = T_WG[:3, 3]
        fingers = _FINGERS @ T_WG[:3, :3].T + tcp
        self.fingers.set_data_3d(fingers[:, 0], fingers[:, 1], fingers[:, 2])
        length = float(self.d[k, 0]) if self.d is not None else float(np.linalg.norm(self.T_WO[:3, 3] - tcp))
        sd = tcp + length * (T_WG[:3, :3] @ (self.s_d / np.linalg.norm(self.s_d)))
        self.line_sd.set_data_3d([tcp[0], sd[0]], [tcp[1], sd[1]], [tcp[2], sd[2]])
        if self.s_meas is not None:
            s = tcp + length * (T_WG[:3, :3] @ self.s_meas[k])
            self.line_s.set_data_3d([tcp[0], s[0]], [tcp[1], s[1]], [tcp[2], s[2]])
        if self.ax_img is not None:
            self.img.set_data(self.camera_image(k) if image is None else image)
            if self.p is not None:
                uv = self._pixels(self.p[k])
                self.feat.set_data(uv[:, 0], uv[:, 1])
        if self.f is not None or self.x_M is not None:
            xs = self.x_M[k] / self.x_scale if self.x_M is not None else np.zeros(4)
            self.handles.set_data(xs, [3, 2, 1, 0])
            for i, arrow in enumerate(self.arrows):
                fi = self.f[k, i] / self.f_scale if self.f is not None else 0.0
                arrow.xy = (xs[i] + fi, 3 - i)
                arrow.set_position((xs[i], 3 - i))
                arrow.set_visible(abs(fi) > 1e-3)
        for c in self.cursors:
            c.set_xdata([t, t])
        self.title.set_text(f"{self.run.meta.get('scenario_name', '')}   t = {t:6.2f} s")

    def render(self) -> memoryview:
        """Draw the current frame (the static background once, then only the moving artists): RGBA bytes."""
        canvas = self.fig.canvas
        if self.background is None:
            canvas.draw()
            self.background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self.background)
        for artist in self.animated:
            self.fig.draw_artist(artist)
        return canvas.buffer_rgba()

    def camera_image(self, k: int) -> np.ndarray | None:
        """The inset's RGB image at sample k: the scene rendered from the recorded poses, the detected markers
        and the estimated body axes drawn on it, shrunk to the inset's size. Safe to run in another thread
        than :meth:`update` (its own kinematics); calls must come in time order (the detector tracks)."""
        if self.ax_img is None:
            return None
        import cv2

        from telecosim.models.marker_detection import draw_detections  # lazy: only the camera inset draws them
        geo = self.cam_geo
        T_WG = geo.link_poses(geo.base_G, self.q_G[k], geo.CHAIN_G[-1:])[0]
        T_WC = geo.link_poses(geo.base_C, self.q_C[k], geo.CHAIN_C[-1:])[0]
        T_CW = inverse(T_WC)
        T_CG, T_CO = T_CW @ T_WG, T_CW @ self.T_WO
        t = float(self.run.t[k])
        if not self._primed:
            self.vision.prime(T_CG, T_CO, t)
            self._primed = True
        g, o = self.vision.measure(T_CG, T_CO, t)
        bgr = draw_detections(self.vision.last_frame, self.vision.last_detections, [g, o], self.vision.intrinsics,
                              axis_length=0.05)
        return cv2.resize(bgr, self.img_size, interpolation=cv2.INTER_AREA)[:, :, ::-1]


# ----------------------------------------------------------------------------------------- writing


def frame_samples(t: np.ndarray, settings: AnimationSettings) -> np.ndarray:
    """Row indices of the recorded samples shown, one every ``speed / fps`` s of simulated time, the first and
    the last sample included."""
    dt = settings.speed / settings.fps
    n = max(2, int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    targets = np.minimum(t[0] + dt * np.arange(n), t[-1])
    targets[-1] = t[-1]
    return np.clip(np.searchsorted(t, targets - 1e-9), 0, len(t) - 1)


def _writer(settings: AnimationSettings, run_dir: Path):
    """(writer, path): matplotlib's FFMpegWriter (MP4) or PillowWriter (GIF), fed the blitted canvas."""
    import matplotlib
    from matplotlib import animation

    class BlitFFMpegWriter(animation.FFMpegWriter):
        def grab_frame(self, **savefig_kwargs):     # the canvas as drawn, not a full redraw by savefig
            self._proc.stdin.write(self.fig.canvas.buffer_rgba())

        def _run(self):     # matplotlib's, with ffmpeg in a process group of its own: a Ctrl-C at the terminal
            import subprocess   # reaches telecosim only, which ends the video (ffmpeg killed by it would fail)
            self._proc = subprocess.Popen(self._args(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, process_group=0)

    class BlitPillowWriter(animation.PillowWriter):
        def grab_frame(self, **savefig_kwargs):     # palette images: a quarter of the memory of RGBA
            from PIL import Image
            im = Image.frombuffer("RGBA", self.fig.canvas.get_width_height(), self.fig.canvas.buffer_rgba(),
                                  "raw", "RGBA", 0, 1)
            self._frames.append(im.convert("RGB").quantize(colors=128, method=Image.Quantize.FASTOCTREE))

    fmt = settings.format
    ffmpeg = ffmpeg_binary() if fmt in ("auto", "mp4") else None
    if fmt == "mp4" and ffmpeg is None:
        raise RuntimeError("no ffmpeg binary found (install ffmpeg or the imageio-ffmpeg package)")
    if ffmpeg is not None:
        matplotlib.rcParams["animation.ffmpeg_path"] = ffmpeg
        writer = BlitFFMpegWriter(fps=settings.fps, codec="libx264", bitrate=-1,
                                        extra_args=["-pix_fmt", "yuv420p", "-preset", "veryfast", "-crf", "26"])
        return writer, run_dir / f"{VIDEO_STEM}.mp4"
    return BlitPillowWriter(fps=settings.fps), run_dir / f"{VIDEO_STEM}.gif"


def animate_run(run_dir, settings: AnimationSettings | None = None, *, progress: bool = True, columns=None,
                data=None, log=print) -> dict:
    """Write the animation of the run in ``run_dir``; returns {"file", "frames", "size", "fps", "wall_time_s"}.

    Raises :class:`AnimationSkipped` (a one-line reason) if the run has no robot side or lacks a needed
    signal. ``columns``/``data``: the run's signals if already loaded (else read from the run's recording).
    """
    settings = settings or AnimationSettings()
    start = time.perf_counter()
    run_dir = Path(run_dir)
    run = RunData(run_dir, columns, data)
    reason = missing_for_animation(run)
    if reason:
        raise AnimationSkipped(reason)
    frames = _Frames(run, settings, CellGeometry())
    samples = frame_samples(run.t, settings)
    writer, path = _writer(settings, run_dir)
    from tqdm import tqdm
    bar = tqdm(samples, desc=f"video {path.name}", unit="frame", disable=not progress, mininterval=0.5,
               leave=False)
    # the camera images (OpenCV, which releases the GIL) are made in a thread, a few frames ahead of the
    # drawing (matplotlib): on two cores the two overlap
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor
    pool, ahead, queued = ThreadPoolExecutor(1), deque(), iter(samples)
    try:
        with writer.saving(frames.fig, str(path), dpi=100):
            try:
                for k in bar:
                    while len(ahead) < 3:
                        nxt = next(queued, None)
                        if nxt is None:
                            break
                        ahead.append(pool.submit(frames.camera_image, int(nxt)))
                    frames.update(int(k), ahead.popleft().result())
                    frames.render()
                    writer.grab_frame()
            except KeyboardInterrupt:       # the video is dropped: the encoder is killed, not waited for
                encoder = getattr(writer, "_proc", None)
                if encoder is not None:
                    encoder.kill()
                raise
    finally:
        pool.shutdown(cancel_futures=True)
        bar.close()
        pyplot().close(frames.fig)
    return {"file": path.name, "frames": int(len(samples)), "size": [settings.width, settings.height],
            "fps": settings.fps, "speed": settings.speed, "wall_time_s": round(time.perf_counter() - start, 2)}


def video_for_run(run_dir, settings: AnimationSettings | None = None, *, progress: bool = True, columns=None,
                  data=None, note=print) -> dict:
    """The failure-tolerant entry of a run: metadata entries for ``run_dir``'s animation, never an exception.

    ``{"video": {...}}`` (see :func:`animate_run`) when written; ``{"video": None, "video_skipped": reason}``
    for a run that cannot be animated; ``{"video": None, "warnings": ["animation failed: ..."]}`` if
    drawing or encoding failed (a partial file is removed). ``note(line)`` hears a one-line message.
    """
    try:
        info = animate_run(run_dir, settings, progress=progress, columns=columns, data=data)
    except AnimationSkipped as e:
        return video_skipped(str(e), note)
    except KeyboardInterrupt:   # Ctrl-C, SIGTERM, SIGHUP: the run's interrupt (exit 1), not a failed extra
        with interrupts.shielded():
            _remove_partial(run_dir)
        raise
    except Exception as e:   # an extra: it must not fail the run
        _remove_partial(run_dir)
        interrupt = _interrupt_behind(e)
        if interrupt is not None:       # the signal came first and the encoder's failure after it, in cleanup
            raise interrupt from None
        note(f"warning: the animation failed: {type(e).__name__}: {e}")
        return {"video": None, "warnings": [f"animation failed: {type(e).__name__}: {e}"]}
    note(f"video: {Path(run_dir) / info['file']} ({info['frames']} frames, {info['wall_time_s']:.1f} s)")
    return {"video": info}


def _remove_partial(run_dir) -> None:
    for stem in (f"{VIDEO_STEM}.mp4", f"{VIDEO_STEM}.gif"):
        try:
            (Path(run_dir) / stem).unlink(missing_ok=True)
        except OSError:
            pass


def _interrupt_behind(error: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt an exception was raised while handling (a writer's cleanup failing after a signal)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return error
        seen.add(id(error))
        error = error.__context__
    return None


def save_frame(run_dir, t: float, path, settings: AnimationSettings | None = None) -> float:
    """Write the video frame nearest before simulated time ``t`` as a PNG (e.g. the README's figure); the
    camera's tracker is run over the frames before it, as in the video. Returns the frame's time."""
    settings = settings or AnimationSettings()
    run = RunData(run_dir)
    reason = missing_for_animation(run)
    if reason:
        raise AnimationSkipped(reason)
    frames = _Frames(run, settings, CellGeometry())
    samples = frame_samples(run.t, settings)
    shown = samples[run.t[samples] <= t + 1e-9]
    image = None
    for k in shown if len(shown) else samples[:1]:
        image = frames.camera_image(int(k))
    k = int(shown[-1] if len(shown) else samples[0])
    frames.update(k, image)
    frames.render()
    import matplotlib.image as mpimg
    mpimg.imsave(path, np.asarray(frames.fig.canvas.buffer_rgba())[:, :, :3])
    pyplot().close(frames.fig)
    return float(run.t[k])
