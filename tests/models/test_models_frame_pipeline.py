"""models/frame_pipeline.py: frames computed in a worker thread, delivered a fixed number of calls later."""
import threading

import pytest

from telecosim.models.frame_pipeline import FrameError, FramePipeline


@pytest.mark.parametrize("threaded", [True, False])
def test_each_frame_is_delivered_n_calls_after_it_started_in_order(threaded):
    seen = []
    pipe = FramePipeline(lambda t, x: seen.append(t) or (t, 10 * x), latency_frames=3, threaded=threaded)
    delivered = [pipe.step(float(k), (k,)) for k in range(8)]
    assert delivered[:3] == [None, None, None]
    assert delivered[3:] == [(float(k), (float(k), 10 * k)) for k in range(5)]
    pipe.discard()
    assert seen == [float(k) for k in range(8)], "computed one after the other, in the order started"


def test_the_caller_goes_on_while_the_frame_is_computed():
    """step() returns before the frame is done: here the frame waits for the caller, which would deadlock
    (time out) if step() computed it in the caller's thread or waited for it."""
    caller_went_on = threading.Event()

    def frame(t):
        assert caller_went_on.wait(timeout=10), "the caller was blocked while the frame ran"
        return t

    pipe = FramePipeline(frame, latency_frames=1)
    assert pipe.step(0.0) is None
    assert pipe.busy
    caller_went_on.set()                      # what the other units do meanwhile
    assert pipe.step(1.0) == (0.0, 0.0)       # joins frame 0, starts frame 1
    pipe.discard()
    assert not pipe.busy


def test_an_error_in_the_worker_is_raised_by_the_joining_call():
    def frame(t):
        if t == 1.0:
            raise ValueError("no pose")
        return t

    pipe = FramePipeline(frame, latency_frames=1)
    pipe.step(0.0)
    pipe.step(1.0)
    with pytest.raises(FrameError, match=r"the frame at t=1.0 failed in the worker thread: ValueError: no pose"):
        pipe.step(2.0)


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_latency_must_be_a_whole_number_of_frames(bad):
    with pytest.raises(ValueError, match="latency_frames must be an integer >= 1"):
        FramePipeline(lambda t: t, bad)


def test_without_the_thread_an_error_is_raised_by_the_call_that_starts_the_frame():
    pipe = FramePipeline(lambda t: 1 / t, latency_frames=1, threaded=False)
    pipe.step(1.0)
    with pytest.raises(FrameError, match=r"the frame at t=0.0 failed: ZeroDivisionError"):
        pipe.step(0.0)


# -- ProcessFramePipeline: the computing object in a child process (spawn) -------------------------------------
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from telecosim.models.frame_pipeline import ProcessFramePipeline, WorkerSetupError, python_interpreter

CHILD_MODULE = '''
import os
import time
from pathlib import Path


class Frames:
    def __init__(self, scale, gate=None):
        self.scale, self.gate, self.seen = scale, gate, []

    def measure(self, t, x):
        if self.gate and t == 1.0:                 # frame 1 waits until the parent has gone on
            deadline = time.monotonic() + 20
            while not Path(self.gate).exists():
                if time.monotonic() > deadline:
                    raise TimeoutError("the parent was blocked while the frame ran")
                time.sleep(0.01)
        if x < 0:
            raise ValueError(f"no pose for {x}")
        if x == 99:
            os._exit(3)                            # the child dies
        self.seen.append(t)
        return t, self.scale * x, os.getpid()

    def history(self, t):
        return list(self.seen)
'''


def child_pipeline(tmp_path, latency=1, **kwargs) -> ProcessFramePipeline:
    (tmp_path / "child_frames.py").write_text(CHILD_MODULE, encoding="utf-8")
    return ProcessFramePipeline(tmp_path, "child_frames", "Frames", {"scale": 10, **kwargs}, latency)


