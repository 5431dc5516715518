"""Real time in a split run (docs/split.md, Real time): the priorities of the two sides and of the processes their
units start (the Vision worker), and the sides' pacers (their clocks, what they report of each period's work)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from telecosim.orchestrator.core.observers import RealtimePacer
from telecosim.orchestrator.front.runner import load_scenario
from telecosim.orchestrator.split import plan_split
from telecosim.orchestrator.split import run as R
from telecosim.orchestrator.split.side import FifoPacer, SleepingPacer, helper_priority

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def _can_use_sched_fifo() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


needs_fifo = pytest.mark.skipif(not _can_use_sched_fifo(), reason="SCHED_FIFO needs root or CAP_SYS_NICE")


def _experiment1(duration):
    raw = yaml.safe_load((SCENARIOS / "experiment1.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    return load_scenario(raw, origin=SCENARIOS / "experiment1.yaml")


def test_the_robot_side_runs_one_below_the_haptic_side_and_its_helpers_below_it():
    scenario = _experiment1(1.0)
    plan = plan_split(scenario, None, True)
    asked = R._scheduling(scenario, plan, True, False, 50, None)
    assert asked == {"operator": {"rt_priority": 50}, "robot": {"rt_priority": 49}}
    assert R._scheduling(scenario, plan, True, False, 1, None)["robot"] == {"rt_priority": 1}
    assert R._scheduling(scenario, plan, True, False, None, -5) == {"operator": {"nice": -5}, "robot": {}}
    assert [helper_priority({"rt_priority": p}) for p in (49, 2, 1, None)] == [48, 1, 0, 0]


_HELPERS = r"""
import json, os, subprocess, sys
from telecosim.orchestrator.split.side import apply_scheduling, schedule_helpers
done = apply_scheduling({"rt_priority": 20})
child = subprocess.Popen([sys.executable, "-c", "import threading, time; "
                          "threading.Thread(target=time.sleep, args=(30,), daemon=True).start(); "
                          "print('up', flush=True); time.sleep(30)"], stdout=subprocess.PIPE, text=True)
child.stdout.readline()                    # its second thread runs
def policies():
    return sorted({(os.sched_getscheduler(int(t)) & ~os.SCHED_RESET_ON_FORK, os.sched_getparam(int(t)).sched_priority)
                   for t in os.listdir(f"/proc/{child.pid}/task")})
before = policies()
helpers = schedule_helpers(19)
after = policies()
threads = len(os.listdir(f"/proc/{child.pid}/task"))
child.kill()
print(json.dumps({"done": done, "before": before, "helpers": helpers, "after": after, "pid": child.pid,
                  "threads": threads}))
"""


@needs_fifo
def test_a_sides_helper_processes_do_not_inherit_its_priority_and_get_the_one_below():
    """A process started by a SCHED_FIFO side starts SCHED_OTHER (SCHED_RESET_ON_FORK: at the side's own priority,
    a worker could hold the side up, as FIFO tasks of one priority do not preempt each other); schedule_helpers then
    puts every thread of it one below the side."""
    proc = subprocess.run([sys.executable, "-c", _HELPERS], capture_output=True, text=True, encoding="utf-8",
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["done"] == {"policy": "SCHED_FIFO 20"}
    assert got["threads"] == 2
    assert got["before"] == [[os.SCHED_OTHER, 0]]
    assert got["after"] == [[os.SCHED_FIFO, 19]]
    assert got["helpers"] == [{"pid": got["pid"], "policy": "SCHED_FIFO 19"}]


_NICED = r"""
import json, os, subprocess, sys
from telecosim.orchestrator.split.side import nice_helpers
child = subprocess.Popen([sys.executable, "-c", "import threading, time; "
                          "threading.Thread(target=time.sleep, args=(30,), daemon=True).start(); "
                          "print('up', flush=True); time.sleep(30)"], stdout=subprocess.PIPE, text=True)
child.stdout.readline()
helpers = nice_helpers(10)
nices = sorted({os.getpriority(os.PRIO_PROCESS, int(t)) for t in os.listdir(f"/proc/{child.pid}/task")})
again = nice_helpers(15)
child.kill()
print(json.dumps({"helpers": helpers, "nices": nices, "again": again, "pid": child.pid}))
"""


def test_without_a_priority_a_sides_helper_processes_are_niced():
    """Real time without SCHED_FIFO: every thread of the processes a side's units start niced by 10 (at most 19),
    which needs no privilege, so that the side preempts them on its CPU."""
    proc = subprocess.run([sys.executable, "-c", _NICED], capture_output=True, text=True, encoding="utf-8", timeout=60)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["helpers"] == [{"pid": got["pid"], "nice": 10}] and got["nices"] == [10]
    assert got["again"] == [{"pid": got["pid"], "nice": 19}]


def test_a_sides_pacer_starts_its_clock_when_the_side_starts():
    """A first period five times too long is late, and so is the next (the clock is not moved to suit it)."""
    for cls in (SleepingPacer, FifoPacer):
        pacer = cls(0.002, 10, 1)
        pacer.start_clock(time.perf_counter())
        time.sleep(0.01)
        pacer.wait(0)
        pacer.wait(1)
        assert len(pacer.misses) == 2, cls
        assert pacer.misses[0] >= 0.0079 and pacer.misses[1] >= 0.0059, (cls, pacer.misses)
        assert pacer.stats(2)["work_ms"]["max"] >= 9.9


def test_the_pacer_reports_what_each_periods_work_took():
    pacer = RealtimePacer(0.005, 4, 1)
    for k in range(4):
        time.sleep(0.001)                  # each period's work: at least 1 ms
        pacer.wait(k)
    stats = pacer.stats(4)
    assert stats["work_ms"]["median"] >= 0.99 and stats["work_ms"]["p99"] <= stats["work_ms"]["max"]
    assert 0 < stats["headroom"] <= 5.0 / 0.99        # the period over the mean work
    assert RealtimePacer(0.005, 4, 1).stats(0).get("work_ms") is None


@needs_fifo
def test_a_realtime_split_with_a_priority_schedules_both_sides_and_the_vision_worker(tmp_path, project_fmus):
    """Experiment 1 with rendered images (the Vision worker process): the haptic side at N, the robot side at
    N - 1, the worker at N - 2; each side's loop time is reported."""
    meta = R.run_split_to_folder(_experiment1(0.3), tmp_path, ["test"], realtime=True, plots=False, rt_priority=50)
    assert meta["completed"], meta["error"]
    sides = meta["split"]["sides"]
    assert sides["operator"]["scheduling"]["policy"] == "SCHED_FIFO 50"
    assert sides["operator"]["scheduling"]["helpers"] == []
    robot = sides["robot"]["scheduling"]
    assert robot["policy"] == "SCHED_FIFO 49"
    assert [h["policy"] for h in robot["helpers"]] == ["SCHED_FIFO 48"]       # the Vision worker
    for side in sides.values():
        assert 0 < side["stepping_wall_s"] < side["wall_time_s"]
        assert side["realtime"]["work_ms"]["max"] > 0


def test_a_realtime_split_without_a_priority_nices_the_vision_worker(tmp_path, project_fmus):
    meta = R.run_split_to_folder(_experiment1(0.3), tmp_path, ["test"], realtime=True, plots=False)
    assert meta["completed"], meta["error"]
    robot = meta["split"]["sides"]["robot"]["scheduling"]
    assert "policy" not in robot
    assert [h["nice"] for h in robot["helpers"]] == [10]
