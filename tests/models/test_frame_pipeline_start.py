"""models/frame_pipeline.py: how the worker process starts (a plain child of the running interpreter on a socket
pair, without multiprocessing), what it is given (the parent's sys.path) and how a start that fails is reported."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import telecosim.models.frame_pipeline as frame_pipeline
from telecosim.models.frame_pipeline import FrameError, ProcessFramePipeline, WorkerSetupError

ROOT = Path(__file__).resolve().parents[2]

ECHO_MODULE = '''
import sys
import numpy as np
import only_on_the_parents_path


class Echo:
    def __init__(self, **settings):
        self.settings = settings

    def measure(self, t, array):
        return {"t": t, "doubled": 2 * array, "marker": only_on_the_parents_path.MARKER}

    def where(self, t):
        return {"path": list(sys.path), "site": "site" in sys.modules}
'''


@pytest.fixture
def echo_root(tmp_path, monkeypatch):
    """A worker module in ``tmp_path/root`` that imports a module the parent can reach only through a sys.path
    entry it added at run time (not in the environment the child inherits)."""
    (tmp_path / "root").mkdir()
    (tmp_path / "root" / "echo_frames.py").write_text(ECHO_MODULE, encoding="utf-8")
    (tmp_path / "extra").mkdir()
    (tmp_path / "extra" / "only_on_the_parents_path.py").write_text("MARKER = 'parent path'\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path / "extra"))
    return tmp_path / "root"


def test_the_child_takes_the_parents_path_and_large_messages_cross_whole(echo_root):
    pipe = ProcessFramePipeline(echo_root, "echo_frames", "Echo", {}, 1)
    try:
        where = pipe.call("where", 0.0)
        assert where["path"][0] == str(echo_root) and where["path"][1:] == sys.path
        assert not where["site"], "the child starts without site (-S): the parent's path is all it needs"
        big = np.arange(1_000_000, dtype=float)      # 8 MB: many socket reads for one message
        assert pipe.step(0.0, (big,)) is None
        t, result = pipe.step(1.0, (big[:3],))
        assert t == 0.0 and result["marker"] == "parent path"
        np.testing.assert_array_equal(result["doubled"], 2 * big)
    finally:
        pipe.discard()


CHILDREN_SCRIPT = """
import json, os, sys
from pathlib import Path
sys.path[:0] = [sys.argv[1], sys.argv[2]]
from telecosim.models.frame_pipeline import ProcessFramePipeline
pipe = ProcessFramePipeline(sys.argv[1], "echo_frames", "Echo", {}, 1)
me = str(os.getpid())
children = [p.parent.name for p in Path("/proc").glob("[0-9]*/stat")
            if p.read_text().rsplit(")", 1)[1].split()[1] == me]
print(json.dumps({"children": children, "pid": pipe.pid,
                  "multiprocessing": sorted(m for m in sys.modules if m.startswith("multiprocessing"))}))
pipe.discard()
"""


def test_starting_a_worker_starts_one_process_and_no_multiprocessing_machinery(echo_root):
    """multiprocessing's spawn also started its resource tracker (a second interpreter) at the first worker."""
    run = subprocess.run([sys.executable, "-c", CHILDREN_SCRIPT, str(echo_root), str(ROOT)], capture_output=True,
                         text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(echo_root.parent / "extra")}, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    seen = json.loads(run.stdout.strip().splitlines()[-1])
    assert seen["children"] == [str(seen["pid"])]
    assert seen["multiprocessing"] == []


def test_an_interpreter_that_cannot_run_is_a_setup_error_naming_it(echo_root, monkeypatch, tmp_path):
    broken = tmp_path / "python-broken"
    broken.write_bytes(b"\x00not a program")
    broken.chmod(0o755)
    monkeypatch.setattr(frame_pipeline, "python_interpreter", lambda: str(broken))
    with pytest.raises(WorkerSetupError, match=r"the worker process cannot be started with .*python-broken: "):
        ProcessFramePipeline(echo_root, "echo_frames", "Echo", {}, 1)


