"""Change a gain and compare: the haptic loop with PSPM's initial energy E_init at 0 and at 0.5 J.

Run it from any folder: ``python examples/compare_gain.py [OUT_DIR]``; it prints one line per setting and writes
``compare_gain.png`` (the device's first axis and PSPM's reservoir) into OUT_DIR (default: the current folder).
"""
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

import telecosim

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd()
fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
for E_init in (0.0, 0.5):
    scenario = telecosim.load("haptic_loop", duration=5.0, **{"units.pspm.parameters.E_init": E_init})
    run = telecosim.run(scenario)                               # in memory: no files
    passivity = run.summary["passivity"]
    print(f"E_init = {E_init:.1f} J: passive {passivity['holds']}, margin {passivity['min_margin_J']:.3g} J, "
          f"reservoir at the end {passivity['final_reservoir_J']:.3g} J")
    top.plot(run.time, run.get("master.x_M[1]"), label=f"E_init = {E_init} J")
    bottom.plot(run.time, run.get("pspm.reservoir_energy"), label=f"E_init = {E_init} J")
top.set_ylabel("x_M[1] [m]")
bottom.set_ylabel("reservoir [J]")
bottom.set_xlabel("t [s]")
top.legend()
fig.savefig(out / "compare_gain.png", dpi=100)
print(f"figure: {out / 'compare_gain.png'}")