def gone(pid: int, timeout: float = 20.0) -> bool:
    """The process ``pid`` has exited (and is not a zombie) within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state == "Z":
            return True
        time.sleep(0.05)
    return False


def test_the_process_pipeline_delivers_n_calls_later_from_another_process(tmp_path):
    pipe = child_pipeline(tmp_path, latency=2)
    try:
        delivered = [pipe.step(float(k), (k,)) for k in range(6)]
        assert delivered[:2] == [None, None]
        assert [d[:1] + d[1][:2] for d in delivered[2:]] == [(float(k), float(k), 10 * k) for k in range(4)]
        assert {d[1][2] for d in delivered[2:]} == {pipe.pid} != {os.getpid()}
        assert pipe.call("history", 0.0) == [float(k) for k in range(6)], "computed in order, one at a time"
    finally:
        pipe.discard()


def test_the_caller_goes_on_while_the_child_computes(tmp_path):
    """Frame 1 waits in the child for a file the parent writes after step() returned: step() waiting for the
    frame would time out in the child (and the result would be its error)."""
    gate = tmp_path / "went_on"
    pipe = child_pipeline(tmp_path, gate=str(gate))
    try:
        pipe.step(0.0, (0,))
        assert pipe.step(1.0, (1,))[0] == 0.0
        assert pipe.busy
        gate.write_text("", encoding="utf-8")
        assert pipe.step(2.0, (2,))[1][:2] == (1.0, 10)
    finally:
        pipe.discard()


def test_an_error_in_the_child_is_raised_by_the_joining_call_and_the_child_goes_on(tmp_path):
    pipe = child_pipeline(tmp_path)
    try:
        pipe.step(0.0, (0,))
        pipe.step(1.0, (-1,))
        with pytest.raises(FrameError, match=r"the frame at t=1.0 failed in the worker process: "
                                             r"ValueError: no pose for -1"):
            pipe.step(2.0, (2,))
        assert pipe.call("history", 3.0) == [0.0], "the child still answers"
    finally:
        pipe.discard()


def test_a_child_that_dies_is_an_error_naming_its_exit_code_and_the_frame(tmp_path):
    pipe = child_pipeline(tmp_path)
    try:
        pipe.step(0.0, (99,))
        with pytest.raises(FrameError, match=r"the worker process \(pid \d+\) ended \(exit code 3\) before it "
                                             r"delivered the frame at t=0.0"):
            pipe.step(1.0, (1,))
    finally:
        pipe.discard()


def test_discard_stops_the_child(tmp_path):
    pipe = child_pipeline(tmp_path)
    pid = pipe.pid
    pipe.step(0.0, (0,))
    pipe.discard()
    assert gone(pid, timeout=0.5)


KILLED_PARENT = """
import sys
sys.path.insert(0, sys.argv[1])
from telecosim.models.frame_pipeline import ProcessFramePipeline
pipe = ProcessFramePipeline(sys.argv[2], "child_frames", "Frames", {"scale": 1}, 1)
pipe.step(0.0, (0,))
if sys.argv[3] == "idle":
    pipe.call("history", 0.0)                # the child waits for the next call
print(pipe.pid, flush=True)
import os, signal
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("child", ["idle", "computing"])
def test_the_child_exits_when_its_parent_is_killed(tmp_path, child):
    (tmp_path / "child_frames.py").write_text(CHILD_MODULE, encoding="utf-8")
    root = Path(__file__).resolve().parents[2]
    # not run(): the child inherits the pipes, reading them to the end would wait for the child
    parent = subprocess.Popen([sys.executable, "-c", KILLED_PARENT, str(root), str(tmp_path), child],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, encoding="utf-8")
    pid = int(parent.stdout.readline())
    assert parent.wait(timeout=60) == -signal.SIGKILL
    parent.stdout.close()
    assert gone(pid, timeout=10), "the worker process outlived its killed parent"


def test_the_interpreter_is_the_running_python_even_when_the_executable_is_a_host(monkeypatch, tmp_path):
    host = tmp_path / "fmu_host"
    host.write_text("", encoding="utf-8")
    monkeypatch.setattr(sys, "executable", str(host))
    monkeypatch.setattr(sys, "_base_executable", str(host), raising=False)
    found = python_interpreter()
    assert os.path.basename(found).startswith("python") and Path(found).is_file()
    for name in ("prefix", "exec_prefix", "base_prefix"):
        monkeypatch.setattr(sys, name, str(tmp_path / "nowhere"))
    with pytest.raises(WorkerSetupError, match=r"no python interpreter to start a worker process with \(tried "
                                               r".*fmu_host"):
        python_interpreter()


def test_the_child_ignores_an_interrupt_meant_for_its_parent(tmp_path):
    """Ctrl-C signals the whole process group; the parent handles it, the child goes on with its frames."""
    pipe = child_pipeline(tmp_path)
    try:
        pipe.step(0.0, (0,))
        os.kill(pipe.pid, signal.SIGINT)
        assert pipe.step(1.0, (1,))[1][:2] == (0.0, 0)
        assert pipe.step(2.0, (2,))[1][:2] == (1.0, 10)
    finally:
        pipe.discard()
