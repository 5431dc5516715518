name: Vision
kind: python
description: >-
  Marker-based pose measurement at the camera rate (30 Hz) in the calibrated camera (640x480, px 868,
  py 869, u0 315, v0 254). mode 1 (default): a grayscale frame is rendered from the true poses
  (shaded bodies, printed ArUco markers, blur, sensor noise), the markers are detected with OpenCV's
  ArucoDetector and refined to the true edges; mode 0: the marker corners are projected directly and
  pixel noise is added (fast). Both poses are then estimated by multi-marker PnP (SQPnP + LM). A body
  that is not seen keeps its last estimate (valid = false, age grows). With latency_frames = 0 each step
  measures the frame taken at its start (the estimate is one camera period old when read); with
  latency_frames = n > 0 the step at t takes the frame of t (in a worker thread or process that runs
  while the other units step, with worker 1 or 2) and the step at t + n h publishes it, its ages counted from t.
default_step: 0.03333333333333333
default_stop: 10.0
variables:
  - {name: mode, type: Integer, causality: parameter, start: 1, description: "1 = rendered images + ArUco detection, 0 = projected corners + pixel noise"}
  - {name: noise_px, type: Real, causality: parameter, start: 0.3, unit: px, description: "mode 0: standard deviation of the corner noise per pixel coordinate"}
  - {name: blur_px, type: Real, causality: parameter, start: 0.8, unit: px, description: "mode 1: optical blur (Gaussian sigma)"}
  - {name: noise_std, type: Real, causality: parameter, start: 2.0, unit: "1", description: "mode 1: sensor noise, standard deviation in grey levels (0-255)"}
  - {name: save_every, type: Integer, causality: parameter, start: 0, description: "mode 1: save every n-th frame with detections and estimated axes drawn as PNG into frames_dir (0 = none)"}
  - {name: frames_dir, type: String, causality: parameter, start: "", relative_to: run_folder, description: "folder for the saved frames; a scenario names it inside the run folder (e.g. frames), the runner passes its full path; empty = save none"}
  - {name: seed, type: Integer, causality: parameter, start: 0, description: seed of the pixel noise (the orchestrator defaults it from the scenario seed)}
  - {name: latency_frames, type: Integer, causality: parameter, start: 1, min: 0, description: "processing latency in camera frames (steps): the frame of time t (computed in a worker with worker 1 or 2) is published by the step at t + latency_frames h, ages counted from t; 0 = computed and published within the step at t"}
  - {name: worker, type: Integer, causality: parameter, start: 0, min: 0, max: 2, description: "with latency_frames > 0, where each frame is computed: 0 = within the step that takes it, 1 = in a worker thread while the other units step, 2 = in a worker process (the whole vision object lives there, started at setup, stopped at terminate/reset); the outputs and saved frames are the same bit for bit, only the speed differs"}
  - {name: worker_thread, type: Boolean, causality: parameter, start: false, description: "deprecated (a warning at validate and run): write worker = 1 instead. true = worker 1 (a worker thread), kept for older scenarios; contradicts worker = 2"}
  - {name: worker_timeout, type: Real, causality: parameter, start: 60.0, min: 0.001, unit: s, description: "worker 2: how long a step (or setup) waits for the worker process's reply before the process counts as stalled: it is killed and the step fails naming this unit (a frame takes 10-40 ms, the start-up 0.2-2 s)"}
  - {name: track, type: Boolean, causality: parameter, start: true, description: "mode 1: detect the markers only in regions predicted from each body's last estimate (its marker corners projected, grown by 20 px and 25 %), the whole image when a body was lost and every full_search_every frames; false = the whole image every frame"}
  - {name: full_search_every, type: Integer, causality: parameter, start: 10, min: 0, description: "with track: search the whole image every n-th frame (0 = only when a body was lost)"}
  - {name: render_regions, type: Boolean, causality: parameter, start: true, description: "mode 1 with track: on a frame searched only in the predicted regions, blur, add noise to and round only those regions (grown by 6 px); the rest of that frame is the noise-free background without the bodies. Frames searched whole and saved frames are rendered whole. false = every frame rendered whole (the frames, and results, of before this switch, bit for bit)"}
  - {name: lean_tracking, type: Boolean, causality: parameter, start: false, description: "mode 1 with track: on a frame searched only in the predicted regions, threshold with ArUco's 5 and 15 px windows only (not also 25): one thresholding and contour pass less; frames searched whole are computed in full. Cheaper frames, other results (within the accuracy bounds of docs/vision.md); false = the frames and results of before this switch, bit for bit"}
  - {name: cv_threads, type: Integer, causality: parameter, start: 1, min: 0, description: "mode 1: OpenCV's threads in the process that computes the frames (the worker process with worker 2, else the master's process, where it is set for the whole process); 0 = OpenCV's default (one per core). The frames and results are the same bit for bit for any value; 1 keeps a worker process from competing with the master for the cores"}
  - {name: polish_steps, type: Integer, causality: parameter, start: 4, min: 0, description: "Gauss-Newton steps on the reprojection error after OpenCV's LM refinement of each pose (which stops up to ~3e-7 short of the minimum, at a point the BLAS kernel's rounding moves); 4 reach the minimum within ~1e-14 on any CPU. 0 = the LM's result (the results before this parameter)"}
  - {name: occlusion, type: Boolean, causality: parameter, start: true, description: hide markers occluded by the other body}
  - {name: p_WC, type: Real, causality: input, size: 3, start: 0.0, unit: m, description: true camera position in the world}
  - {name: q_WC, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "true camera orientation in the world, quaternion (w, x, y, z)"}
  - {name: p_WG, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.0], unit: m, description: true gripper TCP position in the world}
  - {name: q_WG, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "true gripper orientation in the world, quaternion (w, x, y, z)"}
  - {name: p_WO, type: Real, causality: input, size: 3, start: [0.0, 0.0, 1.4], unit: m, description: true object position in the world}
  - {name: q_WO, type: Real, causality: input, size: 4, start: [1.0, 0.0, 0.0, 0.0], unit: "1", description: "true object orientation in the world, quaternion (w, x, y, z)"}
  - {name: cam_p_G, type: Real, causality: output, size: 3, unit: m, description: estimated gripper (TCP) position in the camera frame}
  - {name: cam_q_G, type: Real, causality: output, size: 4, unit: "1", description: "estimated gripper orientation in the camera frame, quaternion (w, x, y, z)"}
  - {name: cam_p_O, type: Real, causality: output, size: 3, unit: m, description: estimated object position in the camera frame}
  - {name: cam_q_O, type: Real, causality: output, size: 4, unit: "1", description: "estimated object orientation in the camera frame, quaternion (w, x, y, z)"}
  - {name: valid_G, type: Boolean, causality: output, description: the gripper was measured in the last frame}
  - {name: valid_O, type: Boolean, causality: output, description: the object was measured in the last frame}
  - {name: age_G, type: Real, causality: output, unit: s, description: age of the gripper estimate}
  - {name: age_O, type: Real, causality: output, unit: s, description: age of the object estimate}
  - {name: markers_G, type: Integer, causality: output, description: markers used for the gripper estimate}
  - {name: markers_O, type: Integer, causality: output, description: markers used for the object estimate}
  - {name: reprojection_G, type: Real, causality: output, unit: px, description: RMS reprojection error of the gripper estimate}
  - {name: reprojection_O, type: Real, causality: output, unit: px, description: RMS reprojection error of the object estimate}
  - {name: true_cam_p_G, type: Real, causality: output, size: 3, unit: m, description: ground truth gripper position in the camera frame (for results)}
  - {name: true_cam_p_O, type: Real, causality: output, size: 3, unit: m, description: ground truth object position in the camera frame (for results)}
