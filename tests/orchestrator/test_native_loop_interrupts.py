"""A signal while the C loop steps Python units (orchestrator/core/native_loop): the run ends as interrupted.

The handler runs inside a Python unit's code, called from the C loop; the stretch runs under
``interrupts.deferred``, so the handler only notes the signal, the stretch and its rows' hand-over
complete, and the run stops at the stretch's end with every row up to there kept.
"""
import os
import re
import signal
import threading
from pathlib import Path

import pytest

from telecosim.orchestrator.core import interrupts, native_loop
from telecosim.orchestrator.core.execution import run
from telecosim.orchestrator.core.recorder import MemoryRecorder
from telecosim.orchestrator.front.runner import in_run_folder, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module", autouse=True)
def library(project_fmus):
    path, _ = native_loop.build()
    return path


def experiment1(tmp_path, seconds: float) -> Path:
    """Experiment 1 as shipped (rendered images, Vision worker 2), ``seconds`` long."""
    text = re.sub(r"^duration:.*$", f"duration: {seconds}", (SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"),
                  count=1, flags=re.M)
    path = tmp_path / "experiment1.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def recorded_run(path: Path, native: bool, monkeypatch=None, interrupt_in_stretch=None):
    """(summary, rows, the stretches (n0, n1) the C loop ran); SIGINT to this process 20 ms
    into stretch number ``interrupt_in_stretch``."""
    scenario = load_scenario(path)
    recorder = MemoryRecorder(scenario)
    stretches = []
    if monkeypatch is not None:
        def counted(self, n0, n1, run=native_loop.NativeLoop.run):
            stretches.append((n0, n1))
            if len(stretches) == interrupt_in_stretch:
                threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT)).start()
            return run(self, n0, n1)
        monkeypatch.setattr(native_loop.NativeLoop, "run", counted)
    with interrupts.handled():
        summary = run(in_run_folder(scenario, None), [recorder], native_loop=native)
    return summary, recorder.data, stretches


def test_a_signal_during_a_stretch_with_python_units_ends_the_run_at_the_stretch_end(tmp_path, monkeypatch):
    path = experiment1(tmp_path, 0.6)
    summary, rows, stretches = recorded_run(path, True, monkeypatch, interrupt_in_stretch=3)
    assert summary["native_loop"]["units"] == ["master", "pspm", "operator", "cell", "vision", "gripper",
                                               "camera", "cues"]
    assert summary["completed"] is False and summary["failed_unit"] is None
    assert summary["error"] == "interrupted by the user (SIGINT)"
    ticks_done = round(summary["simulated_time_s"] / load_scenario(path).base_step)
    assert ticks_done == stretches[-1][1] and len(stretches) >= 3, "stopped where a stretch ended"
    assert ticks_done < 1800
    python, python_rows, _ = recorded_run(path, False)
    assert python["completed"]
    kept = len(rows)
    assert kept == ticks_done // 30 + 1, "every row up to the stop (one per 10 ms, and t = 0)"
    assert rows.tobytes() == python_rows[:kept].tobytes(), "the rows before the stop are the Python loop's"
