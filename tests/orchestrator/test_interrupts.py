"""Signals from outside end a run cleanly: exit 1, data kept and marked, no traceback, nothing left behind."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def start_run(tmp_path, duration=3600.0):      # long: the native loop runs the haptic side at > 100x real time
    scenario = tmp_path / "long.yaml"
    scenario.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nduration: {duration}\n", encoding="utf-8")
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = {**os.environ, "TMPDIR": str(temp)}
    proc = subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.front.cli", "run", str(scenario), "--out",
                             str(tmp_path / "run"), "--quiet", "--no-plots"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8")
    return proc, tmp_path / "run", temp


def wait_for_rows(run_dir, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    recording = run_dir / "signals.arrows"
    while time.monotonic() < deadline:
        if recording.is_file() and recording.stat().st_size > 200_000:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    raise AssertionError("the run recorded nothing")


@pytest.mark.parametrize("signum, word", [(signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM"),
                                          (signal.SIGHUP, "SIGHUP")])
def test_a_signal_mid_run_keeps_the_data_and_exits_1(tmp_path, project_fmus, signum, word):
    proc, run_dir, temp = start_run(tmp_path)
    wait_for_rows(run_dir, proc)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err
    meta = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))
    assert meta["completed"] is False and word in meta["error"]
    from telecosim.orchestrator.core.recorder import load_signals
    _, rows = load_signals(run_dir)
    assert len(rows) > 100
    last_time = rows[-1, 0]
    assert abs(last_time - meta["simulated_time_s"]) < 0.011, "every recorded row up to the stop is on disk"
    assert not list(temp.iterdir()), "the extracted FMUs are removed"


def test_a_signal_during_start_up_exits_1_without_a_traceback(tmp_path, project_fmus):
    proc, _, temp = start_run(tmp_path)
    time.sleep(0.5)           # loading the scenario and the FMUs
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, (out, err)
    assert "Traceback" not in err


def test_a_signal_inside_a_deferred_hand_over_is_raised_when_it_completes():
    from telecosim.orchestrator.core import interrupts
    steps = []
    with pytest.raises(interrupts.Interrupted, match="SIGINT"):
        with interrupts.handled():
            with interrupts.deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)             # the handler has run by now: it must not have raised
                steps.append("the rest of the hand-over")
    assert steps == ["the rest of the hand-over"]
    with interrupts.handled():               # nothing left pending for the next one
        with interrupts.deferred():
            pass
