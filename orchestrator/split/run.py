"""The coordinator of a split run: starts one process per side, supervises them, merges their results.

``run_split_to_folder`` is ``runner.run_to_folder`` for two processes; ``run_split_in_memory`` is
``runner.run_in_memory`` (a temporary folder, removed afterwards). The coordinator itself steps nothing:
each side is ``python -m telecosim.orchestrator.split.side`` (orchestrator/split/side.py) with its own UDP socket
on 127.0.0.1 (an OS-chosen port); the coordinator only tells each side the other's port.

Failure: a side that fails (a unit error, a stalled or vanished peer, a signal) writes why in its
``result.json`` and tells its peer (FAILED); a side that dies without a word is seen by the coordinator
(its exit status) and by its peer (its port refuses datagrams). The other side then stops at its current
tick, keeping its data; the coordinator stops any side still running after ``grace`` seconds (STOP on
its stdin, then SIGTERM, then SIGKILL), reaps both, removes its temporary folder (also the FMU folders of
a side killed before it could clean up: the children's TMPDIR is inside it) and reports the side at
fault. Children also get SIGTERM if the coordinator dies (PR_SET_PDEATHSIG) or closes their stdin.
"""
from __future__ import annotations

import ctypes
import json
import os
import pickle
import secrets
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.loading import MemoryRun, load_scenario
from telecosim.orchestrator.core.recorder import (DEFAULT_FORMAT, METADATA_FILE, base_metadata, column_units,
                                                  has_recording, load_signals, recording_metadata, write_json_atomic,
                                                  write_recording)
from telecosim.orchestrator.post.run_folder import mark_interrupted, stages, write_results
from telecosim.orchestrator.split.options import check_run
from telecosim.orchestrator.split.device import with_device
from telecosim.orchestrator.split.plan import SplitPlan, plan_split
from telecosim.orchestrator.split.side import DEFAULT_INIT_TIMEOUT_S, DEFAULT_PEER_TIMEOUT_S, haptic_side

SIDES_DIR = "sides"
START_TIMEOUT_S = 60.0        # a child must report its port within this
STOP_GRACE_S = 2.0            # after STOP, before SIGTERM; after SIGTERM, before SIGKILL


# ------------------------------------------------------------------ the scenario, in a child

SCENARIO_FILE = "scenario.pickle"


def write_scenario(scenario, folder: Path) -> dict:
    """The resolved scenario, as the coordinator read and recorded it, for the children to run as it is.

    Not its path: a file (or a base it extends) edited while the run starts would otherwise run other
    values than metadata.json records. The pickle is in the coordinator's private temporary folder
    (mkdtemp: mode 0700), so nobody else can put another in its place."""
    path = Path(folder) / SCENARIO_FILE
    path.write_bytes(pickle.dumps(scenario, protocol=pickle.HIGHEST_PROTOCOL))
    return {"resolved": str(path)}


def scenario_from_config(config: dict):
    """A side's scenario: the coordinator's resolved one, or (a side started by hand) a file or a text."""
    source = config["scenario"]
    if "resolved" in source:
        return pickle.loads(Path(source["resolved"]).read_bytes())
    if "path" in source:
        return load_scenario(Path(source["path"]), build=False)
    return load_scenario(yaml.safe_load(source["text"]), build=False, origin=Path(source["origin"]))


# ------------------------------------------------------------------ processes

def _die_with_parent():                  # in the child, before exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)    # PR_SET_PDEATHSIG
    except OSError:
        pass


