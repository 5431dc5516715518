"""The split run's front ends (orchestrator/split/: __main__.py, options.py, run.py, side.py and device.py's
main): every option checked before anything is written (exit 2), a run from any folder, the sides running
exactly the scenario the coordinator recorded, an interrupt told as an interrupt (exit 1, data kept) and
the side or device started by hand failing with a message, never a traceback. Two processes talk over
127.0.0.1 only; every wait is bounded.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.core.recorder import load_signals
from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.split.run import run_split_in_memory, run_split_to_folder

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
HAPTIC = SCENARIOS / "haptic_loop.yaml"
PY = sys.executable


def _short_haptic(folder: Path, duration=0.3, name="haptic_short") -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(f"extends: {HAPTIC}\nname: {name}\nduration: {duration}\nplots: []\n", encoding="utf-8")
    return path


def _cli(args, cwd, timeout=120, **kw):
    return subprocess.run([PY, *args], capture_output=True, text=True, encoding="utf-8", cwd=cwd,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)}, **kw)


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text(encoding="utf-8").rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# ------------------------------------------------------------------ from any folder

def test_split_run_with_a_relative_out_from_another_folder(tmp_path, project_fmus, monkeypatch):
    """`telecosim run --split --out rel` and `python -m telecosim.orchestrator.split run` (default runs/) run from a
    folder that is not the repository: the sides (which run in the repository) write where the user said."""
    from telecosim.orchestrator.front.cli import main
    scenario = _short_haptic(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(scenario), "--split", "--out", "rel", "--quiet", "--no-plots"]) == 0
    assert (tmp_path / "rel" / "signals.arrows").is_file()
    assert (tmp_path / "rel" / "sides" / "operator" / "result.json").is_file()
    done = _cli(["-m", "telecosim.orchestrator.split", "run", scenario.name, "--no-plots"], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1 and (runs[0] / "signals.arrows").is_file()
    assert json.loads((runs[0] / "metadata.json").read_text(encoding="utf-8"))["completed"]


# ------------------------------------------------------------------ what was recorded is what runs

def _base(k_m, duration):
    return (f"extends: {HAPTIC}\nduration: {duration}\nunits:\n  master:\n    parameters: {{K_M: {k_m}}}\n"
            f"  pspm:\n    parameters: {{K_M: {k_m}}}\n")


def test_the_sides_run_the_scenario_as_recorded_not_as_edited_since(tmp_path, project_fmus):
    """A base the scenario extends, edited after the coordinator read it: the sides run what it read
    (and recorded in metadata.json), not the file as it is when they start."""
    base = tmp_path / "base.yaml"
    base.write_text(_base(40.0, 0.4), encoding="utf-8")
    top = tmp_path / "top.yaml"
    top.write_text("extends: base.yaml\nname: edited\nplots: []\n", encoding="utf-8")
    scenario = load_scenario(top)
    assert scenario.units["master"].values["K_M[1]"] == 40.0
    base.write_text(_base(80.0, 0.2), encoding="utf-8")          # the edit, during start-up
    out = tmp_path / "run"
    out.mkdir()
    meta = run_split_to_folder(scenario, out, ["test"], plots=False)
    assert meta["completed"], meta["error"]
    assert meta["duration_s"] == 0.4 and meta["simulated_time_s"] == pytest.approx(0.4)
    columns, data = load_signals(out)
    single = run_in_memory(scenario)                             # K_M = 40, 0.4 s: what was recorded
    assert columns == single.columns and np.array_equal(data, single.data)


# ------------------------------------------------------------------ interrupts and blame

def test_sigterm_to_the_coordinator_is_an_interrupt_not_a_side_failure(tmp_path, project_fmus):
    """Twice: the second while the sides are being stopped cuts nothing short (metadata, data, reaping)."""
    long_run = _short_haptic(tmp_path, duration=400.0, name="haptic_long")
    out = tmp_path / "run"
    proc = subprocess.Popen([PY, "-m", "telecosim.orchestrator.split", "run", str(long_run), "--out", str(out), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8", cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        sides = _children(proc.pid)
        assert len(sides) == 2
        time.sleep(3.0)                                # both sides running
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)               # a second one, while the sides are stopped
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert "terminated (SIGTERM)" in err and "operator side" not in err and "Traceback" not in err
    meta = json.loads((out / "metadata.json").read_text(encoding="utf-8"))
    assert not meta["completed"] and meta["interrupted"]
    assert meta["error"] == "terminated (SIGTERM)" and meta["failed_side"] is None
    assert meta["rows"] > 0                            # the data so far is kept
    assert not any(_alive(p) for p in sides)


def _robot_scenario(duration):
    raw = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    raw["units"]["vision"]["parameters"]["mode"] = 0          # projected corners: the units, not the renderer
    raw["channels"] = {"uplink": {"delay": 0.002}, "downlink": {"delay": 0.003}}
    return load_scenario(raw, origin=SCENARIOS / "experiment1.yaml")


def test_a_stalled_robot_side_is_blamed_not_the_unit_its_stop_lands_in(tmp_path, project_fmus):
    """The robot side hangs inside a Python unit's step (its Vision worker process stopped with SIGSTOP, so
    the Vision step waits for its frame): its peer times out, the coordinator stops it (STOP, its own
    SIGTERM), and that SIGTERM lands in the Vision step, which pythonfmu turns into the unit's failure.
    The run still names the stall of the robot side, not a failure of the unit."""
    pids, workers = [], []

    def stop_the_worker(robot_pid):
        time.sleep(4.0)
        workers.extend(_children(robot_pid))
        for pid in workers:
            os.kill(pid, signal.SIGSTOP)

    def on_started(procs):
        pids.extend(sp.proc.pid for sp in procs.values())
        threading.Thread(target=stop_the_worker, args=(procs["robot"].proc.pid,), daemon=True).start()
    scenario = _robot_scenario(60.0)
    assert scenario.units["vision"].values["worker"] == 2
    try:
        meta = run_split_to_folder(scenario, tmp_path, ["test"], plots=False, peer_timeout=1.0, on_started=on_started)
        left = [pid for pid in workers if _alive(pid)]     # issue 24: the stopped worker outlived the run
    finally:
        for pid in workers:                          # a stopped worker is this test's to end
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert workers, "the Vision unit had no worker process"
    assert not meta["completed"]
    assert meta["failed_side"] == "robot" and meta["failed_unit"] is None, meta["error"]
    assert meta["error"].startswith("the robot side stalled: no message for 1."), meta["error"]
    robot = meta["split"]["sides"]["robot"]
    assert robot["stopped_from_outside"] and robot["failed_unit"] is None, robot["error"]
    assert not any(_alive(p) for p in pids)
    assert not left, f"the robot side's worker process {left} outlived the run"


# ------------------------------------------------------------------ options: exit 2, nothing written

BAD_OPTIONS = [
    (["--device", "foo"], "--device"),
    (["--device", "127.0.0.1:99999"], "--device"),
    (["--device", "127.0.0.1:0"], "--device"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-timeout", "nan"], "--device-timeout"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-timeout", "0"], "--device-timeout"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-timeout", "-0.1"], "--device-timeout"),
    (["--device-timeout", "0.5"], "--device"),                           # a device timeout without a device
    (["--device-force-limit", "5"], "--device"),                         # a force limit without a device
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "nan"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "inf"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "0"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "-2"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "1,2"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "1,2,3,0"], "--device-force-limit"),
    (["--realtime", "--device", "127.0.0.1:47000", "--device-force-limit", "x"], "--device-force-limit"),
    (["--peer-timeout", "nan"], "--peer-timeout"),
    (["--peer-timeout", "inf"], "--peer-timeout"),
    (["--peer-timeout", "0"], "--peer-timeout"),
    (["--peer-timeout", "-3"], "--peer-timeout"),
    (["--rt-priority", "50"], "--realtime"),                             # not applied to an unpaced run
    (["--nice", "-5"], "--realtime"),
    (["--realtime", "--rt-priority", "0"], "--rt-priority"),
    (["--realtime", "--rt-priority", "1000"], "--rt-priority"),
    (["--realtime", "--rt-priority", "x"], "--rt-priority"),
    (["--realtime", "--nice", "40"], "--nice"),
    (["--sides", "operator"], "--sides"),
]


def _call(main, argv):
    try:
        return main(argv)
    except SystemExit as e:                              # argparse
        return e.code


@pytest.mark.parametrize("front", ["telecosim run --split", "python -m telecosim.orchestrator.split run"])
@pytest.mark.parametrize("extra,named", BAD_OPTIONS, ids=[" ".join(o) for o, _ in BAD_OPTIONS])
def test_bad_split_options_exit_2_and_write_nothing(front, extra, named, tmp_path, monkeypatch, capsys, project_fmus):
    from telecosim.orchestrator.front.cli import main as telecosim
    from telecosim.orchestrator.split.__main__ import main as split_main
    scenario = _short_haptic(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = set(tmp_path.iterdir())
    if front.startswith("telecosim"):
        code = _call(telecosim, ["run", str(scenario), "--split", "--quiet", "--out", "run", *extra])
    else:
        code = _call(split_main, ["run", str(scenario), "--out", "run", *extra])
    err = capsys.readouterr().err
    assert code == 2, err
    assert named in err and "Traceback" not in err
    assert set(tmp_path.iterdir()) == before                # no run folder, no runs/


def test_split_options_without_split_are_refused(tmp_path, monkeypatch, capsys, project_fmus):
    from telecosim.orchestrator.front.cli import main
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(_short_haptic(tmp_path)), "--peer-timeout", "5", "--quiet"]) == 2
    assert "--peer-timeout" in capsys.readouterr().err and not (tmp_path / "runs").exists()


def test_the_python_api_refuses_the_same_options(tmp_path, project_fmus):
    from telecosim.errors import BadInput
    scenario = load_scenario(_short_haptic(tmp_path))
    out = tmp_path / "run"
    out.mkdir()
    for kwargs in ({"peer_timeout": float("nan")}, {"peer_timeout": 0}, {"init_timeout": -1}, {"rt_priority": 50},
                   {"realtime": True, "nice": 99}, {"device": {"host": "127.0.0.1", "port": 47000,
                                                                "timeout": float("nan")}}):
        with pytest.raises(BadInput):
            run_split_to_folder(scenario, out, ["test"], plots=False, **kwargs)
        with pytest.raises(BadInput):
            run_split_in_memory(scenario, **kwargs)
    assert list(out.iterdir()) == []


@pytest.mark.skipif(not shutil.which("setpriv"), reason="needs setpriv (util-linux) to drop CAP_SYS_NICE")
def test_an_rt_priority_that_cannot_be_applied_is_reported(tmp_path, project_fmus):
    """Without CAP_SYS_NICE (dropped with setpriv, so as root too) SCHED_FIFO is refused by the kernel:
    the run says so on stderr as soon as the side has started, and in metadata.json."""
    scenario = _short_haptic(tmp_path, duration=0.3)
    out = tmp_path / "run"
    done = _cli(["-m", "telecosim.orchestrator.front.cli", "run", str(scenario), "--split", "--realtime", "--rt-priority", "50",
                 "--out", str(out), "--quiet", "--no-plots"], cwd=tmp_path, timeout=120) \
        if os.geteuid() != 0 else \
        subprocess.run(["setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", PY, "-m", "telecosim.orchestrator.front.cli",
                        "run", str(scenario), "--split", "--realtime", "--rt-priority", "50", "--out", str(out),
                        "--quiet", "--no-plots"], capture_output=True, text=True, encoding="utf-8", cwd=tmp_path,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert "warning: the operator side runs without --rt-priority 50 (SCHED_FIFO): " in done.stderr, done.stderr
    assert ("warning: the robot side runs without SCHED_FIFO 49 (--rt-priority 50: the robot side runs one below): "
            in done.stderr), done.stderr
    meta = json.loads((out / "metadata.json").read_text(encoding="utf-8"))
    assert any("--rt-priority 50" in w for w in meta["warnings"])
    assert "policy_error" in meta["split"]["sides"]["operator"]["scheduling"]


# ------------------------------------------------------------------ a side and a device started by hand

def _busy_port():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock, sock.getsockname()[1]


def _side_config(tmp_path, **extra):
    config = {"side": "operator", "side_dir": str(tmp_path / "op"), "scenario": {"path": str(HAPTIC)},
              "token": "5a" * 16, **extra}
    path = tmp_path / "side.json"
    path.write_text(json.dumps(config), encoding="utf-8")
    return path


def test_a_side_started_by_hand_reports_bad_input_without_a_traceback(tmp_path, project_fmus):
    busy, port = _busy_port()
    try:
        cases = {"not JSON": ("{side: operator", "not a JSON configuration"),
                 "a port out of range": (_side_config(tmp_path, port=99999).read_text(encoding="utf-8"), "port: expected a UDP port"),
                 "a busy port": (_side_config(tmp_path, port=port).read_text(encoding="utf-8"), "Address already in use"),
                 "a NaN peer timeout": (_side_config(tmp_path, peer_timeout=float("nan")).read_text(
                     encoding="utf-8"), "peer-timeout"),
                 "no side": (json.dumps({"side_dir": "x", "scenario": {}}), "side: expected")}
        for what, (text, message) in cases.items():
            config = tmp_path / "config.json"
            config.write_text(text, encoding="utf-8")
            done = _cli(["-m", "telecosim.orchestrator.split.side", str(config)], cwd=tmp_path, timeout=60)
            assert done.returncode == 2, (what, done.stderr)
            assert message in done.stderr and "Traceback" not in done.stderr, (what, done.stderr)
            assert not (tmp_path / "op").exists(), what
        done = _cli(["-m", "telecosim.orchestrator.split.side", str(tmp_path / "missing.json")], cwd=tmp_path, timeout=60)
        assert done.returncode == 2 and "missing.json" in done.stderr and "Traceback" not in done.stderr
    finally:
        busy.close()


def test_ctrl_c_stops_a_side_started_by_hand_cleanly(tmp_path, project_fmus):
    proc = subprocess.Popen([PY, "-m", "telecosim.orchestrator.split.side", str(_side_config(tmp_path))], cwd=tmp_path,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            encoding="utf-8", env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        lines = [proc.stdout.readline()]
        while not lines[-1].startswith("PORT ") and lines[-1] and len(lines) < 3:
            lines.append(proc.stdout.readline())
        assert lines[-1].startswith("PORT "), lines        # it waits for PEER on stdin now
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1 and "Traceback" not in err and "interrupted by the user (SIGINT)" in err, err
    result = json.loads((tmp_path / "op" / "result.json").read_text(encoding="utf-8"))
    assert result["error"] == "interrupted by the user (SIGINT)" and not result["completed"]


def test_the_simulated_device_reports_bad_options_a_busy_port_and_ctrl_c(tmp_path):
    busy, port = _busy_port()
    try:
        for args, message, code in [(["--port", "99999"], "--port", 2), (["--port", "x"], "--port", 2),
                                    (["--port", str(port)], "Address already in use", 2),
                                    (["--duration", "nan"], "--duration", 2), (["--duration", "-1"], "--duration", 2),
                                    (["--stats", str(tmp_path / "no" / "s.json")], "--stats", 2)]:
            done = _cli(["-m", "telecosim.orchestrator.split.device", "simulate", *args], cwd=tmp_path, timeout=60)
            assert done.returncode == code and message in done.stderr, (args, done.stderr)
            assert "Traceback" not in done.stderr, (args, done.stderr)
    finally:
        busy.close()
    proc = subprocess.Popen([PY, "-m", "telecosim.orchestrator.split.device", "simulate"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, encoding="utf-8", env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert proc.stdout.readline().startswith("DEVICE PORT ")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1 and "Traceback" not in err and "interrupted by the user (SIGINT)" in err, err
    assert list(tmp_path.iterdir()) == []


# An import that waits (numpy's, the first heavy one), saying so: Ctrl-C then lands in the module imports.
SLOW_IMPORT = '''\
import os, sys, time
class _Slow:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy" and "SLOW_IMPORT_MARKER" in os.environ:
            open(os.environ.pop("SLOW_IMPORT_MARKER"), "w").close()
            time.sleep(60)
        return None
sys.meta_path.insert(0, _Slow())
'''


@pytest.mark.parametrize("command", [["telecosim.orchestrator.split.side", "config.json"],
                                     ["telecosim.orchestrator.split.device", "simulate"]], ids=["side", "device"])
def test_ctrl_c_during_the_imports_of_a_hand_started_side_or_device_is_one_line(tmp_path, command):
    """issue 24: it showed Python's traceback (the KeyboardInterrupt in an import), before main() runs."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(SLOW_IMPORT, encoding="utf-8")
    marker = tmp_path / "importing"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), str(ROOT)]), "SLOW_IMPORT_MARKER": str(marker)}
    proc = subprocess.Popen([PY, "-m", *command], cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, encoding="utf-8", env=env)
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err
    assert err == f"python -m {command[0]}: interrupted by the user (SIGINT): stopped\n", err
    assert out == "" and sorted(p.name for p in tmp_path.iterdir()) == ["hook", "importing"]
