"""What recording costs: the same run recorded as CSV, as Arrow (the default) or not at all.

    .venv/bin/python benchmarks/recording_cost.py [--seconds 60] [--repeats 3] [--scenario S] [--images]
                                                  [--modes none,csv,arrow]
    .venv/bin/python benchmarks/recording_cost.py --paced 20 [--repeats 3]

Experiment 1 with projected corners (Vision `mode: 0`, no frames saved) unless --images, cut to
--seconds of simulated time. Each run is a fresh process (`master.run` with the recorder under
test, as `telecosim run` does, no plots); the modes alternate run by run, and the script prints
per mode the median wall time of the run from the units' initialization to the end (loading the
units is left out; the recorder's close is in), the cost over `none`,
the real-time factor, the recording's bytes per simulated second and their extrapolation to one
hour, the peak resident memory of the process and the time `load_signals` takes to read the file
back; and what the stepping thread itself spends inside the recorder's keep/close (the sampling
of the row, the same in both formats, is left out) and the process's CPU time over `none` (the
writer thread's work shows there; pyarrow is imported in every mode, its import time is printed).
Then the rows of one recording fed again to a CSV and an Arrow recorder, alternating, with no
simulation: the calling thread's time and the CPU time, which show the recording's own cost
without the noise of the runs. Then the candidate encodings of the same rows (CSV, Arrow IPC plain / lz4 / zstd, Parquet zstd),
written from memory in this process: size and median write time. With --paced, only the haptic
loop paced to the wall clock (`run --realtime`'s recorder: 8-row CSV chunks on the stepping thread,
or the Arrow writer thread), alternating: deadline misses and lateness. This machine is shared
and noisy: only the figures of one invocation compare.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from harness import ROOT, SCENARIOS, median, rotation, run_python, with_duration

HOUR_S = 3600.0

# One run in a fresh interpreter: prints JSON with its wall time, peak RSS and the recording's size.
RUNNER = r"""
import json, resource, sys, time
from pathlib import Path
scenario_path, out, mode = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
t0 = time.perf_counter()
import pyarrow, pyarrow.ipc       # in every mode: its import (and its memory) is not the recording's cost
import_s = time.perf_counter() - t0
from telecosim.orchestrator.core import execution as master
from telecosim.orchestrator.core.observers import Observer
from telecosim.orchestrator.core.recorder import Recorder, load_signals, recording_path
from telecosim.orchestrator.front.runner import load_scenario
class Started(Observer):          # looks once at the start and once at the end: the native loop's stretches stay
    def simulation_initialized(self, view):
        self.t0 = time.perf_counter()
def timed(method, spent):          # the time the stepping thread spends inside a recorder's method
    def call(*args):
        t0 = time.perf_counter()
        try:
            return method(*args)
        finally:
            spent[0] += time.perf_counter() - t0
    return call
scenario = load_scenario(scenario_path, build=False)
started = Started()
started.every = scenario.duration_ticks
observers, spent = [started], [0.0]
if mode != "none":
    recorder = Recorder(out, scenario, format=mode)
    for name in ("keep", "keep_rows", "simulation_finished"):
        setattr(recorder, name, timed(getattr(recorder, name), spent))
    observers.insert(0, recorder)
summary = master.run(scenario, observers)
wall = time.perf_counter() - started.t0
usage = resource.getrusage(resource.RUSAGE_SELF)
result = {"wall_s": wall, "completed": summary["completed"], "error": summary["error"],
          "simulated_s": summary["simulated_time_s"], "in_recorder_s": spent[0], "import_s": import_s,
          "cpu_s": usage.ru_utime + usage.ru_stime, "native_loop": summary.get("native_loop", {}).get("used"),
          "peak_rss_mib": usage.ru_maxrss / 1024}
if mode != "none":
    t0 = time.perf_counter()
    columns, data = load_signals(out)
    result.update(read_s=time.perf_counter() - t0, bytes=recording_path(out).stat().st_size,
                  rows=int(data.shape[0]), columns=len(columns))
