"""A reader that goes away (``telecosim validate S | head -1``): exit 1, no BrokenPipeError traceback."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def run_into_a_closed_pipe(*args):
    read_end, write_end = os.pipe()
    os.close(read_end)                       # the reader is gone before the first line is written
    try:
        return subprocess.run([sys.executable, "-m", "telecosim.orchestrator.front.cli", *args], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=300, encoding="utf-8")
    finally:
        os.close(write_end)


@pytest.mark.parametrize("args", [("validate", str(SCENARIOS / "experiment1.yaml")), ("list", "MasterDevice")])
def test_a_closed_stdout_ends_the_command_without_a_traceback(project_fmus, args):
    done = run_into_a_closed_pipe(*args)
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr, done.stderr
    assert done.returncode == 1, done.stderr


def test_an_open_stdout_is_unaffected(project_fmus):
    done = subprocess.run([sys.executable, "-m", "telecosim.orchestrator.front.cli", "validate", str(SCENARIOS / "haptic_loop.yaml")],
                          capture_output=True, text=True, timeout=300, encoding="utf-8")
    assert done.returncode == 0 and "valid" in done.stdout, done.stderr


def test_a_delegated_command_with_its_own_error_handling_too(tmp_path, project_fmus):
    done = run_into_a_closed_pipe("export", "MasterDevice", "--out", str(tmp_path / "export"))
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr, done.stderr
    assert done.returncode == 1, done.stderr
