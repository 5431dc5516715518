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

import models.frame_pipeline as frame_pipeline
from models.frame_pipeline import FrameError, ProcessFramePipeline, WorkerSetupError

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
    (tmp_path / "root" / "echo_frames.py").write_text(ECHO_MODULE)
    (tmp_path / "extra").mkdir()
    (tmp_path / "extra" / "only_on_the_parents_path.py").write_text("MARKER = 'parent path'\n")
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
from models.frame_pipeline import ProcessFramePipeline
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
                         text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(echo_root.parent / "extra")})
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