print(json.dumps(result))
"""


def run_once(scenario: Path, out: Path, mode: str) -> dict:
    out.mkdir(parents=True)
    result = run_python(ROOT, RUNNER, scenario, out, mode)
    if not result["completed"]:
        raise SystemExit(f"the {mode} run did not complete: {result['error']}")
    return result


def report_runs(results: dict, seconds: float) -> None:
    base = {k: median(results["none"], k) for k in ("wall_s", "cpu_s")} if "none" in results else None
    print(f"\n{'mode':<6} {'wall':>9} {'over none':>10} {'CPU over none':>14} {'in keep+close':>14} "
          f"{'bytes/sim s':>12} {'1 h size':>9} {'peak RSS':>9} {'read back':>10}   (medians)")
    for mode, runs in results.items():
        wall = median(runs, "wall_s")
        line = f"{mode:<6} {wall:>7.2f} s "
        if base is not None and mode != "none":
            line += f"{wall - base['wall_s']:>+8.2f} s {median(runs, 'cpu_s') - base['cpu_s']:>+12.2f} s "
        else:
            line += f"{'':>10} {'':>14} "
        if mode != "none":
            per_s = median(runs, "bytes") / seconds
            line += (f"{median(runs, 'in_recorder_s'):>12.3f} s {per_s / 1e3:>9.1f} kB {per_s * HOUR_S / 2**20:>5.0f} MiB "
                     f"{median(runs, 'peak_rss_mib'):>5.0f} MiB {median(runs, 'read_s'):>8.3f} s")
        else:
            line += f"{'':>14} {'':>12} {'':>9} {median(runs, 'peak_rss_mib'):>5.0f} MiB"
        print(line)
        print("       walls: " + ", ".join(f"{r['wall_s']:.2f}" for r in runs)
              + "; CPU: " + ", ".join(f"{r['cpu_s']:.2f}" for r in runs)
              + f"; native loop used: {runs[0]['native_loop']}")
    shape = next((r for runs in results.values() for r in runs if "rows" in r), None)
    if shape:
        print(f"(each recording: {shape['rows']} rows x {shape['columns']} columns of float64 "
              f"= {shape['rows'] * shape['columns'] * 8 / 2**20:.1f} MiB in memory; real-time factor of "
              f"the run without recording: {seconds / base['wall_s'] if base else float('nan'):.2f}; "
              f"importing pyarrow, done in every mode before the clock starts: "
              f"{statistics.median(r['import_s'] for runs in results.values() for r in runs):.2f} s)")


def encodings(run_dir: Path, seconds: float, repeats: int = 3) -> None:
    """The rows of one recording written in each candidate encoding: size and median write time."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from telecosim.orchestrator.core.recorder import Recorder, arrow_schema, load_signals
    columns, data = load_signals(run_dir)
    schema = arrow_schema(columns, {}, {})
    blocks = [data[i:i + Recorder.CHUNK] for i in range(0, len(data), Recorder.CHUNK)]

    def batches():
        return [pa.record_batch([pa.array(c) for c in np.ascontiguousarray(b.T)], schema=schema) for b in blocks]

    def csv(path):
        with open(path, "w", encoding="ascii", newline="\n") as f:
            f.write(",".join(columns) + "\n")
            for b in blocks:
                np.savetxt(f, b, fmt="%.17g", delimiter=",")

    def ipc(compression):
        def write(path):
            with pa.OSFile(str(path), "wb") as sink:
                with pa.ipc.new_stream(sink, schema, options=pa.ipc.IpcWriteOptions(compression=compression)) as w:
                    for batch in batches():
                        w.write_batch(batch)
        return write

    def parquet(path):
        with pq.ParquetWriter(str(path), schema, compression="zstd") as w:
            for batch in batches():
                w.write_batch(batch)

    candidates = {"CSV (17 digits)": csv, "Arrow IPC, plain": ipc(None), "Arrow IPC, lz4": ipc("lz4"),
                  "Arrow IPC, zstd (default)": ipc("zstd"), "Parquet, zstd": parquet}
    print(f"\nencodings of the same {len(data)} rows ({seconds:.0f} s simulated), written in blocks of {Recorder.CHUNK}:")
    print(f"{'encoding':<26} {'size':>10} {'1 h':>9} {'write (median)':>15}")
    with tempfile.TemporaryDirectory(prefix="telecosim-enc-") as tmp:
        for name, write in candidates.items():
            path = Path(tmp) / "x"
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                write(path)
                times.append(time.perf_counter() - t0)
            size = path.stat().st_size
            print(f"{name:<26} {size / 2**20:>6.2f} MiB {size / seconds * HOUR_S / 2**20:>5.0f} MiB "
                  f"{statistics.median(times) * 1e3:>12.0f} ms")


