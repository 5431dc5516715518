"""Numbers computed from a run's recorded signals (the run summary).

Scenario form::

    summary:
      passivity: [master.work_human, master.kinetic_energy, master.spring_energy, layer.stored_energy]

Each key names one analysis of ANALYSES; its value lists the recorded signals
it reads. Nothing in the scenario is evaluated as code.
"""
from __future__ import annotations

import numpy as np

from telecosim.orchestrator.core.recorder import column_block  # noqa: F401 — the analyses' reader, re-exported
from telecosim.orchestrator.core.resolve import ANALYSIS_SIGNATURES as SIGNATURES  # noqa: F401 — re-exported
from telecosim.orchestrator.post.cue_terms_analysis import cue_terms


def passivity(columns, data, labels) -> dict:
    """Passivity at the operator port (docs/design.md §3.9), whatever the passivity layer:

    ∫₀ᵗ τ_h·ẋ dt ≥ −(½ẋ(0)ᵀMẋ(0) + ½‖x(0) − ȳ(0)‖²_K + E_L(0)) for all t, E_L the layer's stored energy
    (PSPM's reservoir). Returns the bound, the smallest margin (work − bound) and when it occurs, and the final
    E_L (under the key final_reservoir_J, which sweeps and docs read).
    """
    work, kinetic, spring, reservoir = (column_block(columns, data, lab)[:, 0] for lab in labels)
    bound = 0.0 - (kinetic[0] + spring[0] + reservoir[0])
    margin = work - bound
    k = int(np.argmin(margin))
    return {"bound_J": float(bound), "min_margin_J": float(margin[k]), "min_margin_time_s": float(data[k, 0]),
            "final_work_J": float(work[-1]), "final_reservoir_J": float(reservoir[-1]),
            "holds": bool(margin[k] >= -1e-9)}


def quat_matrices(q):
    """(N, 4) quaternions (w, x, y, z) -> (N, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)], axis=1)


def _fit_rate(t, err, start, stop_fraction=0.05, floor=0.0):
    """Least-squares slope of -log(err) from the first sample at or after `start` while err stays above
    max(stop_fraction * err(start), floor): the decay rate of a first-order transient [1/s] (nan if the
    window has fewer than 5 samples)."""
    i0 = int(np.searchsorted(t, start))
    e0 = err[i0]
    if not e0 > 0:
        return float("nan"), 0.0
    below = np.flatnonzero(err[i0:] <= max(stop_fraction * e0, floor))
    i1 = i0 + (int(below[0]) if below.size else len(err) - i0)
    if i1 - i0 < 5:
        return float("nan"), 0.0
    tt, ee = t[i0:i1], np.log(err[i0:i1])
    slope = np.polyfit(tt, ee, 1)[0]
    return float(-slope), float(t[i1 - 1] - t[i0])


def _phases(t, stage, index):
    """(k, i0, i1) per push k: the samples from its first recorded sample with push_stage > 0 to its last."""
    out = []
    for k in np.unique(index[stage > 0]).astype(int):
        rows = np.flatnonzero((index == k) & (stage > 0))
        out.append((k, int(rows[0]), int(rows[-1]) + 1))
    return out


def _push_cue_claims(f, x_d, a) -> dict:
    """Over the samples of a push with a cue: how often the cue opposes the command, and how often the
    largest cue is the commanded axis' (a >= 0). For a push of several axes at once (a < 0): the cue
    vector opposes the command vector (f . x_d < 0), and the largest cue is on an axis whose cue
    opposes that axis' command (the largest force felt resists the command)."""
    largest = np.argmax(np.abs(f), axis=1)
    if a >= 0:
        opposes = np.sign(f[:, a]) == -np.sign(x_d[:, a])
        on_commanded = largest == a
    else:
        opposes = np.einsum("ni,ni->n", f, x_d) < 0.0
        rows = np.arange(len(f))
        on_commanded = np.sign(f[rows, largest]) == -np.sign(x_d[rows, largest])
    return {"cue_largest_on_commanded_axis_fraction": float(np.mean(on_commanded)),
            "cue_opposes_command_fraction": float(np.mean(opposes)),
            "cue_max_N": [float(v) for v in np.abs(f).max(axis=0)]}


