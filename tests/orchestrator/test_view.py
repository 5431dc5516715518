"""The Rerun export of a run (issue 17): read back with the SDK's own reader, the expected entities and
timestamps; ``telecosim view``; the message without rerun-sdk."""
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.front import cli
from telecosim.orchestrator.post import view
from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.runner import load_scenario, run_to_folder

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def rr():
    return pytest.importorskip("rerun")


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory, project_fmus):
    """1 s of experiment 1 with a camera frame saved every 15 published frames: two (t = 0 and 0.467 s; the
    frame taken at 0.967 s would be published at 1.0 s, the run's end: one frame of latency)."""
    out = tmp_path_factory.mktemp("view_run")
    scenario = load_scenario({"extends": str(ROOT / "scenarios" / "experiment1.yaml"), "duration": 1.0,
                              "units": {"vision": {"parameters": {"save_every": 15}}}}, origin=out / "short.yaml")
    meta = run_to_folder(scenario, out, ["test"], plots=False)
    assert meta["completed"], meta.get("error")
    return out


def _read(rr, path):
    """entity -> list of sim_time values [s] (None for static rows), through rerun's RrdReader."""
    reader = rr.chunk.RrdReader(path)
    assert len(reader.recordings()) == 1
    times = defaultdict(list)
    for chunk in reader.stream():
        if chunk.is_static:
            times[chunk.entity_path] += [None] * chunk.num_rows
            continue
        batch = chunk.to_record_batch()
        ns = batch.column(view.TIMELINE).cast("int64").to_numpy()
        times[chunk.entity_path] += list(ns / 1e9)
    return times


def test_the_recording_reads_back_with_entities_and_timestamps(rr, robot_run, tmp_path):
    path = view.export_run(robot_run, tmp_path / "run.rrd")
    times = _read(rr, path)
    columns, data = load_signals(robot_run)
    t = data[:, 0]
    # every recorded signal, every sample
    for label in {c.split("[")[0] for c in columns[1:]}:
        unit, var = label.split(".", 1)
        assert np.allclose(sorted(times[f"/signals/{unit}/{var}"]), t, atol=1e-9), label
    # the arms' link frames and the rest of the 3-D content, every 0.05 s
    pose_t = np.round(np.arange(0.0, 1.0 + 1e-9, 0.05), 9)
    links = [f"/world/gripper_arm/{f}" for f in ("base_link", "link1", "link6", "gripper_tcp")] + \
            [f"/world/camera_arm/{f}" for f in ("link3", "camera_optical")]
    for entity in links + ["/world/camera", "/world/gripper/s", "/world/gripper/s_d", "/world/gripper/cues",
                           "/world/camera/image/p", "/world/gripper_arm/skeleton"]:
        timed = sorted(x for x in times[entity] if x is not None)
        assert np.allclose(timed, pose_t, atol=1e-9), entity
    for static in ("/world/table", "/world/object", "/world/camera/image/p_d"):
        assert times[static] and all(x is None for x in times[static]), static
    # the saved camera images at their times, with the pinhole (static) on the same entity
    images = sorted(x for x in times["/world/camera/image"] if x is not None)
    saved = sorted(float(f.stem.split("_t")[-1]) for f in (robot_run / "frames").glob("frame_*.png"))
    assert len(saved) == 2 and np.allclose(images, saved, atol=1e-9)
    assert None in times["/world/camera/image"]


def test_the_link_poses_are_the_forward_kinematics(rr, robot_run, tmp_path):
    from telecosim.orchestrator.post.animation import CellGeometry
    path = view.export_run(robot_run, tmp_path / "run.rrd")
    columns, data = load_signals(robot_run)
    q_G = data[:, [columns.index(f"cell.q_G[{i}]") for i in range(1, 7)]]
    p_WG = data[:, [columns.index(f"cell.p_WG[{i}]") for i in range(1, 4)]]
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path == "/world/gripper_arm/gripper_tcp" and not chunk.is_static:
            batch = chunk.to_record_batch()
            name = next(n for n in batch.schema.names if n.endswith("translation"))
            xyz = np.array(batch.column(name).to_pylist()).reshape(-1, 3)
            k = np.round(batch.column(view.TIMELINE).cast("int64").to_numpy() / 1e7).astype(int)   # 0.01 s rows
            assert np.allclose(xyz, p_WG[k], atol=1e-6), "the TCP of the URDF FK is where DART had it"
            geo = CellGeometry()
            T = geo.link_poses(geo.base_G, q_G[k[-1]], ("gripper_tcp",))[0]
            assert np.allclose(T[:3, 3], xyz[-1])
            return
    pytest.fail("no gripper_tcp transforms in the recording")


def test_a_run_without_a_robot_side_gets_its_signals_only(rr, tmp_path):
    scenario = load_scenario({"extends": str(ROOT / "scenarios" / "haptic_loop.yaml"), "duration": 0.2},
                             origin=tmp_path / "short.yaml")
    run = tmp_path / "haptic"
    run.mkdir()
    assert run_to_folder(scenario, run, ["test"], plots=False)["completed"]
    times = _read(rr, view.export_run(run))
    signals = [e for e in times if e.startswith("/signals/")]
    rows = len(load_signals(run)[1])
    assert len(signals) > 3 and all(len(times[e]) == rows for e in signals)
    assert not [e for e in times if e.startswith("/world")]


def test_telecosim_view_writes_the_recording_and_says_how_to_open_it(rr, robot_run, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli.main(["view", str(robot_run), "--no-open"]) == 0
    out = capsys.readouterr().out
    assert (robot_run / view.RECORDING_FILE).is_file()
    assert f"recording: {robot_run / view.RECORDING_FILE}" in out and "open it with:" in out


def test_without_rerun_sdk_view_says_what_to_install(tmp_path, monkeypatch, capsys):
    (tmp_path / "signals.csv").write_text("time\n0\n", encoding="utf-8")
    monkeypatch.setitem(sys.modules, "rerun", None)      # import rerun -> ImportError
    assert cli.main(["view", str(tmp_path)]) == 2
    assert "pip install 'telecosim[view]'" in capsys.readouterr().err
    assert not (tmp_path / view.RECORDING_FILE).exists()
