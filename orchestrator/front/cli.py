"""``telecosim``: run, validate, build and list co-simulation units.

Exit codes: 0 success, 1 a run failed (unit error, NaN, interrupted),
2 bad input (scenario, unit names, output folder).
"""
from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

from telecosim.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_RUN_FAILED, BadInput, BuildError, TelecosimError
from telecosim.orchestrator.split import options        # the split run's options: stdlib only, as the parser needs them
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.post.report_text import summary_lines

# The run machinery (numpy, fmpy, the recorder) is imported inside the commands, once the signal
# handlers are in place: a Ctrl-C during start-up then ends the command cleanly (exit 1).



def _err(msg):
    print(f"telecosim: error: {msg}", file=sys.stderr)


def cmd_validate(args) -> int:
    # lazy: the loading and the post-processing's checks, not the run's machinery (validate loads no unit)
    from telecosim.orchestrator.core.loading import load_scenario
    from telecosim.orchestrator.post.run_folder import scenario_warnings   # lazy: as above
    scenario = load_scenario(args.scenario, log=print, native_loop=False)   # the C loop: a run's, not checked here
    unconnected = _unconnected_inputs(scenario)
    print(f"{args.scenario}: valid — {len(scenario.units)} units, {len(scenario.connections)} connections, "
          f"{len(scenario.channels)} channels, {len(scenario.inputs)} scripted inputs, "
          f"base tick {scenario.base_step} s, {scenario.duration_ticks} ticks")
    for name, u in scenario.units.items():
        print(f"  {name:<12} {u.fmu:<20} every {u.step} s ({u.step_ticks} ticks)")
    if unconnected:
        print("  inputs left at their start values: " + ", ".join(unconnected))
    for warning in scenario_warnings(scenario):
        print(f"  warning: {warning}")
    from telecosim.orchestrator.split.plan import SplitError, plan_split   # lazy: the split's plan, this command only
    asked = options.sides(args.sides)
    try:                                   # declared or asked sides must split; inferred ones are shown if they do
        print("\n".join("  " + line for line in plan_split(scenario, asked).describe()))
    except SplitError:
        if "sides" in scenario.raw or asked or args.split:
            raise
    return EXIT_OK


def _unconnected_inputs(scenario):
    driven = set(getattr(scenario, "_taken", {}))
    out = []
    for u in scenario.units.values():
        for v in u.interface.md.modelVariables:
            if v.causality == "input" and f"{u.name}.{v.name}" not in driven:
                out.append(f"{u.name}.{v.name}")
    return out


def cmd_run(args) -> int:
    from telecosim.orchestrator.core.recorder import new_run_dir   # lazy: numpy after the signal handlers (module top)
    from telecosim.orchestrator.front.runner import load_scenario, run_to_folder, scenario_warnings   # lazy: the core, ~100 ms

    split = _split_options(args)           # bad options: exit 2 before anything is read
    scenario = load_scenario(args.scenario, log=print)
    for warning in scenario_warnings(scenario):
        print(f"warning: {warning}", file=sys.stderr)
    if args.split:                         # refuses a bad cut (exit 2) before any folder
        from telecosim.orchestrator.split.plan import plan_split   # lazy: ~20 ms, only with --split
        from telecosim.orchestrator.split.run import device_scenario   # lazy: ~20 ms, only with --split
        plan_split(device_scenario(scenario, split.get("device")), split["sides"], args.realtime)
    try:
        run_dir = new_run_dir(Path(args.runs_dir), scenario.name, Path(args.out) if args.out else None)
    except (FileExistsError, OSError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    # no bar for a split run: the progress is the sides' (PROGRESS between them), the coordinator only waits
    bar = ProgressBar(scenario.duration_ticks, scenario.name, disable=args.quiet or args.split)

    def log(unit, level, text):     # after a signal, a unit cut short by it says so: kept in the metadata only
        if level in ("ERROR", "FATAL", "WARNING") and not interrupts.signalled():
            bar.write(f"[{unit}] {level}: {text}")

    def note(line):
        bar.close()     # the run's bar is done once the video starts
        print(line, file=sys.stderr)

    if args.split:                         # two processes (docs/split.md); no video yet
        from telecosim.orchestrator.split.run import run_split_to_folder   # lazy: ~20 ms, only with --split
        meta = run_split_to_folder(scenario, run_dir, sys.argv, plots=not args.no_plots, record_format=args.format,
                                   **split)
    else:
        meta = run_to_folder(scenario, run_dir, sys.argv, log=log, progress=bar.update_to, realtime=args.realtime,
                             plots=not args.no_plots, video=not args.no_video, video_note=note,
                             video_progress=not args.quiet, record_format=args.format)
    bar.close()
    print_summary(scenario, run_dir, meta)
    if args.split and not meta["completed"]:
        _err(f"split run failed: {meta['error']}")
    return EXIT_OK if meta["completed"] else EXIT_RUN_FAILED


class ProgressBar:
    """A run's progress bar on stderr (tqdm), shown once the run has lasted ``DELAY`` s, as tqdm's own ``delay``
    does, but made only then: a short run shows none and does not import tqdm (~40 ms, which asks
    importlib.metadata for its own version)."""

    DELAY = 0.5

    def __init__(self, total: int, desc: str, disable: bool = False):
        self.total, self.desc, self.disable = total, desc, disable
        self._bar = None
        self._ticks = 0
        self._start = time.monotonic()

    def update_to(self, ticks: int) -> None:
        """``ticks`` of the run done (the runner's ``progress``)."""
        if self._bar is None and not self.disable and time.monotonic() - self._start >= self.DELAY:
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, initial=self._ticks, unit="tick", unit_scale=True, desc=self.desc,
                             file=sys.stderr, mininterval=0.5)
        if self._bar is not None:
            self._bar.update(ticks - self._ticks)
        self._ticks = ticks

    def write(self, line: str) -> None:
        """A message on stderr, above the bar if one is shown."""
        if self._bar is not None:
            self._bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def close(self) -> None:
        self.disable = True             # closed: never shown after
        if self._bar is not None:
            self._bar.close()


