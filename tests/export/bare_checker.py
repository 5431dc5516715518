"""What an FMU checker does, in a bare Python host: run as ``python bare_checker.py STEPS FMU...``.

For each FMU: ``fmpy.validation.validate_fmu`` (the modelDescription against the schema and
its rules), then ``fmpy.simulate_fmu`` for STEPS steps of its default step (instantiate,
initialize, step, read every output, terminate). One line "CHECK <json>" per FMU on stdout (the
FMUs may print too), and first one with the process's text encodings, so that the test can
tell the host really had them.
The Python-backed FMUs run in this interpreter (not their own), so what they read goes
through this process's default encoding.
"""
from __future__ import annotations

import json
import locale
import math
import sys

MARK = "CHECK"


def check(path: str, steps: int) -> dict:
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu
    result = {"fmu": path, "problems": validate_fmu(path)}
    try:
        md = read_model_description(path)
        step = float(md.defaultExperiment.stepSize)
        rows = simulate_fmu(path, stop_time=steps * step, output_interval=step, validate=False)
        names = [n for n in rows.dtype.names if n != "time"]
        result.update(rows=len(rows), stop=float(rows["time"][-1]), step=step,
                      finite=all(math.isfinite(float(rows[n][-1])) for n in names), outputs=len(names))
    except Exception as e:   # the test shows it: that is the point of the run
        result["error"] = f"{type(e).__name__}: {e}"
    return result


def main(argv) -> int:
    steps = int(argv[0])
    print(MARK, json.dumps({"preferred_encoding": locale.getpreferredencoding(False),
                      "utf8_mode": sys.flags.utf8_mode}), flush=True)
    for path in argv[1:]:
        print(MARK, json.dumps(check(path, steps)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
