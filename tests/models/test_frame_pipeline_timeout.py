"""ProcessFramePipeline waits a bounded time for its worker: a stopped (SIGSTOP) or hung child is killed after
``timeout`` s and the waiting call raises FrameError saying so; a timeout that is not a positive, finite number
of seconds is refused."""
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from telecosim.models.frame_pipeline import REPLY_TIMEOUT_S, FrameError, ProcessFramePipeline

CHILD_MODULE = '''
class Frames:
    def measure(self, t, x):
        return t, 2 * x
'''


def pipeline(tmp_path, **kwargs) -> ProcessFramePipeline:
    (tmp_path / "stall_frames.py").write_text(CHILD_MODULE, encoding="utf-8")
    return ProcessFramePipeline(tmp_path, "stall_frames", "Frames", {}, 1, **kwargs)


def reaped(pid: int) -> bool:
    return not Path(f"/proc/{pid}").exists()


def test_a_stopped_worker_is_killed_after_the_timeout_and_the_step_says_so(tmp_path):
    pipe = pipeline(tmp_path, timeout=1.0)
    pid = pipe.pid
    outcome = []

    def steps():
        try:
            pipe.step(0.0, (1,))
            os.kill(pid, signal.SIGSTOP)          # the frame of t = 0 answered already, or not: the next
            started = time.monotonic()            # step or the one after it waits for a stopped child
            try:
                pipe.step(0.1, (2,))
                pipe.step(0.2, (3,))
            except FrameError as e:
                outcome.append((time.monotonic() - started, str(e)))
        except BaseException as e:  # noqa: BLE001 - reported below
            outcome.append((None, repr(e)))

    worker = threading.Thread(target=steps, daemon=True)
    worker.start()
    worker.join(timeout=30)
    try:
        assert not worker.is_alive(), "the step waits for a stopped worker without a bound"
        (waited, message), = outcome
        assert waited is not None, message
        assert 1.0 <= waited < 10.0
        assert f"(pid {pid}) delivered nothing for 1 s, waiting for the frame at t=0." in message
        assert "stalled" in message and "killed" in message
        assert reaped(pid), "the stalled child is killed and waited for"
        with pytest.raises(FrameError, match="was stopped"):
            pipe.step(0.3, (4,))
        pipe.discard()                              # after a stall: nothing left to do, no error
    finally:
        if not reaped(pid):
            os.kill(pid, signal.SIGKILL)


def test_a_worker_that_answers_in_time_is_unaffected(tmp_path):
    pipe = pipeline(tmp_path, timeout=0.5)
    try:
        assert [pipe.step(float(k), (k,)) for k in range(3)][1:] == [(0.0, (0.0, 0)), (1.0, (1.0, 2))]
        assert pipe.timeout == 0.5
    finally:
        pipe.discard()
    assert pipeline(tmp_path).timeout == REPLY_TIMEOUT_S == 60.0


@pytest.mark.parametrize("timeout", [0, -1.0, float("nan"), float("inf"), "5"])
def test_a_timeout_that_is_not_positive_and_finite_is_refused(tmp_path, timeout):
    with pytest.raises(ValueError, match="timeout must be a positive, finite number of seconds"):
        pipeline(tmp_path, timeout=timeout)
