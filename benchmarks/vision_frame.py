"""Rendered-image vision: per-frame cost (render + detect + estimate) and accuracy against ground truth.

    .venv/bin/python benchmarks/vision_frame.py                  # speed, ~200 frames of the cell scene
    .venv/bin/python benchmarks/vision_frame.py --base 3f900f3   # ... side by side with an older commit,
                                                                     # checking frames/corners/poses are equal
    .venv/bin/python benchmarks/vision_frame.py --base 3f900f3 --check 100   # equality only, random poses
    .venv/bin/python benchmarks/vision_frame.py --base 3f900f3 --threads 1   # OpenCV single-threaded
    .venv/bin/python benchmarks/vision_frame.py --base 3f900f3 --unit --lean --threads 1   # the Vision unit's
                                             # settings, part by part, with a third column: lean_tracking
    .venv/bin/python benchmarks/vision_frame.py --base 3f900f3 --unit --lean --experiment 25   # ... on experiment
                                             # 1's own poses (a 25 s closed-loop run in memory first)
    .venv/bin/python benchmarks/vision_frame.py --base a13115c --refine      # the edge fit alone, side by side
    .venv/bin/python benchmarks/vision_frame.py --roi            # ... with ROI-restricted detection
    .venv/bin/python benchmarks/vision_frame.py --accuracy 300   # accuracy over 300 random poses per body
    .venv/bin/python benchmarks/vision_frame.py --sweep 100      # object accuracy vs marker size
    .venv/bin/python benchmarks/vision_frame.py --bias 60        # ArUco corner bias vs the edge fit

Speed scene: the start poses of ``telecosim.models.cell.initial_state(CellConfig())`` (gripper housing ~1.16 m,
cube ~1.26 m from the camera), both bodies moving smoothly (+-1 cm, +-3 deg) plus small random jitter,
estimators primed with the start poses as a scenario does. Machines here are shared and noisy: compare
figures from one invocation.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from harness import rotation, source_at
from telecosim.models import vision as V
from telecosim.models.marker_detection import MarkerDetector, RenderedMarkerVision, random_facing_pose
from telecosim.models.render import MarkerSceneRenderer


def _rot(rvec) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]


def cell_scene():
    from telecosim.models import poses
    from telecosim.models.cell import CellConfig, initial_state

    cfg = CellConfig()
    s = initial_state(cfg)
    T_cw = poses.inverse(s.T_world_C)
    return T_cw @ s.T_world_G, T_cw @ cfg.T_world_object()


def perturbed(T, k, rng, phase):
    """Smooth motion (+-1 cm, +-3 deg, ~1 s period) + jitter (1 mm, 0.2 deg)."""
    a = 2 * math.pi * k / 30.0 + phase
    dp = 0.01 * np.array([math.sin(a), math.cos(1.3 * a), 0.5 * math.sin(0.7 * a)]) + rng.normal(0, 0.001, 3)
    dr = math.radians(3.0) * np.array([math.sin(0.9 * a), math.cos(1.1 * a), math.sin(1.7 * a)])
    dr = dr + rng.normal(0, math.radians(0.2), 3)
    out = T.copy()
    out[:3, :3] = _rot(dr) @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + dp
    return out


def speed(frames: int, roi: bool) -> None:
    Tg0, To0 = cell_scene()
    vis = RenderedMarkerVision(seed=0, roi_tracking=roi)
    vis.prime(Tg0, To0, 0.0)
    rng = np.random.default_rng(1)
    parts = {"render": [], "detect": [], "estimate": [], "total": []}
    rparts = {"draw": [], "blur": [], "noise": []}
    errs = {"gripper": [], "object": []}
    valid = {"gripper": 0, "object": 0}
    nmark = {"gripper": [], "object": []}
    for k in range(frames + 10):
        t = (k + 1) / 30.0
        Tg, To = perturbed(Tg0, k, rng, 0.0), perturbed(To0, k, rng, 1.0)
        mg, mo = vis.measure(Tg, To, t)
        if k < 10:  # warm-up (texture pyramids, caches)
            continue
        for key in parts:
            parts[key].append(vis.last_timing[key])
        for key in rparts:
            rparts[key].append(vis.renderer.last_timing[key])
        for name, m, T in (("gripper", mg, Tg), ("object", mo, To)):
            nmark[name].append(m.n_markers)
            if m.valid:
                valid[name] += 1
                errs[name].append(V.pose_error(m.T_cam_body, T))
    med = {k: 1e3 * statistics.median(v) for k, v in parts.items()}
    print(f"rendered vision, {frames} frames of the cell scene ({'ROI' if roi else 'full-frame'} detection), "
          f"{cv2.getNumThreads()} OpenCV threads")
    print(f"  median per frame: {med['total']:.2f} ms  = render {med['render']:.2f} + detect {med['detect']:.2f} "
          f"+ estimate {med['estimate']:.2f} ms   (p95 total {1e3 * np.percentile(parts['total'], 95):.2f} ms)")
    r = {k: 1e3 * statistics.median(v) for k, v in rparts.items()}
    print(f"  render split (medians): draw {r['draw']:.2f}, blur {r['blur']:.2f}, noise+convert {r['noise']:.2f} ms")
    for name in errs:
        e = np.array(errs[name]) if errs[name] else np.zeros((0, 2))
        print(f"  {name}: valid {valid[name]}/{frames}, markers used median {statistics.median(nmark[name])}, "
              f"median error {1e3 * np.median(e[:, 0]):.2f} mm {math.degrees(np.median(e[:, 1])):.3f} deg")


# ------------------------------------------------------------------------------------------ before vs after

_VISION_MODULES = ("vision", "render", "marker_detection")


def load_base(rev: str):
    """``telecosim.models.marker_detection`` (and the render / vision modules it uses) as of git revision ``rev``,
    imported from a temporary package ``vision_base_<rev>`` (the rest of ``models`` is today's), registered
    in ``sys.modules`` by its own spec: no search path changes."""
    pkg = "vision_base_" + re.sub(r"\W", "_", rev)
    if pkg + ".marker_detection" in sys.modules:
        return sys.modules[pkg + ".marker_detection"]
    folder = Path(tempfile.mkdtemp(prefix="vision_base_")) / pkg
    folder.mkdir()
    (folder / "__init__.py").write_text("", encoding="utf-8")
    for name in _VISION_MODULES:
        src = source_at(rev, f"models/{name}.py")
        src = re.sub(r"\b(?:telecosim\.)?models\.(" + "|".join(_VISION_MODULES) + r")\b", pkg + r".\1", src)
        (folder / f"{name}.py").write_text(src, encoding="utf-8")
    spec = importlib.util.spec_from_file_location(pkg, folder / "__init__.py", submodule_search_locations=[str(folder)])
    package = importlib.util.module_from_spec(spec)
    sys.modules[pkg] = package
    spec.loader.exec_module(package)
    return importlib.import_module(pkg + ".marker_detection")


def _same_array(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()  # bitwise (nan, -0.0)


def differences(va, vb, ma, mb) -> list[str]:
    """What differs (bitwise) between two RenderedMarkerVision after the same measure() call."""
    out = []
    if not _same_array(va.last_frame, vb.last_frame):
        n = int(np.count_nonzero(va.last_frame != vb.last_frame))
        out.append(f"frame ({n} pixels)")
    da, db = va.last_detections, vb.last_detections
    for name in ("raw_corners", "corners", "refined"):
        x, y = getattr(da, name), getattr(db, name)
        if list(x) != list(y) or not all(_same_array(x[i], y[i]) for i in x):
            out.append(name)
    if da.n_rejected != db.n_rejected:
        out.append("n_rejected")
    for body, a, b in (("gripper", ma[0], mb[0]), ("object", ma[1], mb[1])):
        fields = [f for f in ("valid", "age", "n_markers", "reprojection_error_px", "t", "status", "marker_ids")
                  if not _same_array(getattr(a, f), getattr(b, f))]
        if not _same_array(a.T_cam_body, b.T_cam_body):
            fields.append("T_cam_body")
        if fields:
            out.append(f"{body} {'/'.join(fields)}")
    return out


UNIT_SETTINGS = dict(roi_tracking=True, render_regions=True)
"""The Vision unit's defaults that RenderedMarkerVision's differ from (``--unit``)."""

PARTS = ("draw", "blur", "noise", "render, other", "aruco", "edge fit", "detect, other", "estimate", "total")


class _Timed:
    """Sums the time spent in ``detectMarkers`` of a wrapped ``cv2.aruco.ArucoDetector``."""

    def __init__(self, detector, clock: dict):
        self._detector, self._clock = detector, clock

    def detectMarkers(self, img):
        t0 = time.perf_counter()
        try:
            return self._detector.detectMarkers(img)
        finally:
            self._clock["aruco"] += time.perf_counter() - t0

    def setDetectorParameters(self, p):
        self._detector.setDetectorParameters(p)


def instrument(vision, module) -> dict:
    """Time the parts of ``vision``'s frames (a RenderedMarkerVision of ``module``, this tree's or a base's):
    ArUco (its detectors wrapped) and the edge fit (``module.refine_corners`` wrapped). Returns the clock
    that :func:`frame_parts` reads (and resets) after each frame."""
    clock = {"aruco": 0.0, "edge fit": 0.0}
    det = vision.detector
    det._detector = _Timed(det._detector, clock)
    if hasattr(det, "_lean_detector"):     # the lean ArucoDetector, wrapped as it is built
        build = det._lean_detector

        def lean_detector(lean):
            p, d = build(lean)
            if not isinstance(d, _Timed):
                d = _Timed(d, clock)
                det._lean[lean] = (p, d)
            return p, d
        det._lean_detector = lean_detector
    refine = module.refine_corners
    if not hasattr(refine, "timed"):
        def timed(*args, **kw):
            t0 = time.perf_counter()
            try:
                return refine(*args, **kw)
            finally:
                timed.clock["edge fit"] += time.perf_counter() - t0
        timed.timed = True
        module.refine_corners = timed
    module.refine_corners.clock = clock   # the caller sets its vision's clock before each frame
    return clock


def frame_parts(vision, clock: dict) -> dict:
    """The last frame's parts [s] (:data:`PARTS`) from its timings and ``clock``, which is reset."""
    lt, rt = vision.last_timing, vision.renderer.last_timing
    out = {"draw": rt["draw"], "blur": rt["blur"], "noise": rt["noise"], "render, other": lt["render"] - rt["total"],
           "aruco": clock["aruco"], "edge fit": clock["edge fit"],
           "detect, other": lt["detect"] - clock["aruco"] - clock["edge fit"], "estimate": lt["estimate"],
           "total": lt["total"]}
    clock["aruco"] = clock["edge fit"] = 0.0
    return out


def side_by_side(frames: int, rev: str, kwargs: dict, lean: bool = False, scene: list | None = None) -> None:
    """Old (``rev``) and current code on the same frames of the speed scene, in turn (which goes first
    rotating), with ``kwargs`` (e.g. :data:`UNIT_SETTINGS`); each frame of the current code checked for bitwise
    equality with the old (frame, raw and refined corners, measurements). ``lean``: a third column, the
    current code with ``lean_tracking`` (not compared). Medians per part, over all frames and over the
    tracked frames (searched in regions) alone. ``scene``: [(t, ᶜT_G, ᶜT_O)] to measure instead (the estimators
    primed with its first poses; :func:`experiment_poses`)."""
    import telecosim.models.marker_detection as current

    base = load_base(rev)
    Tg0, To0 = cell_scene() if scene is None else scene[0][1:]
    t_prime = 0.0 if scene is None else scene[0][0]
    if scene is not None:
        frames = len(scene) - 10
    vis = {"before": (base.RenderedMarkerVision(seed=0, **kwargs), base),
           "after": (RenderedMarkerVision(seed=0, **kwargs), current)}
    if lean:
        vis["after, lean"] = (RenderedMarkerVision(seed=0, lean_tracking=True, **kwargs), current)
    clocks = {}
    for w, (v, module) in vis.items():
        v.prime(Tg0, To0, t_prime)
        clocks[w] = instrument(v, module)
    rng = np.random.default_rng(1)
    times = {w: [] for w in vis}
    n_diff = 0
    for k in range(frames + 10):
        if scene is None:
            t = (k + 1) / 30.0
            Tg, To = perturbed(Tg0, k, rng, 0.0), perturbed(To0, k, rng, 1.0)
        else:
            t, Tg, To = scene[k]
        m = {}
        for w in rotation(list(vis), k):
            v, module = vis[w]
            module.refine_corners.clock = clocks[w]
            m[w] = v.measure(Tg, To, t)
            parts = frame_parts(v, clocks[w])
            if k >= 10:
                times[w].append((parts, getattr(v.last_detections, "rois", None) != [(0, 0, 640, 480)]))
        diff = differences(vis["before"][0], vis["after"][0], m["before"], m["after"])
        if diff:
            n_diff += 1
            if n_diff <= 5:
                print(f"  frame {k}: DIFFERENT {', '.join(diff)}")
    where = "the cell scene" if scene is None else "experiment 1's poses"
    print(f"rendered vision, {frames} frames of {where} {kwargs or ''}, before = {rev}, after = working "
          f"tree, in turn, {cv2.getNumThreads()} OpenCV threads; median ms per frame (all frames | tracked only)")
    names = list(vis)
    print(f"  {'part':14s} " + " ".join(f"{w:>22s}" for w in names) + "   after/before")
    for part in PARTS:
        cells, meds = [], {}
        for w in names:
            every = [p[part] for p, _ in times[w]]
            tracked = [p[part] for p, tr in times[w] if tr] or [math.nan]
            meds[w] = 1e3 * statistics.median(every)
            cells.append(f"{meds[w]:9.3f} | {1e3 * statistics.median(tracked):9.3f}")
        ratio = "   ".join(f"{meds[w] / meds['before']:.2f}" for w in names[1:]) if meds["before"] > 0 else ""
        print(f"  {part:14s} " + " ".join(f"{c:>22s}" for c in cells) + f"   {ratio}")
    p95 = "  ".join(f"{w} {1e3 * np.percentile([p['total'] for p, _ in times[w]], 95):.2f}" for w in names)
    print(f"  p95 total: {p95}")
    print(f"  bitwise equal, before and after (frame, raw + refined corners, poses): {frames + 10 - n_diff}/"
          f"{frames + 10} frames" + ("" if n_diff == 0 else "   <-- DIFFERENT"))


def experiment_poses(seconds: float, skip: float = 0.0) -> list:
    """(t, ᶜT_G, ᶜT_O) at 30 Hz of experiment 1 as shipped (closed loop, rendered vision, its frames not saved),
    run in memory for ``seconds`` with the true poses recorded; the frames from ``skip`` on."""
    import yaml

    from harness import SCENARIOS
    from telecosim.models.poses import inverse, transform_from_pose
    from telecosim.orchestrator.front.runner import load_scenario, run_in_memory

    record = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))["record"]
    names = [f"cell.{pq}_W{b}" for b in "CGO" for pq in "pq"]
    record["signals"] = list(record["signals"]) + [n for n in names if n not in record["signals"]]
    doc = {"extends": "experiment1.yaml", "name": "vision_frames", "duration": float(seconds),
           "units": {"vision": {"parameters": {"save_every": 0}}}, "record": record}
    result = run_in_memory(load_scenario(doc, origin=SCENARIOS / "vision_frames.yaml"))
    assert result.summary["completed"], result.summary["error"]
    cols, data = list(result.columns), result.data
    block = {n: data[:, [i for i, c in enumerate(cols) if c.startswith(n + "[")]] for n in names}
    out = []
    for k in range(int(round(skip * 30)), int(seconds * 30)):
        i = int(np.searchsorted(data[:, 0], k / 30 - 1e-9))
        T = {b: transform_from_pose(block[f"cell.p_W{b}"][i], block[f"cell.q_W{b}"][i]) for b in "CGO"}
        T_CW = inverse(T["C"])
        out.append((k / 30, T_CW @ T["G"], T_CW @ T["O"]))
    return out


