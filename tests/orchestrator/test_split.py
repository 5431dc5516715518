"""Split execution (orchestrator/split/, docs/split.md): two processes over UDP on 127.0.0.1.

- bit-identity with the single process (haptic loop; a short experiment 1 over delayed links);
- a cut that would need a zero-delay exchange is refused, with a message naming link and channel;
- the wire format round-trips;
- a side that dies or stalls is noticed, the run stops, keeps its data, names the side; no process or
  temporary folder is left behind.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.split import SplitError, plan_split, run_split_in_memory
from telecosim.orchestrator.split import protocol as P
from telecosim.orchestrator.split.run import run_split_to_folder

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def _experiment1(duration=1.0, **channels):
    raw = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    raw["channels"] = channels or {
        "uplink": {"delay": 0.002},
        "downlink": {"delay": 0.003, "jitter": 0.001, "loss": {"model": "bernoulli", "p": 0.1}}}
    return load_scenario(raw, origin=SCENARIOS / "experiment1.yaml")


def _haptic(duration=None):
    raw = yaml.safe_load((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"))
    if duration is not None:
        raw["duration"] = duration
    return load_scenario(raw, origin=SCENARIOS / "haptic_loop.yaml")


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """The coordinator's temporary folders (and so its children's TMPDIR) in a folder of this test's own."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _assert_identical(single, split):
    assert split.summary["completed"], split.summary["error"]
    assert split.columns == single.columns
    assert split.data.shape == single.data.shape
    assert np.array_equal(split.data, single.data)
    assert split.summary["channels"] == single.summary["channels"]


def test_haptic_loop_split_is_bit_identical(private_tmp):
    """The scripted cue is played by the robot side over the 150 ms ± 20 ms bursty-loss link."""
    scenario = _haptic()
    plan = plan_split(scenario)
    assert plan.sides == {"operator": ["master", "pspm", "operator"], "robot": []}
    assert [lk.name for lk in plan.crossing()] == ["downlink.pspm.f"]
    _assert_identical(run_in_memory(scenario), run_split_in_memory(scenario))
    assert list(private_tmp.iterdir()) == []


def test_experiment1_split_is_bit_identical():
    """Both links cross, with delays of 6 ticks (one and two sender periods), jitter and loss."""
    scenario = _experiment1(1.0)
    plan = plan_split(scenario)
    assert plan.sides["robot"] == ["cell", "vision", "gripper", "camera", "cues"]
    assert {lk.name: lk.lookahead for lk in plan.crossing()} == {"uplink.gripper.lambda": 6, "downlink.pspm.f": 6}
    _assert_identical(run_in_memory(scenario), run_split_in_memory(scenario))


def test_zero_delay_crossing_is_refused():
    scenario = load_scenario(SCENARIOS / "experiment1.yaml")
    with pytest.raises(SplitError, match=r"link uplink\.gripper\.lambda .* channel 'uplink' .*zero-delay exchange"):
        plan_split(scenario)
    with pytest.raises(SplitError, match=r"connection master\.x_M -> operator\.x_M .* without a channel"):
        plan_split(_haptic(), sides={"a": ["master", "pspm"], "b": ["operator"]})
    jitter_eats_delay = _experiment1(1.0, uplink={"delay": 0.002, "jitter": 0.002}, downlink={"delay": 0.01})
    with pytest.raises(SplitError, match="uplink"):
        plan_split(jitter_eats_delay)
    cli = subprocess.run([sys.executable, "-m", "telecosim.orchestrator.split", "validate", str(SCENARIOS / "experiment1.yaml")],
                         capture_output=True, text=True, cwd=ROOT, encoding="utf-8")
    assert cli.returncode == 2 and "zero-delay exchange" in cli.stderr


def test_declared_sides_are_checked_against_the_units():
    """A scenario's ``sides:`` (read from the scenario text once scenario.py accepts the field) or the caller's."""
    scenario = load_scenario(SCENARIOS / "experiment1_delay100ms_loss10.yaml")
    scenario.raw["sides"] = {"op": ["master", "pspm", "operator"], "rob": ["cell", "vision", "gripper", "camera"]}
    with pytest.raises(SplitError, match=r"experiment1_delay100ms_loss10\.yaml:\d+: sides: units on no side: cues"):
        plan_split(scenario)
    scenario.raw["sides"]["rob"].append("cues")
    plan = plan_split(scenario)
    assert plan.declared and plan.names == ["op", "rob"]
    assert plan.describe()[0] == "split (declared):"
    with pytest.raises(SplitError, match="'nobody' is not a unit"):
        plan_split(scenario, sides={"a": ["nobody"], "b": []})