def _split_options(args) -> dict:
    """``run_split_to_folder``'s options (orchestrator/split/options.py); refused without ``--split``."""
    if not args.split:
        if options.given(args):
            raise BadInput(f"{', '.join(options.given(args))}: an option of a split run only: add --split")
        return {}
    return options.run_options(args)


def print_summary(scenario, run_dir, meta):
    """What ``telecosim run`` prints of a run, split (its sides and the transport of each link) or not: short
    tables (orchestrator/post/report_text.py); the full records are in metadata.json."""
    print("\n".join(summary_lines(scenario.name, run_dir, meta)))


def cmd_view(args) -> int:
    from telecosim.orchestrator.post import view   # lazy: matplotlib, animation (~350 ms)
    from telecosim.orchestrator.core.recorder import recording_path   # lazy: numpy after the signal handlers (module top)
    run_dir = Path(args.run)
    try:
        recording_path(run_dir)
    except (OSError, ValueError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    try:
        path = view.export_run(run_dir, Path(args.out) if args.out else None)
    except view.RerunMissing as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    print(f"recording: {path}")
    if not args.no_open and view.open_viewer(path):
        print("opened in the Rerun viewer")
    else:
        import shutil
        sibling = Path(sys.executable).parent / "rerun"
        viewer = str(sibling) if sibling.exists() else (shutil.which("rerun") or f"{sys.executable} -m rerun")
        print(f"open it with: {viewer} {path}   (the Rerun viewer, part of rerun-sdk)")
    return EXIT_OK


def cmd_csv(args) -> int:
    """The CSV of a run's recording, byte for byte what ``run --format csv`` writes."""
    from telecosim.orchestrator.core.recorder import export_csv   # lazy: numpy after the signal handlers (module top)
    try:
        path = export_csv(Path(args.run), Path(args.out) if args.out else None)
    except (OSError, ValueError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    print(path)
    return EXIT_OK


def cmd_build(args) -> int:
    from telecosim.orchestrator.core.loading import build_project   # lazy: the core (~100 ms), for this command only
    try:
        build_project(args.out, names=args.units or None, force=args.force)
    except KeyError as e:
        _err(e.args[0])
        return EXIT_BAD_INPUT
    return EXIT_OK


def cmd_list(args) -> int:
    from telecosim.fmus.builder import DEFAULT_OUT, build_all   # lazy: ~35 ms with resolve, this command only
    from telecosim.orchestrator.core.resolve import read_interface   # lazy: ~35 ms with the builder, this command only
    try:
        results = build_all(DEFAULT_OUT, names=args.units or None, log=None)
    except KeyError as e:
        _err(e.args[0])
        return EXIT_BAD_INPUT
    for r in results:
        md = read_interface(r.path).md
        step = md.defaultExperiment.stepSize if md.defaultExperiment else "?"
        print(f"{md.modelName} — {md.description} (default step {step} s)")
        for v in md.modelVariables:
            unit = v.unit or (v.declaredType.unit if v.declaredType else "") or ""
            print(f"  {v.causality:<10} {v.type:<8} {v.name:<18} [{unit}] {v.description or ''}")
    return EXIT_OK


def cmd_new(args) -> int:
    from telecosim.orchestrator.front.scaffold import ScaffoldError, new_unit   # lazy: this command only
    from telecosim.orchestrator.front.scaffold_channel import new_channel_model   # lazy: this command only
    from telecosim.orchestrator.front.scaffold_layer import new_layer   # lazy: this command only
    try:
        if args.what == "unit":
            files = new_unit(args.name, "native" if args.native else "python", args.role)
            then, checklist = f"telecosim build {args.name}", "A unit"
        elif args.what == "layer":
            files = new_layer(args.name)
            then, checklist = f"telecosim build {args.name}", "A passivity layer"
        else:
            files = new_channel_model(args.name)
            then, checklist = "telecosim build NetworkChannel; python -m telecosim.fmus.builder.docs", "A channel model"
    except ScaffoldError as e:
        _err(e)
        return EXIT_BAD_INPUT
    for path in files:
        print(f"wrote {path}")
    print(f"next: {then}; pytest {files[-1]} (docs/extending.md, '{checklist}')")
    return EXIT_OK


def build_parser():
    from telecosim.fmus.spec import ROLES       # lazy: it loads yaml, after the signal handlers (module top)
    from telecosim.orchestrator.core.recorder import DEFAULT_FORMAT, FORMATS   # lazy: numpy after the signal handlers (module top)
    p = argparse.ArgumentParser(prog="telecosim", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario, writing signals, metadata and plots to a new run folder")
    r.add_argument("scenario")
    r.add_argument("--out", help="run folder (must not exist or be empty); default runs/<name>-<time>")
    r.add_argument("--runs-dir", default="runs", help="parent of the default run folder (default: runs)")
    r.add_argument("--no-plots", action="store_true")
    r.add_argument("--no-video", action="store_true",
                   help="skip the animation of the run (animation.mp4, or .gif without ffmpeg)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--realtime", action="store_true",
                   help="pace the run to wall-clock time tick by tick and report missed deadlines")
    r.add_argument("--split", action="store_true",
                   help="run the operator side and the robot side as two processes joined by UDP (docs/split.md)")
    options.add_run_options(r.add_argument_group("split run (with --split)"))
    r.add_argument("--format", choices=FORMATS, default=DEFAULT_FORMAT,
                   help="the recording: arrow (signals.arrows, the default) or csv (signals.csv); "
                        "'telecosim csv RUN' writes the CSV of any run")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("csv", help="write a run folder's recording as CSV (default RUN/signals.csv)")
    c.add_argument("run", help="a run folder")
    c.add_argument("--out", help="the CSV file (must not exist; default RUN/signals.csv)")
    c.set_defaults(func=cmd_csv)
    w = sub.add_parser("view", help="write a run folder's Rerun recording (recording.rrd) and open the viewer")
    w.add_argument("run", help="a run folder")
    w.add_argument("--out", help="recording file (default RUN/recording.rrd)")
    w.add_argument("--no-open", action="store_true", help="write the recording only")
    w.set_defaults(func=cmd_view)
    v = sub.add_parser("validate", help="check a scenario against its units without running it")
    v.add_argument("scenario")
    v.add_argument("--sides", nargs="+", metavar="SIDE=UNIT,UNIT",
                   help="check this cut of a split run (default: the scenario's sides:, else inferred)")
    v.add_argument("--split", action="store_true",
                   help="the scenario must split (an inferred cut too: exit 2 if it does not)")
    v.set_defaults(func=cmd_validate)
    b = sub.add_parser("build", help="build the project's FMUs into build/fmus (incremental)")
    b.add_argument("units", nargs="*")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--out", help="output folder (default build/fmus)")
    b.set_defaults(func=cmd_build)
    ls = sub.add_parser("list", help="list the units and their variables")
    ls.add_argument("units", nargs="*")
    ls.set_defaults(func=cmd_list)
    new = sub.add_parser("new", help="write the skeleton of a new unit, channel model or passivity layer "
                                          "(docs/extending.md)")
    what = new.add_subparsers(dest="what", required=True)
    nu = what.add_parser("unit", help="a unit that builds, validates and passes its generated test at once")
    nu.add_argument("name", help="the unit's name: its folder, model identifier and class")
    lang = nu.add_mutually_exclusive_group(required=True)
    lang.add_argument("--native", action="store_true", help="a C unit (model.c)")
    lang.add_argument("--python", action="store_true", help="a Python unit (unit.py)")
    nu.add_argument("--role", default="robot_side", choices=ROLES,
                    help="the part of the block diagram it is (default robot_side)")
    nu.set_defaults(func=cmd_new)
    nc = what.add_parser("channel-model", help="a loss model in every place the channel checklist names, "
                                               "working in both loops and the NetworkChannel FMU at once")
    nc.add_argument("name", help="the model's name: the scenario's loss.model (lowercase, snake_case)")
    nc.set_defaults(func=cmd_new)
    nl = what.add_parser("layer", help="a passivity layer (the contract of docs/design.md §3.9) that builds, "
                                       "meets the contract and holds the passivity bound at once")
    nl.add_argument("name", help="the layer's name: its folder under fmus/operator_side and model identifier")
    nl.set_defaults(func=cmd_new)
    for name, (_, help_text) in DELEGATED.items():   # listed in --help; parsed by their own modules
        sub.add_parser(name, help=help_text, add_help=False)
    return p


# verbs with their own argument parsers: name -> (module, help)
DELEGATED = {
    "sweep": ("telecosim.orchestrator.front.sweep", "run a parameter sweep over scenario fields on Dask (resumable)"),
    "export": ("telecosim.orchestrator.fmi.export", "export FMUs and a scenario's system (SSP) for other FMI tools"),
    "campaign": ("telecosim.orchestrator.campaign", "run the stability/passivity campaign and write its report folder"),
}


def main(argv=None) -> int:
    _escape_unencodable()
    _no_collection_at_exit()
    try:
        try:
            return _run_command(argv)
        finally:                           # --help's SystemExit too: a reader gone away shows here, not at exit
            if sys.stdout is not None:
                sys.stdout.flush()
    except BrokenPipeError:
        if not _stdout_closed():
            raise
        return _silence_stdout()


@functools.cache
def _no_collection_at_exit() -> None:
    """The interpreter's last act is a full garbage collection of what is left (~15-20 ms after a run: the
    ~40 000 objects of numpy, fmpy, pyarrow and the scenario). Frozen at the exit (atexit, once), they are
    left to the process's end: the atexit handlers and the finalizers (temporary folders, the FMU caches'
    leases) run as before, and ``__del__`` of an object in a cycle at exit is not something Python promises."""
    import atexit
    import gc
    atexit.register(gc.freeze)


def _escape_unencodable() -> None:
    """A character the locale's encoding lacks (a message's '—' in the C locale with PYTHONUTF8=0,
    a Latin-1 terminal) is printed escaped instead of ending the command in a UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None and hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")


def _run_command(argv) -> int:
    import importlib

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        with interrupts.handled():
            if argv and argv[0] in DELEGATED:
                return importlib.import_module(DELEGATED[argv[0]][0]).main(argv[1:])
            args = build_parser().parse_args(argv)
            return args.func(args)
    except KeyboardInterrupt as e:      # before or after a run (a run itself ends cleanly, exit 1)
        _err(f"{interrupts.reason(e)}: stopped")
        return EXIT_RUN_FAILED
    except BuildError as e:
        _err(f"building the FMUs failed: {e}")
        return e.exit_code
    except TelecosimError as e:
        _err(str(e))
        return e.exit_code


def _stdout_closed() -> bool:
    """stdout is a pipe whose reader has gone (``telecosim validate S | head -1``): POLLERR on its write end."""
    import select
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):   # no real file behind sys.stdout
        return False


def _silence_stdout() -> int:
    """What Python's docs recommend for SIGPIPE (the signal module's "Note on SIGPIPE"): point stdout at
    devnull, so that the interpreter's last flush does not raise again, and exit 1 (the output was cut short)."""
    import os
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return EXIT_RUN_FAILED


if __name__ == "__main__":
    sys.exit(main())