def _push_phases(get, spec, t, H, f, x_d, task, rows_after) -> list:
    """Per push of the Operator (signals push_stage, push_index, push_axis): the claims of Sect. IV per phase."""
    stage, index, axis_sig = (get(r)[:, 0] for r in ("push_stage", "push_index", "push_axis"))
    lam = get("lambda") if "lambda" in spec else None
    out = []
    for k, i0, i1 in _phases(t, stage, index):
        a = int(axis_sig[i0]) - 1                  # -1: a push of several axes at once
        pushing = np.arange(i0, i1)[np.isin(stage[i0:i1], (1, 2))]
        directions = np.sign(np.sign(x_d[pushing]).sum(axis=0)) if pushing.size else np.zeros(x_d.shape[1])
        cueing = pushing[H[pushing] > 0.0]
        row = {"push": int(k), "axis": int(a) + 1, "direction": int(directions[a]) if a >= 0 else 0,
               "t_start_s": float(t[i0]),
               "t_end_s": float(t[i1 - 1]), "H_start": float(H[i0]), "H_max": float(H[i0:i1].max()),
               "t_hold_s": (float(t[i0 + int(np.flatnonzero(stage[i0:i1] == 2)[0])])
                            if np.any(stage[i0:i1] == 2) else None),
               "H_end": float(H[i1 - 1]),
               "samples_with_cue": int(cueing.size)}
        if a < 0:
            row["directions"] = [int(v) for v in directions]
        if cueing.size:
            row.update(_push_cue_claims(f[cueing], x_d[cueing], a))
        if np.any(rows_after[i0:i1]):
            row["task_angle_max_deg"] = float(np.degrees(task[i0:i1][rows_after[i0:i1]].max()))
        letgo = np.arange(i0, i1)[stage[i0:i1] == 3]
        if letgo.size:
            window = float(spec.get("letgo_window", 3.0))
            j0 = int(letgo[0])
            j1 = min(int(np.searchsorted(t, t[j0] + window)), len(t) - 1)
            row["letgo_t_s"] = float(t[j0])
            row["letgo_H_before"] = float(H[j0])
            row["letgo_H_after"] = float(H[j1])
            row["letgo_H_ratio"] = float(H[j1] / H[j0]) if H[j0] > 0 else float("nan")
            mean_f = np.abs(f[letgo]).mean(axis=0)
            row["letgo_mean_abs_cue_N"] = [float(v) for v in mean_f]
            row["letgo_cues_by_size"] = [int(i) + 1 for i in np.argsort(-mean_f)]
            if lam is not None:
                mean_l = np.abs(lam[letgo]).mean(axis=0)
                row["letgo_mean_abs_lambda"] = [float(v) for v in mean_l]
                row["letgo_motions_by_size"] = [int(i) + 1 for i in np.argsort(-mean_l)]
        out.append(row)
    return out