def test_packet_format_round_trips():
    token = bytes(range(1, 17))
    data = P.pack(P.SAMPLE, link=3, seq=17, tick=-1 + 2**40, values=[1.5, -2.0, np.pi], wall=12.25, token=token)
    assert len(data) == 56 + 24 and data[:4] == b"TCS2" and data[40:56] == token
    msg = P.unpack(data)
    assert (msg.type, msg.link, msg.seq, msg.tick, msg.wall, msg.token) == (P.SAMPLE, 3, 17, 2**40 - 1, 12.25, token)
    assert np.array_equal(msg.payload, [1.5, -2.0, np.pi])
    assert P.unpack(P.pack(P.PROGRESS, tick=-1, counts=[0, 5])).payload == [0, 5]
    assert P.unpack(P.pack(P.FAILED, text="unit 'x' failed")).payload == "unit 'x' failed"
    with pytest.raises(P.ProtocolError):
        P.unpack(b"XXXX" + data[4:])


def _kill_later(side, sig, delay, pids):
    def on_started(procs):
        pids.extend(sp.proc.pid for sp in procs.values())
        def act():
            time.sleep(delay)
            if procs[side].proc.poll() is None:
                os.kill(procs[side].proc.pid, sig)
        threading.Thread(target=act, daemon=True).start()
    return on_started


def test_a_side_that_dies_is_named_and_nothing_is_left(tmp_path, private_tmp):
    scenario = _haptic(duration=400.0)            # long enough to be killed in the middle
    t0 = time.monotonic()
    pids = []
    out = tmp_path / "run"
    out.mkdir()
    meta = run_split_to_folder(scenario, out, ["test"], plots=False, peer_timeout=1.0,
                               on_started=_kill_later("robot", signal.SIGKILL, 3.0, pids))
    assert time.monotonic() - t0 < 20
    assert not meta["completed"]
    assert meta["failed_side"] == "robot", (meta["error"], meta["split"]["sides"])
    assert "robot side died (killed by SIGKILL)" in meta["error"]
    operator = meta["split"]["sides"]["operator"]
    assert operator["blame"] == "robot" and not operator["completed"]
    assert meta["rows"] > 0                       # the operator side's data is kept, merged up to the common rows
    assert (out / "sides" / "operator" / "signals.arrows").stat().st_size > 0
    assert (out / "signals.arrows").is_file()
    assert len(pids) == 2 and not any(_alive(p) for p in pids)
    assert list(private_tmp.iterdir()) == []      # the killed side's FMU folder too


def test_a_stalled_side_is_noticed_within_the_peer_timeout(tmp_path, private_tmp):
    scenario = _haptic(duration=400.0)
    pids = []
    meta = run_split_to_folder(scenario, tmp_path, ["test"], plots=False, peer_timeout=1.0,
                               on_started=_kill_later("robot", signal.SIGSTOP, 3.0, pids))
    assert not meta["completed"]
    assert meta["failed_side"] == "robot"
    assert meta["error"].startswith("the robot side stalled: no message for 1.")
    assert meta["split"]["sides"]["operator"]["wall_time_s"] < 3.0 + 1.0 + 5.0
    assert not any(_alive(p) for p in pids)
    assert list(private_tmp.iterdir()) == []


