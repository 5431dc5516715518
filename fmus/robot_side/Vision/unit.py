"""Adapter of the marker-based pose measurement (telecosim.models.vision, telecosim.models.marker_detection) to an FMU."""
import dataclasses
import math
from collections import deque
from pathlib import Path

import numpy as np

from telecosim.fmus.fmi_python.pyunit import ParameterError, PyUnit, UnitError
# module level, not in setup(): the FMU's entry module imports unit code in isolation from its own
# bundle, and only then; a later import would find the host's packages (or nothing)
from telecosim.models.frame_pipeline import (FrameError, FramePipeline, ProcessFramePipeline, WorkerProcess,
                                             WorkerSetupError)
from telecosim.models.lazy import lazy_module
from telecosim.models.marker_detection import RenderedMarkerVision, draw_detections
from telecosim.models.poses import inverse, is_orientation, pose_vector, transform_from_pose
from telecosim.models.vision import EstimatorConfig, PoseMeasurement, ProjectedCornerVision

cv2 = lazy_module("cv2")   # imported on first use (models/lazy.py)

_POSE_INPUTS = ("p_WC", "q_WC", "p_WG", "q_WG", "p_WO", "q_WO")


def _camera_poses(p_WC, q_WC, p_WG, q_WG, p_WO, q_WO):
    """True ᶜT_G and ᶜT_O from the world poses of the camera, the gripper and the object."""
    T_WC_inv = inverse(transform_from_pose(p_WC, q_WC))
    return T_WC_inv @ transform_from_pose(p_WG, q_WG), T_WC_inv @ transform_from_pose(p_WO, q_WO)


class VisionFrames:
    """The whole measuring vision object of one run: the vision model (with its estimators, noise stream and
    tracker state) and the saving of frames. Built from the unit's parameters, in the unit's process or in
    the worker process (worker = 2). A frame is saved when it is published, ``latency_frames`` frames after
    it was measured (the frames still in the pipeline at the end are not saved)."""

    def __init__(self, mode, blur_px, noise_std, noise_px, seed, track, full_search_every, occlusion,
                 save_every, frames_dir, latency_frames, render_regions=False, cv_threads=0,
                 polish_steps=EstimatorConfig.polish_steps, lean_tracking=False):
        if mode == 1 and cv_threads > 0:   # the process computing the frames (the worker's with worker 2)
            cv2.setNumThreads(cv_threads)
        estimator = EstimatorConfig(polish_steps=polish_steps)
        if mode == 1:
            self.vision = RenderedMarkerVision(blur_px=blur_px, noise_std=noise_std, seed=seed,
                                               roi_tracking=track, full_search_every=full_search_every,
                                               render_regions=render_regions, estimator_config=estimator,
                                               lean_tracking=bool(lean_tracking))
        else:
            self.vision = ProjectedCornerVision(noise_px=noise_px, seed=seed, occlusion=occlusion,
                                                estimator_config=estimator)
        self._frames_dir = None
        if mode == 1 and save_every > 0 and frames_dir:
            self._frames_dir = Path(frames_dir)
            self._frames_dir.mkdir(parents=True, exist_ok=True)
        self._save_every = save_every
        self._latency = latency_frames
        self._frame_count = 0
        self._measured = 0        # frames measured so far (the prime's is frame 0)
        self._unsaved = deque()   # measured frames to save once published: (t, gripper, obj, frame, detections)

    def prime(self, t, T_CG, T_CO):
        """Initialise the model-based trackers on the true poses, then measure (and save) the frame of t."""
        self.vision.gripper_estimator.set_estimate(T_CG, t)
        self.vision.object_estimator.set_estimate(T_CO, t)
        return self._measure(t, T_CG, T_CO, latency=0)

    def measure(self, t, T_CG, T_CO):
        """The two measurements of the frame of time t (published ``latency_frames`` frames later)."""
        return self._measure(t, T_CG, T_CO, self._latency)

    # worker 2: what crosses the pipe is plain data (dicts of built-ins and arrays): inside an FMU the parent
    # does not know the bundled modules by name (imported in isolation), so it could not unpickle their classes
    def prime_plain(self, t, T_CG, T_CO):
        return tuple(map(dataclasses.asdict, self.prime(t, T_CG, T_CO)))

    def measure_plain(self, t, T_CG, T_CO):
        return tuple(map(dataclasses.asdict, self.measure(t, T_CG, T_CO)))

    def _measure(self, t, T_CG, T_CO, latency):
        if self._will_save(self._measured):   # a saved frame is a whole image (render_regions renders parts)
            gripper, obj = self.vision.measure(T_CG, T_CO, t, whole_frame=True)
        else:
            gripper, obj = self.vision.measure(T_CG, T_CO, t)
        self._measured += 1
        if self._frames_dir is not None:
            self._unsaved.append((t, gripper, obj, self.vision.last_frame, self.vision.last_detections))
            while len(self._unsaved) > latency:
                self._save_frame(*self._unsaved.popleft())
        return gripper, obj

    def _will_save(self, index):
        """Is the frame measured ``index``-th (0 = the prime's) saved once published?"""
        return self._frames_dir is not None and index % self._save_every == 0

    def _save_frame(self, t, gripper, obj, frame, detections):
        self._frame_count += 1
        if not self._will_save(self._frame_count - 1):
            return
        image = draw_detections(frame, detections, [gripper, obj], self.vision.intrinsics)
        cv2.imwrite(str(self._frames_dir / f"frame_{self._frame_count - 1:06d}_t{t:08.3f}.png"), image)