def check_random(n: int, rev: str, seed: int = 11, kwargs: dict | None = None) -> int:
    """Bitwise equality of old and current code over n random scenes: both bodies at random facing poses
    (some partly outside the image or close to the camera), alone or together, fresh and primed
    estimators; returns the number of differing frames."""
    base = load_base(rev)
    kwargs = kwargs or {}
    vb, va = base.RenderedMarkerVision(seed=seed, **kwargs), RenderedMarkerVision(seed=seed, **kwargs)
    rng = np.random.default_rng(seed)
    intr = va.intrinsics
    n_diff = n_markers = n_valid = 0
    t0 = time.perf_counter()
    for k in range(n):
        box = (-40, 680, -40, 520) if k % 3 == 0 else (60, 580, 60, 420)
        depth = (0.15, 0.6) if k % 4 == 1 else (0.5, 1.5)
        Tg = random_facing_pose(rng, va.gripper_layout, intr, depth=depth, pixel_box=box, min_visible=1)
        To = random_facing_pose(rng, va.object_layout, intr, depth=depth, pixel_box=box, min_visible=1)
        if k % 5 == 3:
            Tg = None
        elif k % 5 == 4:
            To = None
        if k % 2:
            for v in (va, vb):
                v.prime(Tg, To, k - 1 / 30.0)
        ma, mb = va.measure(Tg, To, float(k)), vb.measure(Tg, To, float(k))
        diff = differences(vb, va, mb, ma)
        n_markers += len(va.last_detections.corners)
        n_valid += ma[0].valid + ma[1].valid
        if diff:
            n_diff += 1
            if n_diff <= 5:
                print(f"  scene {k}: DIFFERENT {', '.join(diff)}")
        if k % 7 == 6:
            for v in (va, vb):
                v.reset()
    print(f"random scenes vs {rev} {kwargs or ''}: {n - n_diff}/{n} bitwise equal ({n_markers} markers detected, {n_valid} valid "
          f"poses; {time.perf_counter() - t0:.1f} s)")
    return n_diff


