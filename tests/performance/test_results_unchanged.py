"""The performance pass (issue 7) must not change results.

`tests/fixtures/golden/experiment1_short.csv.gz` is the recording of
`experiment1_short.yaml` (3 s of experiment 1 with rendered vision, every null-space axis
commanded) made with the code as it was before the optimizations (commit noted in
docs/performance.md); `experiment1_short_defaults.csv.gz` is the same scenario with the Vision
unit's defaults of issue 16 (one frame of latency, in a worker thread; the tracker), recorded
when they were introduced. A fresh run must reproduce it: same columns, same rows and every
value within TOLERANCE of the reference. What was measured (bit for bit, 0.0) is in
docs/performance.md; the tolerance leaves room only for a CPU whose SIMD kernels round
differently (the closed loop grows a last-bit difference to ~1e-12 in 3 s), while any
change of the maths moves some signal by far more (vision noise alone is ~1e-4).
"""
import gzip
from pathlib import Path

import numpy as np
import pytest

from orchestrator.runner import load_scenario
from orchestrator.master import run
from orchestrator.recorder import Recorder, load_signals, read_csv

GOLDEN = Path(__file__).resolve().parents[1] / "fixtures" / "golden"
TOLERANCE = 1e-9

GOLDEN_RUNS = ("experiment1_short",           # the Vision unit as before issue 16 (latency 0, no tracker)
               "experiment1_short_defaults")  # the same with today's Vision defaults (recorded with issue 16)


def load_golden(name="experiment1_short"):
    with gzip.open(GOLDEN / f"{name}.csv.gz", "rt", encoding="utf-8", newline="") as f:
        return read_csv(f)


@pytest.mark.parametrize("name", GOLDEN_RUNS)
def test_experiment1_short_reproduces_the_reference_recording(tmp_path, project_fmus, name):
    scenario = load_scenario(GOLDEN / f"{name}.yaml")
    out = tmp_path / "run"
    out.mkdir()
    summary = run(scenario, [Recorder(out, scenario)])
    assert summary["completed"], summary["error"]
    columns, data = load_signals(out)
    ref_columns, ref = load_golden(name)
    assert columns == ref_columns
    assert data.shape == ref.shape
    diff = np.abs(data - ref)
    worst = int(np.argmax(diff.max(axis=0)))
    assert diff.max() <= TOLERANCE, (f"'{columns[worst]}' differs from the reference by {diff[:, worst].max():.3g} "
                                     f"(first at t = {data[int(np.argmax(diff[:, worst])), 0]:.3f} s)")