def shared_control(columns, data, spec) -> dict:
    """The paper's claims as numbers (Sect. IV), from ground truth where it matters. (One function of
    about 80 lines on purpose: one entry per claim, in the paper's order, over the same masks.)

    - primary task: the angle between the true s = ^G P_O/|.| and s_d after `settle` s while the
      operator commands something (any |x_d| > 1 mm): max and 95th percentile;
    - camera task: the true image error |p - p_d| (normalized) after `settle`: max and 95th percentile;
    - cues vanish where H = 0 (largest |f| there);
    - near the limits (H > h_active) with one axis commanded, the cue on that axis opposes the command
      (fraction of samples), and is the largest cue (fraction);
    - after each let-go time: the fall of H over `letgo_window` s (ratio H(t+window)/H(t)).
    """
    get = lambda role: column_block(columns, data, spec[role])
    t = data[:, 0]
    settle = float(spec.get("settle", 2.0))
    after = t >= settle
    R_WG = quat_matrices(get("q_WG"))
    gP_O = np.einsum("nji,nj->ni", R_WG, get("p_WO") - get("p_WG"))       # R_WG^T (p_O - p_G)
    s = gP_O / np.linalg.norm(gP_O, axis=1, keepdims=True)
    s_d = np.asarray(spec.get("s_d", [0.0, 0.0, 1.0]), dtype=float)
    angle = np.arccos(np.clip(s @ s_d, -1.0, 1.0))
    x_d = get("x_d")
    commanding = np.any(np.abs(x_d) > 1e-3, axis=1)
    task = angle[after & commanding] if np.any(after & commanding) else angle[after]
    cam_G, cam_O = get("true_cam_p_G"), get("true_cam_p_O")
    p = np.column_stack([cam_O[:, :2] / cam_O[:, 2:3], cam_G[:, :2] / cam_G[:, 2:3]])
    image_error = np.linalg.norm(p - np.asarray(spec["p_d"], dtype=float), axis=1)[after]
    f, H = get("f"), get("H")[:, 0]
    idle = H == 0.0
    nan = float("nan")
    out = {
        "task_angle_max_deg": float(np.degrees(task.max())) if task.size else nan,
        "task_angle_p95_deg": float(np.degrees(np.percentile(task, 95))) if task.size else nan,
        "image_error_max": float(image_error.max()) if image_error.size else nan,
        "image_error_p95": float(np.percentile(image_error, 95)) if image_error.size else nan,
        "cue_max_where_H_zero_N": float(np.abs(f[idle]).max()) if np.any(idle) else 0.0,
        "samples_H_zero": int(idle.sum()),
    }
    single = np.sum(np.abs(x_d) > 1e-3, axis=1) == 1
    near = (H > float(spec.get("h_active", 0.05))) & single
    if np.any(near):
        axis = np.argmax(np.abs(x_d[near]), axis=1)
        rows = np.flatnonzero(near)
        cue = f[rows, axis]
        command = x_d[rows, axis]
        out["cue_opposes_command_fraction"] = float(np.mean(np.sign(cue) == -np.sign(command)))
        out["cue_largest_on_commanded_axis_fraction"] = float(np.mean(np.argmax(np.abs(f[rows]), axis=1) == axis))
        out["samples_near_limits"] = int(near.sum())
    # convergence of both visual tasks from the start (Fig. 7(a)/(b) transients), ground truth
    conv_end = float(spec.get("converge_until", settle))
    first_command = t[np.flatnonzero(commanding)[0]] if np.any(commanding) else t[-1]
    rest = (t >= conv_end) & (t < first_command)
    theta = 2.0 * np.tan(angle / 2.0)                     # first order: tan(theta/2) ~ exp(-k_G t)
    image_all = np.linalg.norm(p - np.asarray(spec["p_d"], dtype=float), axis=1)
    out["task_angle_start_deg"] = float(np.degrees(angle[0]))
    out["image_error_start"] = float(image_all[0])
    out["task_decay_rate"], out["task_fit_window_s"] = _fit_rate(t, theta, float(spec.get("fit_from", 0.1)),
                                                                  floor=float(spec.get("task_floor", 0.01)))
    out["image_decay_rate"], out["image_fit_window_s"] = _fit_rate(t, image_all, float(spec.get("fit_from", 0.1)),
                                                                    floor=float(spec.get("image_floor", 0.002)))
    if np.any(rest):
        out["task_residual_max_deg"] = float(np.degrees(angle[rest].max()))
        out["image_residual_max"] = float(image_all[rest].max())
    if "push_stage" in spec:
        out["phases"] = _push_phases(get, spec, t, H, f, x_d, angle, after)
        starts = [ph["H_start"] for ph in out["phases"]]
        out["pushes"] = len(starts)
        out["push_H_start_max"] = float(max(starts)) if starts else 0.0
    if "f_max" in spec:
        clipped = np.any(np.abs(f) >= float(spec["f_max"]) * (1.0 - 1e-12), axis=1)
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        out["cue_clip_time_s"] = float(clipped.sum() * dt)
        out["cue_clip_fraction"] = float(clipped.mean())
    if "limit" in spec:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        out["joint_clamp_time_s"] = float((get("limit")[:, 0] > 0.5).sum() * dt)
    window = float(spec.get("letgo_window", 3.0))
    for k, t0 in enumerate(spec.get("letgo", [])):
        i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t0 + window)
        i1 = min(i1, len(t) - 1)
        out[f"letgo{k + 1}_H_before"] = float(H[i0])
        out[f"letgo{k + 1}_H_after"] = float(H[i1])
        out[f"letgo{k + 1}_H_ratio"] = float(H[i1] / H[i0]) if H[i0] > 0 else float("nan")
    return out