def refine_side_by_side(frames: int, rev: str, repeats: int = 5) -> int:
    """The edge fit alone: ``refine_corners`` of ``rev`` and of the working tree on the (frame, ArUco corners)
    of ``frames`` tracked frames of the speed scene, alternately first, ``repeats`` rounds; the corners and
    ok flags compared bit for bit. Returns the number of differing calls."""
    import telecosim.models.marker_detection as current

    base = load_base(rev)
    calls = []
    refine = current.refine_corners

    def recording(img, corners, **kw):
        calls.append((img.copy(), np.array(corners, dtype=float), kw))
        return refine(img, corners, **kw)

    current.refine_corners = recording
    try:
        Tg0, To0 = cell_scene()
        vis = RenderedMarkerVision(seed=0)
        vis.prime(Tg0, To0, 0.0)
        rng = np.random.default_rng(1)
        for k in range(frames):
            vis.measure(perturbed(Tg0, k, rng, 0.0), perturbed(To0, k, rng, 1.0), (k + 1) / 30.0)
    finally:
        current.refine_corners = refine
    fns = {"before": base.refine_corners, "after": refine}
    times = {w: [] for w in fns}
    n_diff = 0
    for r in range(repeats):
        for k, (img, c, kw) in enumerate(calls):
            out = {}
            for w in rotation(["before", "after"], k + r):
                t0 = time.perf_counter()
                out[w] = fns[w](img, c, **kw)
                times[w].append(time.perf_counter() - t0)
            if r == 0 and not (_same_array(out["before"][0], out["after"][0])
                               and _same_array(out["before"][1], out["after"][1])):
                n_diff += 1
    b, a = (1e3 * statistics.median(times[w]) for w in ("before", "after"))
    markers = statistics.median(len(c) for _, c, _ in calls)
    print(f"edge fit (refine_corners) on {len(calls)} tracked frames of the cell scene (median {markers:g} markers), "
          f"before = {rev}, after = working tree, alternating, {repeats} rounds")
    print(f"  median ms per frame: before {b:.3f}, after {a:.3f}, after/before {a / b:.2f}")
    print(f"  bitwise equal (corners, ok): {len(calls) - n_diff}/{len(calls)} frames" + ("" if n_diff == 0 else "   <-- DIFFERENT"))
    return n_diff