def _measurements(plain):
    """The (gripper, object) PoseMeasurements of what :meth:`VisionFrames.measure_plain` returned."""
    return tuple(PoseMeasurement(**fields) for fields in plain)


WORKERS = {0: "within the step", 1: "a worker thread", 2: "a worker process"}


class Vision(PyUnit):
    def setup(self):
        self._discard_pipeline()
        try:
            self._check_parameters()
            worker = self._worker()
        except ParameterError:
            self._stop_early_worker()
            raise
        settings = dict(mode=self.mode, blur_px=self.blur_px, noise_std=self.noise_std, noise_px=self.noise_px,
                        seed=self.seed, track=self.track, full_search_every=self.full_search_every,
                        render_regions=self.render_regions, cv_threads=self.cv_threads, occlusion=self.occlusion,
                        save_every=self.save_every, frames_dir=self.frames_dir, latency_frames=self.latency_frames,
                        polish_steps=self.polish_steps, lean_tracking=self.lean_tracking)
        if self.latency_frames and worker == 2:
            self._frames = None
            self._pipeline = self._start_process(settings)
        else:
            self._stop_early_worker()         # started for parameters set before these
            self._frames = VisionFrames(**settings)
            if self.latency_frames:
                self._pipeline = FramePipeline(self._frames.measure, self.latency_frames, threaded=worker == 1)
        self._t_published = 0.0
        if not all(map(is_orientation, (self.q_WC, self.q_WG, self.q_WO))):
            self.valid_G = self.valid_O = False   # no scene yet (a master initializing with zeros)
            return
        # A model-based tracker is initialised on the scene before the run: prime it with the true
        # poses, then take the first frame.
        T_CG, T_CO = self._true_poses()
        self.true_cam_p_G, self.true_cam_p_O = T_CG[:3, 3], T_CO[:3, 3]
        if self._frames is None:
            gripper, obj = _measurements(self._call_worker("prime_plain", 0.0, T_CG, T_CO))
        else:
            gripper, obj = self._frames.prime(0.0, T_CG, T_CO)
        self._publish(gripper, obj, 0.0)

    def _worker(self):
        """0 = in the step, 1 = thread, 2 = process; worker_thread = true is worker 1 (kept for old scenarios)."""
        if self.worker_thread and self.worker not in (0, 1):
            raise ParameterError("worker_thread", f"is true (worker 1) but worker is {self.worker}: set one of them")
        return 1 if self.worker_thread else self.worker

    # -- worker 2: the process is started as soon as the parameters ask for it (fmi2EnterInitializationMode,
    # or an Integer set in initialization mode: worker, latency_frames), so that its start-up (the interpreter,
    # numpy, OpenCV, this module) overlaps what the master does before fmi2ExitInitializationMode; setup builds
    # the vision object in it and waits for that. Parameters that no longer ask for it stop it.
    def enter_initialization_mode(self):
        super().enter_initialization_mode()
        self._start_worker_early()

    def set_integer(self, vrs, values):
        super().set_integer(vrs, values)
        if self.__dict__["_pyunit_in_init"]:
            self._start_worker_early()

    def _wants_worker_process(self):
        return self.latency_frames > 0 and self.worker == 2 and not self.worker_thread

    def _start_worker_early(self):
        d = self.__dict__
        try:
            if not self._wants_worker_process():
                self._stop_early_worker()
            elif d.get("_early_worker") is None and d.get("_pipeline") is None:
                d["_early_worker"] = WorkerProcess(*self._worker_module(), label=self._worker_label())
        except Exception:  # noqa: BLE001 - setup starts it again and reports the error (WorkerSetupError: 'worker')
            pass

    def _stop_early_worker(self):
        worker = self.__dict__.pop("_early_worker", None)
        if worker is not None:
            worker.stop()

    def _worker_module(self):
        """The directory holding this unit's top-level package (the FMU's resources), or None where the package
        is the installed one (a checkout), and the module: the bundled modules are not in sys.modules after the
        FMU's isolated import, so by its folder."""
        module = type(self).__module__
        root = type(self)._pyunit_dir.parents[module.count(".") - 1]
        return (root if (root / module.partition(".")[0]).is_dir() else None), module

    def _worker_label(self):
        return f"Vision {self.instance_name!r}"

    def _start_process(self, settings):
        root, module = self._worker_module()
        try:
            return ProcessFramePipeline(root, module, "VisionFrames", settings, self.latency_frames,
                                        method="measure_plain", decode=_measurements,
                                        label=self._worker_label(), worker=self.__dict__.pop("_early_worker", None),
                                        timeout=self.worker_timeout)
        except WorkerSetupError as exc:
            raise ParameterError("worker", f"2 (a worker process) cannot be used here: {exc}") from exc
        except FrameError as exc:
            raise UnitError(f"the worker process did not start: {exc}") from exc

    def _call_worker(self, name, t, *args):
        try:
            return self._pipeline.call(name, t, *args)
        except FrameError as exc:
            raise UnitError(str(exc)) from exc

    @property
    def worker_pid(self):
        """The worker process's pid (worker = 2 with latency > 0; also started, not yet set up), else None."""
        d = self.__dict__
        return getattr(d.get("_pipeline"), "pid", None) or getattr(d.get("_early_worker"), "pid", None)

    def _check_parameters(self):
        for name in ("noise_px", "blur_px", "noise_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(name, f"must be >= 0, got {value}")
        if self.mode not in (0, 1):
            raise ParameterError("mode", f"must be 0 (projected corners) or 1 (rendered images), got {self.mode}")
        if self.polish_steps < 0:
            raise ParameterError("polish_steps", f"must be >= 0, got {self.polish_steps}")
        if self.save_every < 0:
            raise ParameterError("save_every", f"must be >= 0, got {self.save_every}")
        if self.full_search_every < 0:
            raise ParameterError("full_search_every", f"must be >= 0 (frames; 0 = search the whole image only "
                                                      f"when a body is lost), got {self.full_search_every}")
        if self.latency_frames < 0:
            raise ParameterError("latency_frames", f"must be >= 0 (frames of processing latency), "
                                                   f"got {self.latency_frames}")
        if not (math.isfinite(self.worker_timeout) and self.worker_timeout > 0):
            raise ParameterError("worker_timeout", f"must be a positive, finite number of seconds (how long to wait "
                                                   f"for the worker process), got {self.worker_timeout}")
        if self.cv_threads < 0:
            raise ParameterError("cv_threads", f"must be >= 0 (OpenCV threads; 0 = OpenCV's default), "
                                               f"got {self.cv_threads}")
        if self.worker not in WORKERS:
            raise ParameterError("worker", "must be " + ", ".join(f"{k} ({v})" for k, v in WORKERS.items())
                                 + f", got {self.worker}")

    def _hold(self, h):
        """No valid scene: nothing measured, the outputs held and marked invalid, older by the step."""
        self.valid_G = self.valid_O = False
        self.age_G += h
        self.age_O += h

    def _true_poses(self):
        return _camera_poses(*(getattr(self, name) for name in _POSE_INPUTS))

    def step(self, t, h):
        if not all(map(is_orientation, (self.q_WC, self.q_WG, self.q_WO))):
            self._hold(h)           # no scene yet: a master that steps before its first exchange feeds zeros
            return
        if self.latency_frames:
            self._step_delayed(t)
        else:
            self._step_now(t)

    def _step_now(self, t):
        T_CG, T_CO = self._true_poses()
        self.true_cam_p_G, self.true_cam_p_O = T_CG[:3, 3], T_CO[:3, 3]
        self._publish(*self._frames.measure(t, T_CG, T_CO), 0.0)

    # -- latency > 0: the frame of time t is computed (in a worker, with worker 1 or 2) and published
    # latency_frames steps later
    def _step_delayed(self, t):
        T_CG, T_CO = self._true_poses()   # new arrays: the inputs may change while the worker runs
        self.true_cam_p_G, self.true_cam_p_O = T_CG[:3, 3], T_CO[:3, 3]
        try:
            due = self._pipeline.step(t, (T_CG, T_CO))
        except FrameError as exc:
            raise UnitError(str(exc)) from exc
        if due is None:   # the pipeline is filling: the outputs held, older by the time elapsed
            self.age_G += t - self._t_published
            self.age_O += t - self._t_published
        else:
            t_frame, (gripper, obj) = due
            self._publish(gripper, obj, t - t_frame)
        self._t_published = t

    def _discard_pipeline(self):
        pipeline = self.__dict__.pop("_pipeline", None)
        if pipeline is not None:
            pipeline.discard()

    def _stop_workers(self):
        try:
            self._stop_early_worker()
        finally:
            self._discard_pipeline()

    def teardown(self):
        self._stop_workers()

    def __del__(self):   # fmi2FreeInstance / fmi2Reset drop the instance: wait for the worker
        try:
            self._stop_workers()
        except Exception:  # noqa: BLE001 - nothing to report to at this point
            pass

    # -- outputs
    def _publish(self, gripper, obj, delay):
        """The two measurements as outputs; ``delay`` [s]: time since the frame was taken (added to the ages)."""
        for suffix, m in (("G", gripper), ("O", obj)):
            age = float(m.age) + delay if np.isfinite(m.age) else 1e9
            err = float(m.reprojection_error_px) if np.isfinite(m.reprojection_error_px) else 0.0
            self._publish_pose(suffix, m.T_cam_body, bool(m.valid), age, int(m.n_markers), err)

    def _publish_pose(self, suffix, T_cam_body, valid, age, n_markers, reprojection):
        pose = pose_vector(T_cam_body)
        setattr(self, f"cam_p_{suffix}", pose[:3])
        setattr(self, f"cam_q_{suffix}", pose[3:])
        setattr(self, f"valid_{suffix}", valid)
        setattr(self, f"age_{suffix}", age)
        setattr(self, f"markers_{suffix}", n_markers)
        setattr(self, f"reprojection_{suffix}", reprojection)