def test_cli_exit_status_names_the_failed_side(tmp_path):
    """A run whose peer is killed exits 1 and says which side failed (the command line end to end)."""
    long_run = tmp_path / "haptic_long.yaml"
    long_run.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nname: haptic_long\nduration: 400.0\n", encoding="utf-8")
    code = ("import os, signal, sys, threading, time\n"
            "from telecosim.orchestrator.split import run as R\n"
            "orig = R.run_split\n"
            "def run_split(*a, **k):\n"
            "    k['on_started'] = lambda procs: threading.Timer(2.5, os.kill, (procs['robot'].proc.pid, signal.SIGKILL)).start()\n"
            "    return orig(*a, **k)\n"
            "R.run_split = run_split\n"
            "from telecosim.orchestrator.split.__main__ import main\n"
            f"sys.argv = ['x', 'run', {str(long_run)!r}, '--out', {str(tmp_path / 'run')!r}, '--no-plots', '--peer-timeout', '1']\n"
            "sys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60, encoding="utf-8")
    assert done.returncode == 1, done.stderr
    assert "split run failed: the robot side died" in done.stderr


# ------------------------------------------------------------------ real time and the device bridge

def _simulated_device(duration):
    proc = subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.split.device", "simulate", "--duration",
                             str(duration)], stdout=subprocess.PIPE, text=True, cwd=ROOT, encoding="utf-8")
    line = proc.stdout.readline()
    assert line.startswith("DEVICE PORT "), line
    return proc, int(line.split()[2])


def _experiment1_for_device(duration):
    raw = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    raw["units"]["vision"]["parameters"]["mode"] = 0          # projected corners: a light robot side
    raw["channels"] = {"uplink": {"delay": 0.002}, "downlink": {"delay": 0.002}}
    return load_scenario(raw, origin=SCENARIOS / "experiment1.yaml")


def test_simulated_device_drives_experiment1_in_real_time(tmp_path, private_tmp):
    """The device (another process, UDP) replaces Operator + MasterDevice; both sides pace themselves."""
    device, port = _simulated_device(60.0)
    try:
        meta = run_split_to_folder(_experiment1_for_device(2.0), tmp_path, ["test"], realtime=True, plots=False,
                                   device={"host": "127.0.0.1", "port": port, "timeout": 1.0})
    finally:
        device.kill()
        device.wait()
    assert meta["completed"], meta["error"]
    sides = meta["split"]["sides"]
    assert sides["operator"]["units"] == ["master", "pspm"]
    assert sides["operator"]["realtime"]["periods"] == 2000 and sides["robot"]["realtime"]["periods"] == 1000
    from telecosim.orchestrator.core.recorder import load_signals
    columns, data = load_signals(tmp_path)
    assert not any(c.startswith("operator.") for c in columns)
    x = data[:, columns.index("master.x_M[1]")]
    assert np.abs(x).max() > 1e-3                              # the simulated hand moved the device
    lam = data[:, columns.index("gripper.lambda[1]")]
    assert np.abs(lam).max() > 0                               # ... and the robot side got the command
    assert meta["channels"]["uplink.gripper.lambda"]["sent"] == 2000


def test_a_lost_device_stops_the_run_and_the_robot_holds(tmp_path, private_tmp):
    device, port = _simulated_device(2.5)                      # the device goes away after 2.5 s
    try:
        meta = run_split_to_folder(_experiment1_for_device(30.0), tmp_path, ["test"], realtime=True, plots=False,
                                   device={"host": "127.0.0.1", "port": port, "timeout": 0.5})
    finally:
        device.kill()
        device.wait()
    assert not meta["completed"]
    assert meta["failed_side"] == "operator"
    assert "sent no state" in meta["error"] and "force set to zero" in meta["error"]
    robot = meta["split"]["sides"]["robot"]
    assert not robot["completed"] and robot["blame"] == "operator"
    assert robot["simulated_time_s"] < 30.0                      # it stopped: the robot holds where it was


def test_the_cli_runs_split_and_refuses_a_zero_delay_cut(tmp_path, project_fmus, capsys):
    """`telecosim run --split` (orchestrator/front/cli.py) and `validate` showing the cut."""
    from telecosim.orchestrator.front.cli import main
    assert main(["validate", str(SCENARIOS / "haptic_loop.yaml")]) == 0
    assert "split (inferred from the channels)" in capsys.readouterr().out
    short = tmp_path / "short.yaml"
    short.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.5\n", encoding="utf-8")
    assert main(["run", str(short), "--split", "--out", str(tmp_path / "run"), "--quiet", "--no-plots",
                 "--format", "csv"]) == 0
    assert (tmp_path / "run" / "signals.csv").is_file() and (tmp_path / "run" / "sides" / "robot" / "signals.arrows").is_file()
    assert main(["run", str(SCENARIOS / "experiment1.yaml"), "--split", "--out", str(tmp_path / "e1"), "--quiet"]) == 2
    assert "zero" in capsys.readouterr().err.lower() and not (tmp_path / "e1").exists()