def _stats(E) -> str:
    E = np.asarray(E)
    if len(E) == 0:
        return "-"
    return (f"median {1e3 * np.median(E[:, 0]):.2f} mm {math.degrees(np.median(E[:, 1])):.3f} deg | "
            f"p95 {1e3 * np.percentile(E[:, 0], 95):.2f} mm {math.degrees(np.percentile(E[:, 1], 95)):.3f} deg")


def accuracy(n: int, seed: int = 7, vision_kwargs=None, layouts=None, quiet=False):
    """Independent random poses (fresh estimators, no previous estimate), each body alone in the image."""
    vis = RenderedMarkerVision(seed=seed, **(vision_kwargs or {}))
    if layouts is not None:
        vis = RenderedMarkerVision(gripper_layout=layouts[0], object_layout=layouts[1], seed=seed,
                                   **(vision_kwargs or {}))
    proj = V.ProjectedCornerVision(vis.intrinsics, vis.gripper_layout, vis.object_layout, noise_px=0.3, seed=seed,
                                   occlusion=False)
    far = np.eye(4)
    far[2, 3] = -10.0  # the absent body, behind the camera
    out = {}
    for which, layout in (("gripper", vis.gripper_layout), ("object", vis.object_layout)):
        rng = np.random.default_rng(seed)
        E, E2, P, status = [], [], [], {}
        for _ in range(n):
            T = random_facing_pose(rng, layout, vis.intrinsics)
            vis.reset()
            proj.gripper_estimator.reset()
            proj.object_estimator.reset()
            args = (T, None) if which == "gripper" else (None, T)
            m = vis.measure(*args, t=0.0)[0 if which == "gripper" else 1]
            status[m.status] = status.get(m.status, 0) + 1
            if m.valid:
                e = V.pose_error(m.T_cam_body, T)
                E.append(e)
                if m.n_markers >= 2:
                    E2.append(e)
            q = proj.measure(*[a if a is not None else far for a in args], t=0.0)[0 if which == "gripper" else 1]
            if q.valid and q.n_markers >= 2:
                P.append(V.pose_error(q.T_cam_body, T))
        out[which] = (E, E2, P, status)
        if not quiet:
            print(f"{which}: {n} poses at 0.5-1.5 m with >= 2 markers visible; statuses {status}")
            print(f"  rendered, >= 2 markers used ({len(E2)}): {_stats(E2)}")
            print(f"  rendered, all valid       ({len(E)}): {_stats(E)}")
            print(f"  projected corners 0.3 px, >= 2 markers ({len(P)}): {_stats(P)}")
    return out


