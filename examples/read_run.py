"""Read a finished run: ``python examples/read_run.py RUN_FOLDER`` (from ``telecosim run``, a sweep or
``telecosim.run(scenario, folder)``) prints what it ran, its analyses and figures, and the range of each signal.
Without an argument it first runs the haptic loop (3 s) into ./read_run_example."""
import sys
from pathlib import Path

import telecosim

if len(sys.argv) > 1:
    folder = Path(sys.argv[1])
else:
    folder = Path.cwd() / "read_run_example"
    if not folder.exists():
        telecosim.run(telecosim.load("haptic_loop", duration=3.0), folder)

run = telecosim.open_run(folder)
print(f"{run.info['scenario_name']}: completed {run.completed}, {run.info['simulated_time_s']:.1f} s simulated, "
      f"{len(run.columns) - 1} columns")
for analysis, numbers in run.summary.items():
    print(f"  {analysis}: " + ", ".join(f"{k} = {v:.4g}" for k, v in numbers.items() if isinstance(v, float)))
print("  figures: " + ", ".join(f.name for f in run.figures))
for column in run.columns[1:4]:
    values = run.get(column)
    print(f"  {column}: {values.min():.4g} .. {values.max():.4g}")