@dataclass
class SideProcess:
    name: str
    dir: Path
    proc: subprocess.Popen
    log: object
    port: int | None = None
    exited_at: float | None = None
    scheduling: dict | None = None      # what the child applied of its CPUs and priority (its SCHEDULING line)

    def result(self) -> dict | None:
        try:
            return json.loads((self.dir / "result.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def stop(self, timeout: float = STOP_GRACE_S) -> None:
        """STOP, then SIGTERM, then SIGKILL; always reaped."""
        p = self.proc
        if p.poll() is None:
            try:
                p.stdin.write("STOP\n")
                p.stdin.flush()
            except (OSError, ValueError):
                pass
            try:
                p.send_signal(signal.SIGCONT)         # a stopped (SIGSTOP) child must run to stop cleanly
            except ProcessLookupError:
                pass
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    p.wait(timeout)
                    break
                except subprocess.TimeoutExpired:
                    try:
                        p.send_signal(sig)
                    except ProcessLookupError:
                        break
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in (p.stdin, p.stdout):
            try:
                if f:
                    f.close()
            except OSError:
                pass
        self.log.close()


def _exit_text(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def _read_port(side: SideProcess, deadline: float) -> int:
    buf = ""
    out = side.proc.stdout
    while time.monotonic() < deadline:
        if side.proc.poll() is not None:
            break
        ready, _, _ = select.select([out], [], [], 0.1)
        if ready:
            line = out.readline()
            if not line:
                break
            buf += line
            if line.startswith("SCHEDULING "):     # written with the PORT line after it, in one flush:
                side.scheduling = json.loads(line.split(maxsplit=1)[1])
                line = out.readline()              # already read into the buffer, select would not see it
            if line.startswith("PORT "):
                return int(line.split()[1])
    raise RuntimeError(f"the {side.name} side did not start: {_exit_text(side.proc.poll()) if side.proc.poll() is not None else 'no port reported'}"
                       f"; see {side.dir / 'side.log'}")


def run_split(scenario, out_dir: Path, *, plan: SplitPlan | None = None, sides: dict | None = None,
              realtime: bool = False, run_dir: Path | None = None, peer_timeout: float = DEFAULT_PEER_TIMEOUT_S,
              init_timeout: float = DEFAULT_INIT_TIMEOUT_S, grace: float | None = None,
              on_started=None, pin: bool | None = None, rt_priority: int | None = None,
              nice: int | None = None, device: dict | None = None, record_format: str = DEFAULT_FORMAT,
              warn=None) -> dict:
    """Run both sides into ``out_dir/sides/<side>/``, merge their recordings into ``out_dir`` (in ``record_format``,
    orchestrator/core/recorder.py): (summary, columns, data).

    ``run_dir``: where the units' folder parameters point (None: no unit files). ``on_started(processes)``
    is called once both run (the tests use it to kill or stop one). ``pin`` (default: in real time, on a
    machine of 2 CPUs or more): the haptic side on the last CPU, the other side on the rest (measured: letting
    the robot side share the haptic CPU under SCHED_FIFO did not help it and cost the haptic side a 10 ms stall).
    ``rt_priority`` (SCHED_FIFO): the haptic side's; the other side runs one below it, and the processes its
    units start (the Vision worker) one below that. ``nice`` applies to the haptic side only. Both act in real
    time only; what the OS refused is said by ``warn(text)`` (default: on stderr) as soon as the side has
    started, and kept in the summary's ``warnings``. Bad options are ``BadInput`` before anything is started."""
    check_run(realtime, rt_priority, nice, peer_timeout, device, init_timeout)
    warnings = []

    def warned(text):
        warnings.append(text)
        (warn or (lambda t: print(f"telecosim: warning: {t}", file=sys.stderr, flush=True)))(text)
    scenario = device_scenario(scenario, device)
    plan = plan or plan_split(scenario, sides, realtime)
    out_dir = Path(out_dir).resolve()           # the children run in another folder
    run_dir = Path(run_dir).resolve() if run_dir else None
    grace = peer_timeout + 5.0 if grace is None else grace
    tmp_root = tempfile.mkdtemp(prefix="telecosim-split-")
    token = secrets.token_hex(16)    # the run's: in the configs of tmp_root (mode 0700), never on a command line
    procs: dict[str, SideProcess] = {}
    wall0 = time.perf_counter()
    failure = interrupted = None
    scheduling = _scheduling(scenario, plan, realtime, pin, rt_priority, nice)
    try:
        resolved = write_scenario(scenario, tmp_root)
        for side in plan.names:
            side_dir = out_dir / SIDES_DIR / side
            side_dir.mkdir(parents=True, exist_ok=True)
            config = {"side": side, "side_dir": str(side_dir), "scenario": resolved,
                      "sides": plan.sides, "realtime": realtime, "run_dir": str(run_dir) if run_dir else None,
                      "peer_timeout": peer_timeout, "init_timeout": init_timeout, "host": "127.0.0.1",
                      "token": token, "device": device, **scheduling[side]}
            cfg = Path(tmp_root) / f"{side}.json"
            cfg.write_text(json.dumps(config), encoding="utf-8")
            env = {**os.environ, "TMPDIR": tmp_root}
            log = open(side_dir / "side.log", "w", encoding="utf-8")
            proc = subprocess.Popen([sys.executable, "-m", "telecosim.orchestrator.split.side", str(cfg)],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True,
                                    env=env, preexec_fn=_die_with_parent, encoding="utf-8")
            procs[side] = SideProcess(side, side_dir, proc, log)
        deadline = time.monotonic() + START_TIMEOUT_S
        for sp in procs.values():
            sp.port = _read_port(sp, deadline)
            for problem in scheduling_problems(sp, scheduling[sp.name], rt_priority):
                warned(problem)
        for sp in procs.values():
            sp.proc.stdin.write(f"PEER 127.0.0.1 {procs[plan.peer(sp.name)].port}\n")
            sp.proc.stdin.flush()
        if on_started is not None:
            on_started(procs)
        # a side that completed first leaves its peer time to finish: in real time a late robot side may
        # still have up to the whole run to catch up; as fast as possible the peer had already finished
        _supervise(procs, grace, grace + 10.0 + (scenario.duration if realtime else 0.0))
    except KeyboardInterrupt as e:          # the whole run was interrupted, not one side
        interrupted = interrupts.reason(e)
    except RuntimeError as e:
        failure = str(e)
    finally:
        with interrupts.shielded():         # a second Ctrl-C must not leave a side running or unreaped
            for sp in procs.values():
                sp.stop()
            shutil.rmtree(tmp_root, ignore_errors=True)
    with interrupts.shielded():
        summary = _summarize(scenario, plan, procs, out_dir, time.perf_counter() - wall0, failure, record_format)
    for side in summary[0]["split"]["sides"].values():       # what a side saw at the end (a slow device)
        for text in side.get("warnings", []):
            warned(text)
    if warnings:
        summary[0]["warnings"] = warnings
    if interrupted:
        summary[0].update(completed=False, error=interrupted, failed_side=None, failed_unit=None,
                          failed_time=None, interrupted=True)
    return summary


def device_scenario(scenario, device: dict | None):
    """The scenario with its MasterDevice driven by ``device`` (None: as it is)."""
    if not device or getattr(scenario, "device_unit", None):
        return scenario
    return with_device(scenario, device.get("unit", "master"), device.get("drop", ["operator"]))


def _scheduling(scenario, plan, realtime, pin, rt_priority, nice) -> dict:
    out = {side: {} for side in plan.names}
    haptic = haptic_side(scenario, plan)
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if (realtime if pin is None else pin) and len(cpus) >= 2:
        for side in plan.names:
            out[side]["cpus"] = cpus[-1:] if side == haptic else cpus[:-1]
    if rt_priority:              # the robot side one below the haptic side (its helpers one below it: side.py)
        for side in plan.names:
            out[side]["rt_priority"] = rt_priority if side == haptic else max(rt_priority - 1, 1)
    if nice:
        out[haptic]["nice"] = nice
    return out


def scheduling_problems(side: SideProcess, asked: dict, rt_option: int | None = None) -> list[str]:
    """What a side was asked to apply of CPUs and priority and could not, one line each (``rt_option``: the
    --rt-priority given, where the side was asked for another priority)."""
    done = side.scheduling or {}
    priority = asked.get("rt_priority")
    what = {"cpus_error": f"pinning to CPUs {asked.get('cpus')}",
            "policy_error": f"--rt-priority {priority} (SCHED_FIFO)" if rt_option in (None, priority) else
                            f"SCHED_FIFO {priority} (--rt-priority {rt_option}: the robot side runs one below)",
            "nice_error": f"--nice {asked.get('nice')}"}
    return [f"the {side.name} side runs without {what[key]}: {done[key]} (needs root or CAP_SYS_NICE, see "
            f"docs/split.md, Real time)" if key != "cpus_error" else
            f"the {side.name} side runs without {what[key]}: {done[key]}" for key in what if key in done]


def _supervise(procs: dict, grace: float, after_success: float) -> None:
    """Until both have exited; once one has failed the other gets ``grace`` s (``after_success`` s once one
    has completed), then STOP."""
    first = None
    while True:
        now = time.monotonic()
        running = [sp for sp in procs.values() if sp.proc.poll() is None]
        for sp in procs.values():
            if sp.exited_at is None and sp.proc.poll() is not None:
                sp.exited_at = now
                first = first or sp
        if not running:
            return
        if first is not None:
            failed = first.proc.returncode != 0
            blamed = (first.result() or {}).get("blame")
            if failed and blamed is not None and blamed != first.name:   # it says its peer failed: stop the peer now
                for sp in running:
                    sp.stop()
                return
            if now - first.exited_at > (grace if failed else after_success):
                for sp in running:
                    sp.stop()
                return
            if failed and first.result() is None:      # died without a word: its peer cannot know why
                for sp in running:
                    try:
                        sp.proc.stdin.write(f"STOP {first.name} the {first.name} side died "
                                            f"({_exit_text(first.proc.returncode)})\n")
                        sp.proc.stdin.flush()
                    except (OSError, ValueError):
                        pass
        time.sleep(0.02)


# ------------------------------------------------------------------ results

def merged_columns(scenario, plan: SplitPlan) -> list[str]:
    """The single-process column order: time, the recorded ports, then per link count and age."""
    columns = ["time"]
    for port in scenario.record:
        columns += port.columns
    for lk in plan.links:
        columns += [f"net.{lk.name}.count", f"net.{lk.name}.age"]
    return columns


def merge_signals(scenario, plan: SplitPlan, out_dir: Path) -> tuple[list[str], np.ndarray]:
    """The sides' recordings as one table in the single-process column order.

    Rows: those every side that records a column reached (a side with nothing but time, e.g. the cue
    player of the haptic loop, does not shorten it). A side killed outright keeps only the rows it had
    written (batches of 2000 rows); each side's own file keeps all of its rows."""
    tables = {}
    for side in plan.names:
        path = out_dir / SIDES_DIR / side
        if has_recording(path):
            columns, data = load_signals(path)
            tables[side] = (columns, data.reshape(-1, len(columns)) if data.size else np.zeros((0, len(columns))))
        else:
            tables[side] = (["time"], np.zeros((0, 1)))
    wanted = merged_columns(scenario, plan)
    needed = set(wanted[1:])
    contributing = [data for columns, data in tables.values() if needed.intersection(columns)]
    rows = min(data.shape[0] for data in (contributing or [d for _, d in tables.values()]))
    where = {}
    for side, (columns, data) in tables.items():
        for k, c in enumerate(columns):
            if data.shape[0] >= rows:
                where.setdefault(c, (side, k))
    missing = [c for c in wanted if c not in where]
    if missing and rows:
        raise RuntimeError(f"merging the sides' recordings: columns {missing[:5]} are on no side")
    out = np.empty((rows, len(wanted)))
    for j, c in enumerate(wanted):
        side, k = where.get(c, (None, None))
        out[:, j] = tables[side][1][:rows, k] if side is not None else np.nan
    if rows:
        times = [data[:rows, 0] for _, data in tables.values() if data.shape[0] >= rows]
        if not all(np.array_equal(times[0], t) for t in times[1:]):
            raise RuntimeError("merging the sides' recordings: the sides sampled at different times")
    return wanted, out


def _summarize(scenario, plan, procs, out_dir, wall, failure, record_format=DEFAULT_FORMAT) -> dict:
    results = {}
    for side in plan.names:
        sp = procs.get(side)
        res = sp.result() if sp else None
        code = sp.proc.returncode if sp else None
        if res is None:
            res = {"side": side, "completed": False, "blame": side,
                   "error": f"the {side} side died ({_exit_text(code)})" if code is not None else "not started"}
        res["exit_status"] = code
        results[side] = res
    completed = failure is None and all(r.get("completed") for r in results.values())
    summary = {"completed": completed, "error": None, "failed_side": None, "failed_unit": None,
               "failed_time": None}
    if not completed:
        summary.update(_blame(plan, procs, results, failure))
    try:
        columns, data = merge_signals(scenario, plan, out_dir)
    except (RuntimeError, OSError, ValueError) as e:
        columns, data = merged_columns(scenario, plan), np.zeros((0, 1))
        summary["completed"] = False
        summary["error"] = summary["error"] or f"merging the recordings failed: {e}"
    write_recording(out_dir, columns, data.reshape(-1, len(columns)) if len(data) else np.zeros((0, len(columns))),
                    record_format, column_units(scenario, columns), recording_metadata(scenario))
    sim_times = [r.get("simulated_time_s", 0.0) for r in results.values()]
    simulated = min(sim_times) if sim_times else 0.0
    channels, network = {}, {}
    for lk in plan.links:
        res = results[lk.receiver]
        if lk.name in res.get("channels", {}):
            channels[lk.name] = res["channels"][lk.name]
        if lk.name in res.get("network", {}):
            network[lk.name] = res["network"][lk.name]
    summary.update(wall_time_s=wall, simulated_time_s=simulated,
                   real_time_factor=simulated / wall if wall > 0 else float("inf"), channels=channels,
                   split={"mode": "realtime" if any(r.get("mode") == "realtime" for r in results.values()) else "exact",
                          "sides": {s: {k: v for k, v in r.items() if k not in ("channels", "network", "columns")}
                                    for s, r in results.items()},
                          "network": network,
                          "links": [{"name": lk.name, "from": lk.sender, "to": lk.receiver, "id": lk.id,
                                     "lookahead_ticks": lk.lookahead} for lk in plan.crossing()]},
                   rows=int(data.shape[0]))
    return summary, columns, data


def _blame(plan, procs, results, failure) -> dict:
    """Which side failed and why.

    The side at fault is, in this order: a side that died without a word (no result: a crash, SIGKILL),
    then a side that failed on its own, by exit time, then one that was only stopped from outside (STOP,
    SIGTERM). If that side's result blames its peer (a stall, a vanished peer, a FAILED message), the peer
    is named, with its own account when it has one of its own."""
    def rank(side):
        res = results[side]
        died = res.get("exit_status") is not None and res["exit_status"] < 0 and procs.get(side) \
            and procs[side].result() is None
        exited = procs[side].exited_at if side in procs and procs[side].exited_at is not None else float("inf")
        return (0 if died else 2 if res.get("stopped_from_outside") else 1, exited)
    failed = sorted((s for s in plan.names if not results[s].get("completed")), key=rank)
    if not failed:
        return {"error": failure, "failed_side": None}
    first = failed[0]
    res = results[first]
    blame = res.get("blame") or first
    if (blame != first and blame in results and not results[blame].get("completed")
            and results[blame].get("blame") == blame and not results[blame].get("stopped_from_outside")):
        res = results[blame]               # the blamed side knows best why, unless it was only stopped
    why = res.get("error") or failure or "unknown"

    others = [f"the {s} side: {results[s]['error']}" for s in plan.names
              if results[s] is not res and results[s].get("error") and why not in results[s]["error"]]
    text = why if why.startswith(f"the {blame} side") else f"the {blame} side failed: {why}"
    if others:
        text += " (" + "; ".join(others) + ")"
    return {"error": text, "failed_side": blame, "failed_unit": res.get("failed_unit"),
            "failed_time": res.get("failed_time")}


# ------------------------------------------------------------------ front ends

def run_split_in_memory(scenario, sides: dict | None = None, **kwargs) -> MemoryRun:
    """A split run without a run folder (a temporary one, removed): summary, columns, data."""
    plan = kwargs.pop("plan", None) or plan_split(scenario, sides, kwargs.get("realtime", False))
    out = Path(tempfile.mkdtemp(prefix="telecosim-split-run-"))
    try:
        summary, columns, data = run_split(scenario, out, plan=plan, **kwargs)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return MemoryRun(scenario, summary, columns, data)


def run_split_to_folder(scenario, run_dir: Path, command: list[str], *, sides: dict | None = None,
                        realtime: bool = False, plots: bool = True, metadata: dict | None = None,
                        record_format: str = DEFAULT_FORMAT, **kwargs) -> dict:
    """``front.runner.run_to_folder`` split in two processes: metadata first, the sides' folders, the merged
    recording (``record_format``), then the analyses and plots by ``post.run_folder.write_results`` (its rule for a
    signal there: metadata.json complete, ``completed`` false, ``not_done``), metadata.json completed last."""
    check_run(realtime, kwargs.get("rt_priority"), kwargs.get("nice"), kwargs.get("peer_timeout"), kwargs.get("device"),
              kwargs.get("init_timeout"))          # before metadata.json is written
    scenario = device_scenario(scenario, kwargs.get("device"))
    plan = plan_split(scenario, sides, realtime)
    run_dir = Path(run_dir)
    meta = {**base_metadata(scenario, command, record_format), **(metadata or {})}
    meta_path = run_dir / METADATA_FILE
    write_json_atomic(meta_path, meta)
    try:                # run_split handles a signal once the sides are started; this one came before
        summary, _, data = run_split(scenario, run_dir, plan=plan, realtime=realtime, run_dir=run_dir,
                                     record_format=record_format, **kwargs)
    except KeyboardInterrupt as e:
        with interrupts.shielded():
            mark_interrupted(meta, e, ["simulation", *stages(plots, video=False)])
            write_json_atomic(meta_path, meta)
        return meta
    return write_results(scenario, run_dir, meta, summary, bool(len(data)), plots=plots)