def pspm(columns, data, labels) -> dict:
    """PSPM at work (docs/design.md §3): from y (the target set-position f/K_M), y_bar (rendered), scale
    (alpha of the last update) and the reservoir. The fraction of recorded samples in which PSPM
    attenuated (alpha < 1), the smallest alpha, and how much of the cue reached the operator:
    sum |y_bar| / sum |y| over the samples with a cue (1 = all of it)."""
    y, y_bar = column_block(columns, data, labels[0]), column_block(columns, data, labels[1])
    scale = column_block(columns, data, labels[2])[:, 0]
    reservoir = column_block(columns, data, labels[3])[:, 0]
    cue = np.linalg.norm(y, axis=1) > 0.0
    sent = float(np.abs(y[cue]).sum())
    return {"attenuated_fraction": float(np.mean(scale < 1.0 - 1e-12)),
            "attenuated_fraction_with_cue": float(np.mean(scale[cue] < 1.0 - 1e-12)) if np.any(cue) else 0.0,
            "min_scale": float(scale.min()),
            "cue_delivered_fraction": float(np.abs(y_bar[cue]).sum() / sent) if sent > 0 else 1.0,
            "max_abs_y_minus_y_bar": float(np.abs(y - y_bar).max()),
            "reservoir_min_J": float(reservoir.min()), "reservoir_final_J": float(reservoir[-1])}


# transparency: the roles of its mapping; strings are recorded signals, the delays numbers (s), a wall_* a signal or a
# number. ANALYSIS_SIGNATURES (the core's) requires cue and cue_rendered; each optional metric is asked for by its
# own roles (given one, give all) and reads x_M besides.
TRANSPARENCY_METRICS = {"position drift": ("x_remote", "position_delay"),
                        "wall stiffness": ("wall_stiffness", "wall_position", "wall_axis")}
TRANSPARENCY_OPTIONAL = {"position_delay"}
TRANSPARENCY_ROLES = {"cue", "cue_rendered", "cue_delay", "x_M"} | {r for g in TRANSPARENCY_METRICS.values() for r in g}


def delayed_rows(t, delay: float):
    """(rows, earlier): the samples k with t_k − delay within the recording, and the index of the sample held at
    t_k − delay (the last one at or before it: signals are held between samples). A delay that is a multiple of
    the recording interval maps sample k onto k − delay/interval exactly (the tolerance absorbs rounding)."""
    if delay < 0:
        raise ValueError(f"a delay must be >= 0 s, got {delay}")
    tol = 1e-6 * (float(np.median(np.diff(t))) if len(t) > 1 else 1.0)
    rows = np.flatnonzero(t - delay >= t[0] - tol)
    if not rows.size:
        raise ValueError(f"a delay of {delay} s is longer than the recording ({t[-1] - t[0]:g} s)")
    earlier = np.searchsorted(t, t[rows] - delay + tol, side="right") - 1
    return rows, earlier


def cue_tracking(t, cue, rendered, delay: float) -> dict:
    """The cue c the robot side sent against the cue c_r the device rendered, c_r(t) against c(t − T):
    share = Σ_k ‖c_r(k)‖₁ / Σ_k ‖c(k − T)‖₁ over the samples with a cue (c ≠ 0; 1: all of it rendered);
    error RMS = √(mean_k ‖c_r(k) − c(k − T)‖²) and its ratio to √(mean_k ‖c(k − T)‖²) (0: a perfect rendering)."""
    rows, earlier = delayed_rows(t, delay)
    sent, got = cue[earlier], rendered[rows]
    with_cue = np.any(sent != 0.0, axis=1)
    sent_l1 = float(np.abs(sent[with_cue]).sum())
    error_rms = float(np.sqrt(np.mean(np.sum((got - sent) ** 2, axis=1))))
    cue_rms = float(np.sqrt(np.mean(np.sum(sent ** 2, axis=1))))
    return {"cue_delivered_fraction": float(np.abs(got[with_cue]).sum()) / sent_l1 if sent_l1 > 0 else float("nan"),
            "cue_samples": int(with_cue.sum()),
            "cue_error_rms_N": error_rms, "cue_rms_N": cue_rms,
            "cue_error_ratio": error_rms / cue_rms if cue_rms > 0 else float("nan")}