def test_a_worker_whose_object_cannot_be_built_is_an_error_at_start_up(echo_root):
    with pytest.raises(FrameError, match=r"the start-up failed in the worker process: ModuleNotFoundError: "
                                         r"No module named 'no_such_frames'"):
        ProcessFramePipeline(echo_root, "no_such_frames", "Echo", {}, 1)
    with pytest.raises(FrameError, match=r"the start-up failed in the worker process: TypeError: 'module' object "
                                         r"is not callable"):
        ProcessFramePipeline(echo_root, "echo_frames", "np", {}, 1)


# -- a worker started before its object is known (WorkerProcess), built later ------------------------------------

SLOW_IMPORT_MODULE = '''
import os, sys, time
open(os.environ["FRAME_PIPELINE_MARKER"], "w").close()     # imported: the marker exists
time.sleep(float(os.environ.get("FRAME_PIPELINE_IMPORT_SLEEP", "0")))


class Echo:
    def __init__(self, **settings):
        self.settings = settings

    def measure(self, t, value):
        return {"t": t, "value": value, "settings": self.settings}
'''


@pytest.fixture
def slow_root(tmp_path, monkeypatch):
    (tmp_path / "root").mkdir()
    (tmp_path / "root" / "slow_frames.py").write_text(SLOW_IMPORT_MODULE, encoding="utf-8")
    monkeypatch.setenv("FRAME_PIPELINE_MARKER", str(tmp_path / "imported"))
    return tmp_path / "root"


def wait_for(path: Path, timeout: float = 30.0) -> bool:
    import time
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    return path.exists()


def test_a_started_worker_imports_its_module_before_it_is_told_what_to_build(slow_root, tmp_path):
    from telecosim.models.frame_pipeline import WorkerProcess
    worker = WorkerProcess(slow_root, "slow_frames", label="test")
    pid = worker.pid
    try:
        assert wait_for(tmp_path / "imported"), "the child imports the module without waiting for the settings"
        pipe = ProcessFramePipeline(slow_root, "slow_frames", "Echo", {"gain": 3}, 1, worker=worker)
    except BaseException:
        worker.stop()
        raise
    try:
        assert pipe.pid == pid and worker.pid is None
        assert pipe.step(0.0, (1.5,)) is None
        assert pipe.step(1.0, (2.5,)) == (0.0, {"t": 0.0, "value": 1.5, "settings": {"gain": 3}})
        worker.stop()                 # taken over by the pipeline: the worker's stop leaves it running
        assert pipe.call("measure", 2.0, 7) == {"t": 2.0, "value": 7, "settings": {"gain": 3}}
    finally:
        pipe.discard()
    assert not Path(f"/proc/{pid}").exists(), "discard() stops the child it took over"


def test_stopping_a_worker_nobody_built_in_kills_it_in_its_imports(slow_root, tmp_path, monkeypatch):
    from telecosim.models.frame_pipeline import WorkerProcess
    monkeypatch.setenv("FRAME_PIPELINE_IMPORT_SLEEP", "60")
    worker = WorkerProcess(slow_root, "slow_frames", label="test")
    process = worker.process
    assert wait_for(tmp_path / "imported")
    worker.stop()
    assert process.returncode is not None and process.returncode < 0, "killed, not waited out (60 s import)"
    worker.stop()                     # again: nothing


def test_a_started_worker_reports_a_failed_import_when_asked_for_the_object(echo_root):
    from telecosim.models.frame_pipeline import WorkerProcess
    worker = WorkerProcess(echo_root, "no_such_frames", label="test")
    process = worker.process
    with pytest.raises(FrameError, match=r"the start-up failed in the worker process: ModuleNotFoundError: "
                                         r"No module named 'no_such_frames'"):
        ProcessFramePipeline(echo_root, "no_such_frames", "Echo", {}, 1, worker=worker)
    assert process.poll() is not None, "the failed start-up leaves no child"


def test_a_worker_started_on_another_module_is_refused(echo_root):
    from telecosim.models.frame_pipeline import WorkerProcess
    worker = WorkerProcess(echo_root, "echo_frames", label="test")
    try:
        with pytest.raises(ValueError, match=r"the worker was started on 'echo_frames' from .*, not on "
                                             r"'other_frames' from "):
            ProcessFramePipeline(echo_root, "other_frames", "Echo", {}, 1, worker=worker)
    finally:
        worker.stop()
    assert worker.pid is None