def sweep(n: int) -> None:
    print("object cube accuracy vs marker size (cube = 4/3 marker, as the default 6 cm / 4.5 cm)")
    for size in (0.03, 0.045, 0.06, 0.09):
        lay = V.object_layout(marker_size=size, cube_size=size * 4.0 / 3.0)
        res = accuracy(n, layouts=(V.gripper_layout(), lay), quiet=True)["object"]
        E, E2, P, status = res
        print(f"  marker {100 * size:.1f} cm: rendered >=2 ({len(E2)}/{n}) {_stats(E2)}")
        print(f"  {'':13s} projected 0.3 px      {_stats(P)}")


def bias(n: int) -> None:
    """Detected minus true corners along the outward bisector [px] (negative: inward)."""
    intr = V.CameraIntrinsics()
    proj = V.ProjectedCornerVision(intr, noise_px=0.0, occlusion=False)
    r = MarkerSceneRenderer(intr, seed=0)
    variants = {"NONE": cv2.aruco.CORNER_REFINE_NONE, "SUBPIX": cv2.aruco.CORNER_REFINE_SUBPIX,
                "CONTOUR": cv2.aruco.CORNER_REFINE_CONTOUR}
    for blur, noise in ((0.0, 0.0), (0.8, 2.0)):
        rows = {k: [] for k in list(variants) + ["edge fit"]}
        errs = {k: [] for k in rows}
        dets = {}
        for k, method in variants.items():
            d = MarkerDetector(refine=(k == "SUBPIX"))
            d.parameters.cornerRefinementMethod = method
            d._detector.setDetectorParameters(d.parameters)
            dets[k] = d
        for layout, slot in ((V.gripper_layout(), 0), (V.object_layout(), 1)):
            rng = np.random.default_rng(3)
            for _ in range(n):
                T = random_facing_pose(rng, layout, intr)
                poses = [None, None]
                poses[slot] = T
                img = r.render_bodies(poses, blur_px=blur, noise_std=noise)
                true = proj.visible_corners(layout, T)
                for k, d in dets.items():
                    det = d.detect(img)
                    for i, c in det.raw_corners.items():
                        if i not in true or marker_cell_ok(true[i]) is False:
                            continue
                        sets = [(k, c)] + ([("edge fit", det.corners[i])] if k == "SUBPIX" and det.refined[i] else [])
                        for name, cc in sets:
                            tc = true[i]
                            b = tc - tc.mean(axis=0)
                            b /= np.linalg.norm(b, axis=1, keepdims=True)
                            rows[name].extend(np.sum((cc - tc) * b, axis=1))
                            errs[name].extend(np.linalg.norm(cc - tc, axis=1))
        print(f"blur {blur} px, noise {noise} grey levels: corner - true along the outward bisector [px] "
              f"(markers with cells >= 3 px)")
        for name in rows:
            a, e = np.array(rows[name]), np.array(errs[name])
            print(f"  {name:8s} n={len(a):4d}  mean {a.mean():+.3f}  median {np.median(a):+.3f}  "
                  f"|err| median {np.median(e):.3f}  p95 {np.percentile(e, 95):.3f}")


