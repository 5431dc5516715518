"""Tracking and latency of the rendered vision: accuracy with and without detection in predicted regions, frame
cost side by side, re-acquisition after a loss, and the Vision step's cost to its caller with latency.

    .venv/bin/python benchmarks/vision_tracking.py --accuracy 300   # the random scenes of vision_frame.py --accuracy
    .venv/bin/python benchmarks/vision_tracking.py --speed 200      # ms per frame, full-frame / tracked / tracked with
                                                                     # only the regions rendered, rotating order
    .venv/bin/python benchmarks/vision_tracking.py --reacquire 40   # hide 1 s, reveal at a random pose
    .venv/bin/python benchmarks/vision_tracking.py --step 120       # Vision.step() in the caller: latency 0 / worker thread
    .venv/bin/python benchmarks/vision_tracking.py --whole-run 5    # experiment 1, 10 s, the Vision settings in turn
    .venv/bin/python benchmarks/vision_tracking.py --whole-run 3 --short 3   # ... and the worker's CPU per simulated s

Accuracy: the same random poses as ``vision_frame.py --accuracy`` (seed 7, each body alone, 0.5-1.5 m, >= 2
markers visible). Tracking needs a last estimate, so each pose is measured one frame after an estimate of
the pose 3 mm and 1 deg away (a random direction), as if the body had moved that much in one frame; the
same prior is given to the full-frame search, so the two differ only in where the detector looks. The fresh
full-frame column (no prior) is the one of docs/vision.md. Machines here are shared: compare figures from one
invocation.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from harness import ROOT, SCENARIOS, alternate, median, print_table, with_duration
from telecosim.models import vision as V
from telecosim.models.marker_detection import RenderedMarkerVision, random_facing_pose
from vision_frame import _stats, cell_scene, perturbed

DT = 1 / 30
BEHIND = np.diag([1.0, 1.0, 1.0, 1.0])
BEHIND[2, 3] = -10.0   # where the absent body is: behind the camera


def moved(T, rng, dp=0.003, dr_deg=1.0):
    """T moved by dp [m] and turned by dr_deg about random directions."""
    u, w = rng.normal(size=3), rng.normal(size=3)
    out = T.copy()
    out[:3, :3] = cv2.Rodrigues((math.radians(dr_deg) * w / np.linalg.norm(w)).reshape(3, 1))[0] @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + dp * u / np.linalg.norm(u)
    return out


def accuracy(n: int, seed: int = 7) -> None:
    cases = {"full frame, fresh": dict(prior=False, track=False),
             "full frame, prior": dict(prior=True, track=False),
             "tracked, prior": dict(prior=True, track=True),
             "tracked, regions": dict(prior=True, track=True, render_regions=True),
             "tracked, regions, lean": dict(prior=True, track=True, render_regions=True, lean_tracking=True)}
    visions = {name: RenderedMarkerVision(seed=seed, roi_tracking=c["track"],
                                          render_regions=c.get("render_regions", False),
                                          lean_tracking=c.get("lean_tracking"))
               for name, c in cases.items()}
    print(f"{n} random poses per body (seed {seed}), each alone; prior = an estimate 3 mm / 1 deg off, one frame old")
    for which in ("gripper", "object"):
        k = 0 if which == "gripper" else 1
        layout = visions["tracked, prior"].gripper_layout if k == 0 else visions["tracked, prior"].object_layout
        rng, prior_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
        res = {name: ([], [], {}) for name in cases}
        searched = []
        for _ in range(n):
            T = random_facing_pose(rng, layout, V.CameraIntrinsics())
            T_prior = moved(T, prior_rng)
            poses = (T, None) if k == 0 else (None, T)
            for name, c in cases.items():
                vis = visions[name]
                vis.reset()
                if c["prior"]:
                    vis.prime(*((T_prior, BEHIND) if k == 0 else (BEHIND, T_prior)), t=0.0)
                m = vis.measure(*poses, t=DT)[k]
                E, E2, status = res[name]
                status[m.status] = status.get(m.status, 0) + 1
                if m.valid:
                    e = V.pose_error(m.T_cam_body, T)
                    E.append(e)
                    if m.n_markers >= 2:
                        E2.append(e)
                if c["track"] and not c.get("render_regions"):
                    searched.append(sum(w * h for _, _, w, h in vis.last_detections.rois) / (640 * 480))
        print(f"{which}: tracked frames searched {100 * np.median(searched):.0f} % of the image (median)")
        for name, (E, E2, status) in res.items():
            print(f"  {name:22s} >= 2 markers ({len(E2):3d}): {_stats(E2)}")
            print(f"  {'':22s} all valid   ({len(E):3d}): {_stats(E)}   statuses {dict(sorted(status.items()))}")


def speed(frames: int) -> None:
    """The cell scene of vision_frame.py (both bodies moving), the same frames to both, which goes first
    alternating; medians."""
    Tg0, To0 = cell_scene()
    visions = {"full frame": RenderedMarkerVision(seed=0), "tracked": RenderedMarkerVision(seed=0, roi_tracking=True),
               "tracked, regions": RenderedMarkerVision(seed=0, roi_tracking=True, render_regions=True),
               "tracked, regions, lean": RenderedMarkerVision(seed=0, roi_tracking=True, render_regions=True,
                                                              lean_tracking=True)}
    for v in visions.values():
        v.prime(Tg0, To0, 0.0)
    rng = np.random.default_rng(1)
    times = {name: {"render": [], "detect": [], "total": []} for name in visions}
    order = list(visions)
    for k in range(frames + 10):
        Tg, To = perturbed(Tg0, k, rng, 0.0), perturbed(To0, k, rng, 1.0)
        for name in order:
            visions[name].measure(Tg, To, (k + 1) * DT)
            if k >= 10:
                for part in ("render", "detect", "total"):
                    times[name][part].append(visions[name].last_timing[part])
        order = order[1:] + order[:1]
    print(f"{frames} frames of the cell scene, alternating, {cv2.getNumThreads()} OpenCV threads (medians, ms)")
    for name, t in times.items():
        print(f"  {name:22s}: render {1e3 * statistics.median(t['render']):.2f}  detect {1e3 * statistics.median(t['detect']):.2f}  frame {1e3 * statistics.median(t['total']):.2f}"
              f"  (p95 frame {1e3 * np.percentile(t['total'], 95):.2f})")


def reacquire(n: int, hidden_s: float = 1.0, within: int = 3) -> None:
    """The gripper seen at the cell's start pose, hidden for hidden_s, then shown at a random pose (>= 2
    markers visible, still): is it valid and right (< 2 mm, 0.5 deg) within `within` frames and after, or,
    10 frames on, valid and coarse (< 1 cm, 5 deg: a lone marker's weakly observable tilt), valid and wrong,
    or not valid?"""
    variants = {"old rule (prior_max_age inf)": dict(estimator_config=V.EstimatorConfig(prior_max_age=math.inf)),
                "new rule, full frame": {}, "new rule, tracked": dict(roi_tracking=True),
                "new rule, tracked, regions": dict(roi_tracking=True, render_regions=True),
                "new rule, tracked, regions, lean": dict(roi_tracking=True, render_regions=True, lean_tracking=True)}
    Tg0, To0 = cell_scene()
    rng = np.random.default_rng(5)
    reveals = [random_facing_pose(rng, V.gripper_layout(), min_visible=2) for _ in range(n)]
    hidden = round(hidden_s / DT)
    print(f"{n} reveals after {hidden_s} s hidden; outcome {within} frames after the reveal and 10 frames on")
    for name, kwargs in variants.items():
        counts = {"re-acquired, right": 0, "valid, coarse": 0, "valid but wrong": 0, "not valid": 0}
        for trial, T in enumerate(reveals):
            vis = RenderedMarkerVision(seed=trial, **kwargs)
            vis.prime(Tg0, To0, 0.0)
            vis.measure(Tg0, To0, 0.0)
            for k in range(1, hidden + 1):
                vis.measure(None, To0, k * DT)
            after = [vis.measure(T, To0, (hidden + 1 + k) * DT)[0] for k in range(10)]
            right = [m.valid and V.pose_error(m.T_cam_body, T)[0] < 2e-3
                     and V.pose_error(m.T_cam_body, T)[1] < math.radians(0.5) for m in after]
            if any(right[:within]) and all(right[right.index(True):]):
                counts["re-acquired, right"] += 1
            elif after[-1].valid:
                dp, dr = V.pose_error(after[-1].T_cam_body, T)
                counts["valid, coarse" if dp < 0.01 and dr < math.radians(5.0) else "valid but wrong"] += 1
            else:
                counts["not valid"] += 1
        print(f"  {name:34s} {counts}")


def step_cost(frames: int) -> None:
    """Vision.step() (the unit's code, in process, rendered mode) as its caller sees it, latency 0 and 1 (in
    the worker thread) alternating, with 20 ms of the caller's own work between the calls (sleep: it holds no GIL, so this is
    the best case for the overlap; the scenario timing of performance.md is the real one)."""
    from telecosim.fmus.robot_side.Vision.unit import Vision
    from telecosim.models.cell import CellConfig, initial_state
    from telecosim.models.poses import pose_vector
    cfg = CellConfig()
    st = initial_state(cfg)
    units = {}
    for latency in (0, 1):
        u = Vision(instance_name=f"v{latency}")
        for b, T in (("C", st.T_world_C), ("G", st.T_world_G), ("O", cfg.T_world_object())):
            setattr(u, f"p_W{b}", pose_vector(T)[:3])
            setattr(u, f"q_W{b}", pose_vector(T)[3:])
        u.latency_frames, u.worker_thread = latency, latency == 1
        u.setup()
        units[latency] = u
    times = {0: [], 1: []}
    for k in range(frames):
        for latency in ((0, 1) if k % 2 == 0 else (1, 0)):
            t0 = time.perf_counter()
            units[latency].step(k * DT, DT)
            times[latency].append(time.perf_counter() - t0)
            time.sleep(0.02)
    for u in units.values():
        u.teardown()
    print(f"Vision.step() in the caller's thread, {frames} frames each (medians): "
          + ", ".join(f"latency {n}: {1e3 * statistics.median(t[5:]):.2f} ms" for n, t in times.items()))


WHOLE_RUN_SETTINGS = {"render_regions false, cv_threads 0": "render_regions: false, cv_threads: 0",
                      "as shipped (render_regions, cv_threads 1)": "",
                      "lean_tracking": "lean_tracking: true",
                      "lean_tracking, full_search_every 30": "lean_tracking: true, full_search_every: 30"}


def one_run(seconds: float, vision_parameters: str) -> None:
    """Experiment 1 as shipped (worker 2), ``seconds`` simulated, with ``vision_parameters`` added to the Vision
    unit's; prints wall, loading, the master process's CPU and its children's (the worker's) CPU, in s."""
    import resource
    import tempfile

    from telecosim.orchestrator.core import execution as master
    from telecosim.orchestrator.core.recorder import Recorder
    from telecosim.orchestrator.front.runner import in_run_folder, load_scenario

    folder = Path(tempfile.mkdtemp())
    extra = [(r"worker: 2}", f"worker: 2, {vision_parameters}}}")] if vision_parameters else []
    scenario = load_scenario(with_duration(SCENARIOS / "experiment1.yaml", seconds, folder, extra))
    out = folder / "run"
    out.mkdir()
    loading = {}
    load = master.Simulation.load

    def timed_load(self):
        t = time.perf_counter()
        load(self)
        loading["s"] = time.perf_counter() - t

    master.Simulation.load = timed_load
    c0, t0 = time.process_time(), time.perf_counter()
    summary = master.run(in_run_folder(scenario, out), [Recorder(out, scenario)])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert summary["completed"], summary["error"]
    print(f"{wall:.3f} {loading['s']:.3f} {cpu:.3f} {children.ru_utime + children.ru_stime:.3f}")


def whole_run(repeats: int, seconds: float = 10.0, short: float | None = None) -> None:
    """Each setting in a fresh process, the settings in turn, ``repeats`` rounds; medians. ``short``: each round
    also runs ``short`` simulated seconds, and the worker's CPU per simulated second is the difference of the
    two runs' (its start-up and the set-up's first frame cancel)."""
    import subprocess

    def run(parameters: str, s: float) -> list[float]:
        out = subprocess.run([sys.executable, __file__, "--one-run", str(s), parameters], check=True,
                             capture_output=True, text=True, cwd=ROOT, encoding="utf-8").stdout.split()
        return [float(x) for x in out[-4:]]

    def both(parameters: str) -> list[float]:
        long = run(parameters, seconds)
        return long + (run(parameters, short) if short is not None else [])

    figures = alternate({name: (lambda _, p=parameters: both(p)) for name, parameters in WHOLE_RUN_SETTINGS.items()},
                        repeats)
    rows = []
    for name, runs in figures.items():
        wall, loading, cpu, child = (median(runs, k) for k in range(4))
        row = [name, f"{wall:.2f}", f"{seconds / wall:.2f}x", f"{loading:.2f}", f"{cpu:.2f}", f"{child:.2f}"]
        if short is not None:
            per_s = statistics.median((r[3] - r[7]) / (seconds - short) for r in runs)
            row += [f"{1e3 * per_s:.0f}", f"{1e3 * per_s * DT:.2f}"]
        rows.append(row + [", ".join(f"{r[0]:.2f}" for r in runs)])
    extra = ["worker ms / sim. s", "ms / frame"] if short is not None else []
    print_table(["Vision setting", "wall", "real time", "loading", "master CPU", "worker CPU", *extra, "walls"], rows,
                f"experiment 1, {seconds} s simulated, worker 2, {repeats} rounds alternating (medians; s)"
                + (f"; per simulated second: the {seconds} s run minus a {short} s one" if short is not None else ""))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--accuracy", type=int, metavar="N")
    ap.add_argument("--speed", type=int, metavar="N")
    ap.add_argument("--reacquire", type=int, metavar="N")
    ap.add_argument("--step", type=int, metavar="N")
    ap.add_argument("--whole-run", type=int, metavar="N", help="experiment 1, N rounds of the settings")
    ap.add_argument("--short", type=float, metavar="S", help="with --whole-run: also runs of S simulated seconds, "
                                                             "for the worker's CPU per simulated second")
    ap.add_argument("--seconds", type=float, default=10.0, help="with --whole-run: simulated seconds")
    ap.add_argument("--one-run", nargs=2, metavar=("SECONDS", "PARAMETERS"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one_run:
        return one_run(float(a.one_run[0]), a.one_run[1])
    if a.whole_run:
        return whole_run(a.whole_run, a.seconds, a.short)
    if not any((a.accuracy, a.speed, a.reacquire, a.step)):
        ap.error("choose --accuracy, --speed, --reacquire, --step or --whole-run")
    for flag, fn in ((a.accuracy, accuracy), (a.speed, speed), (a.reacquire, reacquire), (a.step, step_cost)):
        if flag:
            fn(flag)


if __name__ == "__main__":
    main()
