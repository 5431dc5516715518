"""Optimizations must not change results; results change only in declared ways.

`tests/fixtures/golden/experiment1_short.csv.gz` is the recording of `experiment1_short.yaml` (3 s of
experiment 1 with rendered vision, every null-space axis commanded) with the Vision unit as it was before
issue 16 (no latency, no tracker); `experiment1_short_defaults.csv.gz` is the same scenario with today's
Vision defaults. Both were rebased when the Vision unit's `polish_steps` made the pose estimates
independent of the BLAS kernel (`polish_steps: 0` gives the previous recordings byte for byte, on the
kernel they were made with; docs/determinism.md). A fresh run must reproduce them: same columns, same rows
and every value within TOLERANCE. They were recorded with the controllers' Python maths: with today's native
maths (``native_maths``, issue 30) the runs are 5.5e-14 and 8.7e-14 from them; with ``native_maths: false``
the difference is 0.0 on the kernel they were recorded with; on the other kernels (test_blas_kernels.py) the closed loop grows last-bit differences to ~3e-12 in 3 s, while
any change of the maths moves some signal by far more (vision noise alone is ~1e-4).
"""
import gzip
from pathlib import Path

import numpy as np
import pytest

from telecosim.orchestrator.front.runner import load_scenario
from telecosim.orchestrator.core.execution import run
from telecosim.orchestrator.core.recorder import Recorder, load_signals, read_csv

GOLDEN = Path(__file__).resolve().parents[1] / "fixtures" / "golden"
TOLERANCE = 1e-9

GOLDEN_RUNS = ("experiment1_short",           # the Vision unit as before issue 16 (latency 0, no tracker)
               "experiment1_short_defaults")  # the same with today's Vision defaults (recorded with issue 16)


def load_golden(name="experiment1_short"):
    with gzip.open(GOLDEN / f"{name}.csv.gz", "rt", encoding="utf-8", newline="") as f:
        return read_csv(f)


@pytest.mark.determinism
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