def marker_cell_ok(true_corners) -> bool:
    from telecosim.models.marker_detection import marker_cell_px

    return marker_cell_px(true_corners) >= 3.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--roi", action="store_true", help="detect in ROIs around the last estimates")
    ap.add_argument("--accuracy", type=int, metavar="N", help="accuracy over N random poses per body")
    ap.add_argument("--sweep", type=int, metavar="N", help="object accuracy vs marker size, N poses each")
    ap.add_argument("--bias", type=int, metavar="N", help="corner bias over N random poses per body")
    ap.add_argument("--base", metavar="REV", help="run the git revision REV's vision code side by side")
    ap.add_argument("--check", type=int, metavar="N", help="with --base: bitwise equality over N random scenes")
    ap.add_argument("--threads", type=int, metavar="N", help="cv2.setNumThreads(N) (less sensitive to a busy machine)")
    ap.add_argument("--refine", action="store_true", help="with --base: the edge fit alone on --frames tracked frames")
    ap.add_argument("--unit", action="store_true", help="with --base: the Vision unit's settings (tracked, regions "
                                                        "rendered) instead of RenderedMarkerVision's defaults")
    ap.add_argument("--lean", action="store_true", help="with --base: a third column, lean_tracking on")
    ap.add_argument("--experiment", type=float, metavar="SECONDS", help="with --base: experiment 1's own poses "
                    "(a closed-loop run of SECONDS in memory, its first 5 s skipped) instead of the cell scene")
    a = ap.parse_args(argv)
    if a.threads:
        cv2.setNumThreads(a.threads)
    kwargs = UNIT_SETTINGS if a.unit else {}
    if a.base and a.check:
        sys.exit(1 if check_random(a.check, a.base, kwargs=kwargs) else 0)
    elif a.base and a.refine:
        sys.exit(1 if refine_side_by_side(a.frames, a.base) else 0)
    elif a.base:
        scene = experiment_poses(a.experiment, skip=5.0) if a.experiment else None
        side_by_side(a.frames, a.base, kwargs, a.lean, scene)
    elif a.accuracy:
        accuracy(a.accuracy)
    elif a.sweep:
        sweep(a.sweep)
    elif a.bias:
        bias(a.bias)
    else:
        speed(a.frames, a.roi)


if __name__ == "__main__":
    main()