def position_drift(t, x_M, x_remote, delay: float) -> dict:
    """How far the robot side's copy of the device position is from the device's, ‖x_remote(t) − x_M(t − T)‖₂:
    max and final (0 when the copy is the device position delayed by T)."""
    rows, earlier = delayed_rows(t, delay)
    drift = np.linalg.norm(x_remote[rows] - x_M[earlier], axis=1)
    return {"position_drift_max_m": float(drift.max()), "position_drift_final_m": float(drift[-1])}


def wall_stiffness(x_M, rendered, K_w: float, x_w: float, axis: int) -> dict:
    """The stiffness felt at a wall of stiffness K_w at x_w on `axis` (1-based): the least-squares slope of
    −c_r[axis] against the penetration p = x_M[axis] − x_w over the contact samples (p > 0), on the line through
    the origin (a wall exerts nothing at p = 0): K_felt = Σ p (−c_r) / Σ p². The ratio K_felt / K_w is 1 for a
    layer that renders the wall as the robot side computes it."""
    if not 1 <= axis <= x_M.shape[1]:
        raise ValueError(f"wall_axis must be in 1..{x_M.shape[1]}, got {axis}")
    p = x_M[:, axis - 1] - x_w
    contact = p > 0.0
    if not np.any(contact):
        raise ValueError(f"no contact: x_M[{axis}] never exceeds the wall position {x_w:g} m")
    pen, push = p[contact], -rendered[contact, axis - 1]
    felt = float(pen @ push / (pen @ pen))
    return {"wall_stiffness_felt_N_per_m": felt, "wall_stiffness_rendered_N_per_m": float(K_w),
            "wall_stiffness_ratio": felt / K_w if K_w > 0 else float("nan"), "wall_contact_samples": int(contact.sum()),
            "wall_penetration_max_m": float(pen.max())}


def transparency(columns, data, spec) -> dict:
    """What a passivity layer leaves of the robot side's cue (docs/stability.md, transparency metrics), from the
    contract's signals and the robot side's: the share of the cue rendered and the tracking error (cue,
    cue_rendered, cue_delay), the drift of the robot side's copy of the device position (x_M, x_remote,
    position_delay) and the stiffness felt at a wall (x_M, wall_stiffness, wall_position, wall_axis)."""
    unknown = sorted(set(spec) - TRANSPARENCY_ROLES)
    if unknown:
        raise ValueError(f"transparency: unknown role {unknown[0]!r} (roles: {', '.join(sorted(TRANSPARENCY_ROLES))})")
    get = lambda role: column_block(columns, data, spec[role])
    t = data[:, 0]
    out = cue_tracking(t, get("cue"), get("cue_rendered"), float(spec.get("cue_delay", 0.0)))
    for metric, roles in TRANSPARENCY_METRICS.items():
        if any(role in spec for role in roles):
            missing = [r for r in ("x_M",) + roles if r not in spec and r not in TRANSPARENCY_OPTIONAL]
            if missing:
                raise ValueError(f"transparency: the {metric} needs {', '.join(missing)} as well")
    if "x_remote" in spec:
        out.update(position_drift(t, get("x_M"), get("x_remote"), float(spec.get("position_delay", 0.0))))
    if "wall_stiffness" in spec:
        value = lambda role: float(get(role)[0, 0]) if isinstance(spec[role], str) else float(spec[role])
        out.update(wall_stiffness(get("x_M"), get("cue_rendered"), value("wall_stiffness"), value("wall_position"),
                                  int(value("wall_axis"))))
    return out


# What each analysis reads is checked before the run: SIGNATURES, keyed alike, is the core's (a scenario's
# summary is validated with the rest of it).
ANALYSES = {"passivity": passivity, "shared_control": shared_control, "pspm": pspm,
            "cue_terms": cue_terms,                # issue 18: the cue cost's terms
            "transparency": transparency}          # issue 27: what a passivity layer leaves of the cue


def summarize(scenario, columns, data) -> dict:
    """Run every analysis the scenario asks for; a missing signal is reported, not fatal."""
    out = {}
    spec = scenario.summary or {}
    for name, labels in spec.items():
        try:
            out[name] = ANALYSES[name](columns, data, labels)
        except (KeyError, IndexError, ValueError) as e:
            out[name] = {"error": str(e)}
    return out
