"""models/lazy.py: OpenCV is imported on first use, so the master's process of a worker-2 run never imports it."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from telecosim.models.lazy import lazy_module

ROOT = Path(__file__).resolve().parents[2]


def test_lazy_module_imports_on_first_attribute_and_then_is_the_module():
    name = "colorsys"                          # a small stdlib module nothing here imports
    was = sys.modules.pop(name, None)
    try:
        lazy = lazy_module(name)
        assert name not in sys.modules
        assert lazy.rgb_to_hsv(1.0, 0.0, 0.0) == (0.0, 1.0, 1.0)
        assert name in sys.modules
        assert vars(lazy)["hsv_to_rgb"] is sys.modules[name].hsv_to_rgb   # namespace taken over: plain lookups
    finally:
        if was is not None:
            sys.modules[name] = was


def test_a_missing_module_fails_at_first_use_with_its_name():
    lazy = lazy_module("no_such_module_telecosim")
    with pytest.raises(ModuleNotFoundError, match="no_such_module_telecosim"):
        lazy.anything


@pytest.mark.parametrize("worker, imported", [(2, False), (0, True)])
def test_the_master_process_imports_opencv_only_when_it_renders(tmp_path, worker, imported):
    script = textwrap.dedent(f"""
        import re, sys
        from pathlib import Path
        from telecosim.orchestrator.core.execution import Simulation
        from telecosim.orchestrator.front.runner import in_run_folder, load_scenario
        text = Path({str(ROOT / 'scenarios' / 'experiment1.yaml')!r}).read_text()
        text = re.sub(r"worker: 2", "worker: {worker}", text)
        path = Path({str(tmp_path)!r}) / "experiment1.yaml"
        path.write_text(text)
        out = Path({str(tmp_path)!r}) / "run"
        out.mkdir()
        sim = Simulation(in_run_folder(load_scenario(path), out), None)
        sim.load()
        sim.step_tick(0)
        print("cv2" in sys.modules)
        sim.close()
    """)
    run = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[-1] == str(imported)