def replay(run_dir: Path, seconds: float, repeats: int = 5) -> None:
    """The rows of one recording fed again, row by row, to a CSV and an Arrow Recorder, alternating:
    the time the calling thread spends (keep, then close: the writer's last batch is waited for) and
    the process's CPU time (the writer thread's included). Only the recording's work: no simulation."""
    from types import SimpleNamespace

    from telecosim.orchestrator.core.recorder import FORMATS, Recorder, load_signals
    columns, data = load_signals(run_dir)
    scenario = SimpleNamespace(record=[], record_ticks=1)          # units: none but time and the links'
    rows = list(data)
    spent = {fmt: {"wall": [], "cpu": []} for fmt in FORMATS}
    with tempfile.TemporaryDirectory(prefix="telecosim-replay-") as tmp:
        for k in range(repeats):
            for fmt in FORMATS:
                out = Path(tmp) / f"{fmt}-{k}"
                out.mkdir()
                recorder = Recorder(out, scenario, format=fmt)
                recorder.columns = columns
                recorder.begin()
                t0, c0 = time.perf_counter(), time.process_time()
                for row in rows:
                    recorder.keep(row)
                recorder.close()
                spent[fmt]["wall"].append(time.perf_counter() - t0)
                spent[fmt]["cpu"].append(time.process_time() - c0)
    print(f"\nthe same {len(rows)} rows ({seconds:.0f} s simulated) fed again to each recorder, {repeats} times, "
          f"alternating (medians):")
    print(f"{'format':<7} {'calling thread':>15} {'process CPU':>12} {'per simulated s':>16} {'per simulated h':>16}")
    for fmt, t in spent.items():
        wall, cpu = statistics.median(t["wall"]), statistics.median(t["cpu"])
        print(f"{fmt:<7} {wall * 1e3:>12.0f} ms {cpu * 1e3:>9.0f} ms {wall / seconds * 1e3:>13.2f} ms "
              f"{wall / seconds * HOUR_S:>14.1f} s")


def paced(seconds: float, repeats: int) -> None:
    """The haptic loop paced to the wall clock (run --realtime's recorder for each format), alternating:
    deadline misses and lateness of the 1 kHz periods."""
    from telecosim.orchestrator.core.execution import run
    from telecosim.orchestrator.core.observers import RealtimePacer
    from telecosim.orchestrator.core.recorder import FORMATS, Recorder
    from telecosim.orchestrator.front.runner import load_scenario
    stats = {fmt: [] for fmt in FORMATS}
    with tempfile.TemporaryDirectory(prefix="telecosim-paced-") as tmp:
        scenario = load_scenario(with_duration(SCENARIOS / "haptic_loop.yaml", seconds, Path(tmp)))
        for k in range(repeats):
            for fmt in FORMATS:
                out = Path(tmp) / f"{fmt}-{k}"
                out.mkdir()
                summary = run(scenario, [Recorder.for_run(out, scenario, realtime=True, format=fmt),
                                         RealtimePacer.for_scenario(scenario)])
                stats[fmt].append(summary["realtime"])
    print(f"\nthe haptic loop paced to the wall clock for {seconds:g} s, {repeats} runs per format, alternating:")
    print(f"{'format':<7} {'misses (median)':>16} {'p99 lateness':>13} {'max lateness':>13}   misses of each run")
    for fmt, runs in stats.items():
        print(f"{fmt:<7} {statistics.median(r['deadline_misses'] for r in runs):>16.0f} "
              f"{statistics.median(r['p99_lateness_ms'] for r in runs):>10.3f} ms "
              f"{statistics.median(r['max_lateness_ms'] for r in runs):>10.2f} ms   "
              + ", ".join(str(r["deadline_misses"]) for r in runs))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(SCENARIOS / "experiment1.yaml"))
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=3, help="runs per mode")
    p.add_argument("--modes", default="none,csv,arrow", help="comma-separated: none, csv, arrow")
    p.add_argument("--images", action="store_true", help="rendered images (Vision mode 1) instead of projected corners")
    p.add_argument("--paced", type=float, default=0.0, metavar="SECONDS",
                   help="only this: the haptic loop paced to the wall clock for SECONDS per run, CSV against Arrow")
    args = p.parse_args(argv)
    if args.paced:
        paced(args.paced, args.repeats)
        return 0
    modes = args.modes.split(",")
    from telecosim.orchestrator.front.runner import load_scenario
    with tempfile.TemporaryDirectory(prefix="telecosim-recording-") as tmp:
        tmp = Path(tmp)
        vision = "save_every: 0" if args.images else "save_every: 0, mode: 0"
        scenario = with_duration(Path(args.scenario), args.seconds, tmp, [(r"save_every: *\d+", vision)])
        load_scenario(scenario)                      # builds stale FMUs once, before any timing
        print(f"{Path(args.scenario).name}, {'rendered images' if args.images else 'projected corners'}, "
              f"{args.seconds:g} s simulated; {args.repeats} runs per mode, alternating: {', '.join(modes)}")
        results = {m: [] for m in modes}
        for k in range(args.repeats):
            for mode in rotation(modes, k):
                results[mode].append(run_once(scenario, tmp / f"{mode}-{k}", mode))
                print(f"  run {k + 1} {mode:<6} {results[mode][-1]['wall_s']:.2f} s", flush=True)
        report_runs(results, args.seconds)
        recorded = [m for m in modes if m != "none"]
        if recorded:
            replay(tmp / f"{recorded[-1]}-0", args.seconds)
            encodings(tmp / f"{recorded[-1]}-0", args.seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
