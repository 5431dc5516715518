"""A small sweep from Python: the haptic loop over two downlink delays, PSPM on and off (4 runs of 8 s: the cue link first costs energy at 7 s).

``python examples/small_sweep.py [OUT_DIR]`` writes the sweep file and the sweep (summary.csv, report.md, figures,
one folder per run) into OUT_DIR (default: ./small_sweep), prints the table and opens one run.
"""
import sys
from pathlib import Path

import telecosim
from telecosim import paths

SWEEP = """\
scenario: {base}
mode: grid
duration: 8.0
axes:
  channels.downlink.delay: [0.0, 0.15]
  channels.downlink.jitter: [0.0]
  units.pspm.parameters.enabled: [true, false]
metrics: [passivity.min_margin_J]
"""


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd() / "small_sweep"
    out.mkdir(parents=True, exist_ok=True)
    sweep_file = out / "sweep.yaml"
    sweep_file.write_text(SWEEP.format(base=paths.scenarios_dir() / "haptic_loop.yaml"), encoding="utf-8")
    result = telecosim.sweep(sweep_file, out / "runs", workers=1)
    for row in result.table:
        pspm = "on" if row["units.pspm.parameters.enabled"] else "off"
        what = (f"margin {row['summary']['passivity']['min_margin_J']:.3g} J"
                + (f", violates {', '.join(row['violates'])}" if row["violates"] else "") if row["completed"]
                else f"failed: {row['error']}")
        print(f"delay {row['channels.downlink.delay']:.2f} s, PSPM {pspm}: {what}")
    first = result.run(0)
    print(f"run 0: {len(first.time)} rows, folder {first.folder.name}")


if __name__ == "__main__":     # the sweep's worker processes import this file: run only as the script
    main()
