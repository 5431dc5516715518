"""One side of a split run: its own master loop over its own units, joined to the peer by UDP.

``python -m telecosim.orchestrator.split.side CONFIG.json`` is what the coordinator (orchestrator/split/run.py)
starts, once per side. The child binds a UDP socket on an OS-chosen port, prints ``PORT <n>``, reads
``PEER <host> <port>`` on stdin, runs, writes ``result.json`` in its side folder and exits 0 (completed)
or 1. A line ``STOP`` on stdin, or stdin closing (the coordinator is gone), stops it like SIGTERM: at the
current tick, keeping its data. It reads only datagrams from the peer's address that carry the run's
token (``token`` in CONFIG.json, drawn by the coordinator); what the peer says is checked against what it
can have sent (orchestrator/split/peer.py).

Exactness (as fast as possible). Each crossing Link lives on its receiver, created exactly as the single
process creates it (name, channel, seeded RNG). The sender ships raw samples (link id, seq, send tick,
values); the receiver feeds them strictly in seq order into ``link.send(send_tick, value)`` - the same
calls, in the same order, as in one process, so the same delay, jitter and loss draws - and its consumer's
``link.deliver(n)`` runs as usual. Before stepping tick n a side waits until the peer has completed tick
n - W (PROGRESS messages, Chandy-Misra null messages), W = min(lookahead of its incoming links, FLOW_WINDOW):
a packet sent later than n - L cannot arrive by n. Initialization follows the listed order: a unit waits for
the post-initialization value (INIT) of a remote producer listed before it, as it would see it through
``link.held`` in one process; the waits only go backwards in one order, so they cannot deadlock.

Real time (``--realtime``). Each side paces itself (a RealtimePacer at its own fastest rate), its clock started
once it has the peer's READY, so both start together. No side ever waits for the other: before each tick it
takes what has arrived and the consumer uses the newest packet it has. What the real network did on top of the
scenario's channel (lost, reordered, late: arrived after its scheduled delivery tick) is counted per link.
"""
from __future__ import annotations

if __name__ == "__main__":            # started by hand: Ctrl-C during the imports below is one line, exit 1
    from telecosim.orchestrator.core.interrupts import exit_quietly
    exit_quietly("python -m telecosim.orchestrator.split.side")

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from telecosim.errors import BadInput, UnitFailure
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.exchange import ExchangePlan
from telecosim.orchestrator.core.execution import Simulation, SimulationView
from telecosim.orchestrator.core.observers import RealtimePacer
from telecosim.orchestrator.core.loading import in_run_folder
from telecosim.orchestrator.core.recorder import Recorder, write_json_atomic
from telecosim.orchestrator.split import protocol as P
from telecosim.orchestrator.split.device import DeviceUnit
from telecosim.orchestrator.split.options import check_run
from telecosim.orchestrator.split.plan import SplitPlan, plan_split

from telecosim.orchestrator.split.peer import FLOW_WINDOW, HEARTBEAT_S, Outgoing, Peer, PeerFailure, SplitLink, window  # noqa: F401

DEFAULT_PEER_TIMEOUT_S = 3.0
DEFAULT_INIT_TIMEOUT_S = 300.0


class SideSimulation(Simulation):
    """A Simulation of one side's units: local exchanges as in one process, crossing links over the Peer.

    The master's load, wiring and stepping, through its hooks: which units and scripted inputs are here,
    where a crossing link's samples go (an ``Outgoing``) and come from (the ``Peer``), and, at initialization,
    the wait for a remote producer's value (INIT) where one process would read ``link.held``."""

    link_class = SplitLink

    def __init__(self, scenario, plan: SplitPlan, side: str, transport, peer: Peer, log=None):
        import dataclasses
        units = {u: scenario.units[u] for u in plan.sides[side]}
        record = [p for p in scenario.record if plan.side_of[p.unit] == side]
        sub = dataclasses.replace(scenario, units=units, record=record)
        super().__init__(sub, log, ExchangePlan(sub, full=scenario))
        self.full = scenario
        self.split = plan
        self.side = side
        self.transport = transport
        self.peer = peer
        self.outgoing: list[Outgoing] = []
        self.heartbeat = lambda: None
        self.init_timeout = DEFAULT_INIT_TIMEOUT_S
        self.device = None            # the device bridge's address and timeout, on the side of the device unit
        self._order = {u: i for i, u in enumerate(scenario.units)}

    def load(self):
        super().load()
        for lk in self.split.incoming(self.side):          # every remote producer's value, before tick 0
            if lk.kind == "connection":
                self._wait_init(lk)

    # -------------------------------------------------------------- the master's hooks

    def _open(self, name, cfg):
        if self.device is not None and name == self.device.get("unit", "master"):
            return DeviceUnit(name, cfg.interface.md, self.device, self.log)
        return super()._open(name, cfg)

    def _here(self, unit: str) -> bool:
        return self.split.side_of[unit] == self.side

    def _plays(self, index: int) -> bool:
        return self.split.input_side[index] == self.side

    def _sender(self, spec):
        out = Outgoing(self.split.links[spec.id], self.transport)
        self.outgoing.append(out)
        self.outgoing.sort(key=lambda o: o.id)
        return out

    def _received(self, spec, link) -> None:
        self.peer.links[spec.id] = link

    def _before_initializing(self, name: str, ready: set) -> None:
        """The INIT of each remote producer listed before ``name`` that feeds it; all of those count as ready."""
        for lk in self.split.incoming(self.side):
            if (lk.kind == "connection" and self.full.connections[lk.index].target.unit == name
                    and self._order[lk.producer] < self._order[name]):
                self._wait_init(lk)
        ready.update(lk.producer for lk in self.split.incoming(self.side)
                     if lk.producer is not None and self._order[lk.producer] < self._order[name])

    def _hold_initial(self, link, values) -> None:
        if isinstance(link, Outgoing):
            self.transport.send(P.INIT, link=link.id, values=values)
        else:
            super()._hold_initial(link, values)

    def _wait_init(self, lk):
        link = self.links[lk.name]
        if lk.id not in self.peer.init_values:
            self.peer.wait(lambda: lk.id in self.peer.init_values,
                           f"the initial value of {lk.name}", self.heartbeat, timeout=self.init_timeout)
        link.held = np.array(self.peer.init_values[lk.id], dtype=float)


class Side:
    """Runs one side: the loop of master.run with the peer's synchronization around each tick."""

    def __init__(self, scenario, plan: SplitPlan, side: str, transport, *, realtime=False,
                 peer_timeout=DEFAULT_PEER_TIMEOUT_S, init_timeout=DEFAULT_INIT_TIMEOUT_S, log=None, device=None):
        self.scenario, self.plan, self.side, self.transport = scenario, plan, side, transport
        self.realtime = realtime
        self.init_timeout = init_timeout
        self.peer = Peer(plan.peer(side), transport, plan, side, realtime, peer_timeout)
        self.sim = SideSimulation(scenario, plan, side, transport, self.peer, log)
        self.sim.heartbeat = self.send_progress_now
        self.sim.init_timeout = init_timeout
        if device is not None and plan.side_of.get(device.get("unit", "master")) == side:
            self.sim.device = device
        self.window = window(plan, side)
        self.progress_every = max(1, self.peer.peer_window // 2) if not realtime else 1 << 62   # real time: heartbeats only
        self.on_loaded = lambda: None     # called once the units are loaded, before the first tick
        self.done = -1
        self.sent_done = -2
        self.last_send = time.monotonic()

    # -------------------------------------------------------------- messages

    def send_progress(self, done: int, kind=P.PROGRESS) -> None:
        self.transport.send(kind, tick=done, counts=[o.count for o in self.sim.outgoing])
        self.sent_done = done
        self.last_send = time.monotonic()

    def send_progress_now(self) -> None:
        self.send_progress(self.done)

    def send_failed(self, text: str) -> None:
        for _ in range(3):
            self.transport.send(P.FAILED, text=text)

    # -------------------------------------------------------------- around a tick

    def before_tick(self, n: int) -> None:
        peer = self.peer
        peer.now = n
        if self.realtime:
            peer.poll()
            if not peer.finished and time.monotonic() - peer.last_heard > peer.timeout:
                raise PeerFailure(f"the {peer.name} side stalled: no message for "
                                  f"{time.monotonic() - peer.last_heard:.1f} s (real time, tick {n})", peer.name)
            return
        need = n - self.window
        if peer.done >= need:
            if n % 16 == 0:
                peer.poll()
            return
        if self.sent_done < self.done:          # before blocking: the exact progress (no deadlock)
            self.send_progress(self.done)
        peer.wait(lambda: peer.done >= need, f"the {peer.name} side to complete tick {need}",
                  self.send_progress_now)

    def after_tick(self, n: int) -> None:
        self.done = self.peer.own_done = n
        if (n + 1) % self.progress_every == 0 or time.monotonic() - self.last_send > HEARTBEAT_S:
            self.send_progress(n)

    def finish(self) -> None:
        """After the last tick: FINISHED, then every sample the peer sent (exact channel statistics)."""
        self.send_progress(self.done, P.FINISHED)
        peer = self.peer

        def drained():
            return peer.finished and all(peer.next_seq[lk.id] >= c for lk, c in zip(peer.incoming, peer.final_counts))
        if self.realtime:
            try:
                peer.wait(lambda: peer.finished, "the peer's FINISHED", self.send_progress_now, timeout=1.0)
            except PeerFailure:
                pass
            return
        peer.wait(drained, f"the {peer.name} side's last samples", lambda: self.send_progress(self.done, P.FINISHED))

    # -------------------------------------------------------------- the run

    def run(self, observers=()) -> dict:
        scenario, sim = self.sim.scenario, self.sim
        view = SimulationView(sim)
        summary = {"side": self.side, "units": self.plan.sides[self.side], "completed": False, "error": None,
                   "failed_unit": None, "failed_time": None, "blame": None, "mode": "realtime" if self.realtime
                   else "exact"}
        wall0 = time.perf_counter()
        stepping = [None, None]           # when the first tick started, the last ended: the loop's own time
        ticks_done = 0
        started = []
        beating = threading.Event()
        beater = threading.Thread(target=self._beat_while_loading, args=(beating,), daemon=True)
        try:
            beater.start()
            try:
                sim.load()
                self.on_loaded()
                for obs in observers:         # before READY: what they take (a recorder's file: tens of ms)
                    obs.simulation_initialized(view)       # must not delay the first tick after it
                    started.append(obs)
                self.peer.started = time.monotonic()      # the peer's first tick comes after this READY
                self.transport.send(P.READY)
                self.peer.wait(lambda: self.peer.ready, f"the {self.peer.name} side to initialize",
                               lambda: self.transport.send(P.READY), timeout=self.init_timeout)
            finally:
                beating.set()
                beater.join()
            go = time.perf_counter()              # both sides start now: each has the other's READY
            for obs in observers:
                if hasattr(obs, "start_clock"):
                    obs.start_clock(go)
            schedule = [(obs.every, obs.step_complete) for obs in observers]
            stepping[0] = time.perf_counter()
            for n in range(scenario.duration_ticks):
                self.before_tick(n)
                sim.step_tick(n)
                ticks_done = n + 1
                self.after_tick(n)
                for every, step_complete in schedule:
                    if ticks_done % every == 0:
                        step_complete(view, ticks_done)
            stepping[1] = time.perf_counter()
            self.finish()
            summary["completed"] = True
        except UnitFailure as e:
            summary.update(error=str(e), failed_unit=e.unit, failed_time=e.time, blame=self.side)
            self.send_failed(f"{e}")
        except PeerFailure as e:
            summary.update(error=str(e), blame=e.blame, failed_time=ticks_done * scenario.base_step)
            self.send_failed(f"stopped because {e}")
        except KeyboardInterrupt as e:
            summary.update(error=interrupts.reason(e), blame=self.side, failed_time=ticks_done * scenario.base_step)
            self.send_failed(interrupts.reason(e))
        except OSError as e:
            summary.update(error=f"writing the results failed: {e}", blame=self.side)
            self.send_failed(summary["error"])
        finally:
            with interrupts.shielded():
                wall = time.perf_counter() - wall0
                sim_time = ticks_done * scenario.base_step
                stepped = (stepping[1] or time.perf_counter()) - stepping[0] if stepping[0] is not None else 0.0
                summary.update(wall_time_s=wall, simulated_time_s=sim_time,
                               real_time_factor=(sim_time / wall) if wall > 0 else math.inf,
                               stepping_wall_s=stepped,
                               stepping_real_time_factor=(sim_time / stepped) if stepped > 0 else None,
                               channels=sim.channel_stats(), network=self.peer.net_stats(),
                               transport=self.transport.stats())
                try:
                    for obs in started:
                        summary.update(obs.simulation_finished(view, ticks_done) or {})
                finally:
                    sim.close()
                    self._device_report(summary)
        return summary

    def _device_report(self, summary: dict) -> None:
        """The device bridge's statistics, and its warnings (a slow device) among the side's."""
        rt = self.sim.units.get(self.sim.device.get("unit", "master")) if self.sim.device else None
        if rt is not None and hasattr(rt.loaded, "report"):
            summary["device"] = rt.loaded.report()
            summary.setdefault("warnings", []).extend(summary["device"]["warnings"])

    def _beat_while_loading(self, stop: threading.Event) -> None:
        while not stop.wait(HEARTBEAT_S):
            self.transport.send(P.PROGRESS, tick=-1, counts=[0] * len(self.plan.outgoing(self.side)))


def pace_ticks(scenario, plan: SplitPlan, side: str) -> int:
    """A side's paced period in ticks: its fastest unit (or, with scripted inputs only, its fastest input)."""
    steps = [scenario.units[u].step_ticks for u in plan.sides[side]]
    steps += [inp.rate_ticks for i, inp in enumerate(scenario.inputs) if plan.input_side[i] == side]
    return min(steps) if steps else 1


def haptic_side(scenario, plan: SplitPlan) -> str:
    """The side paced fastest (the 1 kHz haptic loop); the first listed on a tie."""
    return min(plan.names, key=lambda s: pace_ticks(scenario, plan, s))


class SidePacer(RealtimePacer):
    """A side's pacer: busy-waits (RealtimePacer), its clock started by the side when it has the peer's READY.

    Both sides start together then, so their clocks agree: a slow first period (cold caches, the first camera
    frame) is lateness the side catches up, not an offset between the sides for the whole run, which the cue's
    age would show (RealtimePacer's clock starts at the end of the first period, minus one period)."""

    def start_clock(self, t: float) -> None:
        """Period 0 starts at ``t`` (time.perf_counter)."""
        self.start = self.resumed = t


class SleepingPacer(SidePacer):
    """The slower side's pacer: sleeps all but the last SPIN_S of a wait, leaving the CPU to the haptic side."""

    SPIN_S = 0.0003


class FifoPacer(SidePacer):
    """A side's pacer under SCHED_FIFO: it sleeps to 250 us before the deadline, then spins.

    A real-time task wakes up at once (it preempts every normal task), so sleeping costs little lateness,
    and a task that spins at 100 % would be throttled by the kernel (sched_rt_runtime_us: 950 ms of every
    second), i.e. stopped for 50 ms each second."""

    SPIN_S = 0.00025


def pacer_for(side_sim: SideSimulation, plan: SplitPlan, side: str, fifo: bool = False) -> RealtimePacer:
    """Under SCHED_FIFO a side sleeps, then spins; otherwise the haptic side busy-waits (as RealtimePacer does)
    and the other side sleeps while it waits."""
    sc = side_sim.full
    pace = pace_ticks(sc, plan, side)
    if fifo:
        cls = FifoPacer
    else:
        cls = SidePacer if side == haptic_side(sc, plan) else SleepingPacer
    return cls(pace * sc.base_step, sc.duration_ticks // pace, pace)


def apply_scheduling(config: dict) -> dict:
    """CPU affinity and priority asked for this side; what was applied (or why not) goes in its result."""
    done = {}
    cpus = config.get("cpus")
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
            done["cpus"] = sorted(os.sched_getaffinity(0))
        except (OSError, AttributeError) as e:
            done["cpus_error"] = str(e)
    if config.get("rt_priority"):
        try:         # the processes the units start (the Vision worker) do not inherit it: schedule_helpers
            os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                  os.sched_param(int(config["rt_priority"])))
            done["policy"] = f"SCHED_FIFO {int(config['rt_priority'])}"
        except (OSError, AttributeError) as e:
            done["policy_error"] = str(e)
    if config.get("nice"):
        try:
            done["nice"] = os.nice(int(config["nice"]))
        except OSError as e:
            done["nice_error"] = str(e)
    return done


def helper_priority(config: dict) -> int:
    """SCHED_FIFO priority of the processes a side's units start: one below the side's (0: none, SCHED_OTHER)."""
    return max(int(config.get("rt_priority") or 0) - 1, 0)


def schedule_helpers(priority: int) -> list[dict]:
    """Every thread of the processes this side's units have started (the Vision worker, which renders the
    camera frames) to SCHED_FIFO ``priority``: above everything else on the side's CPUs, so that a frame is
    done before the side joins it, and below the side, which preempts it as soon as its period starts.
    They run on the side's CPUs (inherited). What was applied, per process, or why not."""
    def fifo(tid):
        os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    return _each_helper_thread(fifo, lambda pid: {"policy": _policy(pid)})


HELPER_NICE = 10
"""Real time without SCHED_FIFO: the processes a side's units start are niced by this (no privilege needed), so
that the side, on the same CPU, preempts them (measured: the robot side's late periods 12-14 % -> 5 %, at load
1.6; against other work at nice 0 the worker then gets less of the CPU)."""


def nice_helpers(increment: int) -> list[dict]:
    """Every thread of the processes this side's units have started niced by ``increment`` (at most 19)."""
    def nice(tid):
        os.setpriority(os.PRIO_PROCESS, tid, min(os.getpriority(os.PRIO_PROCESS, tid) + increment, 19))
    return _each_helper_thread(nice, lambda pid: {"nice": os.getpriority(os.PRIO_PROCESS, pid)})


def _each_helper_thread(apply, report) -> list[dict]:
    """``apply(tid)`` to every thread of every descendant of this process; per process ``report(pid)`` (what the
    kernel has now) or the error."""
    done = []
    for pid in _descendants(os.getpid()):
        entry = {"pid": pid}
        try:
            for tid in map(int, os.listdir(f"/proc/{pid}/task")):
                try:
                    apply(tid)
                except ProcessLookupError:      # a thread that has just ended
                    pass
            entry.update(report(pid))
        except (OSError, AttributeError) as e:
            entry["policy_error"] = str(e)
        done.append(entry)
    return done


def _policy(pid: int) -> str:
    """A process's scheduling policy and priority, as the kernel has them ("SCHED_FIFO 48")."""
    policy = os.sched_getscheduler(pid) & ~os.SCHED_RESET_ON_FORK
    names = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
             if hasattr(os, n)}
    return f"{names.get(policy, policy)} {os.sched_getparam(pid).sched_priority}"


def _descendants(pid: int) -> list[int]:
    """The processes started by ``pid``, and by them (each process's parent, from /proc/PID/stat)."""
    children: dict[int, list[int]] = {}
    try:
        entries = list(os.scandir("/proc"))
    except OSError:                             # no /proc: no helpers found
        return []
    for entry in entries:
        if entry.name.isdigit():
            try:
                stat = Path(entry.path, "stat").read_text(encoding="utf-8", errors="replace")
            except OSError:                     # ended meanwhile
                continue
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])     # "pid (comm) state ppid ..."
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return sorted(found)


# ------------------------------------------------------------------ the child process

def _watch_stdin(stop_reason: dict) -> None:
    """``STOP [side reason]`` or end of stdin (the coordinator is gone): stop this side like SIGTERM."""
    stop_reason["why"] = "the coordinator is gone (stdin closed)"
    for line in sys.stdin:
        words = line.split(maxsplit=2)
        if words and words[0] == "STOP":
            if len(words) == 3:
                stop_reason["blame"], stop_reason["why"] = words[1], words[2].strip()
            else:
                stop_reason["why"] = "stopped by the coordinator"
            break
    _STOPPED.set()
    os.kill(os.getpid(), signal.SIGTERM)


_STOPPED = threading.Event()
_STOP_REASON: dict = {}


PROG = "python -m telecosim.orchestrator.split.side"


def read_config(path: Path) -> dict:
    """The side's CONFIG.json, checked: ``BadInput`` naming the file and the field."""
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise BadInput(f"{path}: cannot read the side's configuration: {e.strerror or e}") from None
    except ValueError as e:                     # not JSON, or not UTF-8
        raise BadInput(f"{path}: not a JSON configuration: {e}") from None
    if not isinstance(config, dict):
        raise BadInput(f"{path}: expected a JSON object of the side's settings, got {type(config).__name__}")
    fields = [("side", "the side's name"), ("side_dir", "a folder for its results"),
              ("host", "the address to bind, e.g. 127.0.0.1 or 0.0.0.0")]
    for key, what in fields:
        if (key in config or key != "host") and not (isinstance(config.get(key), str) and config.get(key)):
            raise BadInput(f"{path}: {key}: expected {what}, got {config.get(key)!r}")
    if not isinstance(config.get("scenario"), dict):
        raise BadInput(f'{path}: scenario: expected {{"path": FILE}} or {{"text": YAML, "origin": FILE}}, '
                       f"got {config.get('scenario')!r}")
    if not {"resolved", "path", "text"} & set(config["scenario"]):
        raise BadInput(f'{path}: scenario: expected {{"path": FILE}} or {{"text": YAML, "origin": FILE}}, '
                       f"got {config['scenario']!r}")
    port = config.get("port", 0)
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise BadInput(f"{path}: port: expected a UDP port from 0 (any free one) to 65535, got {port!r}")
    try:
        check_run(config.get("realtime", False), config.get("rt_priority"), config.get("nice"),
                  config.get("peer_timeout"), config.get("device"), config.get("init_timeout"))
    except BadInput as e:
        raise BadInput(f"{path}: {e}") from None
    return config


def _listen(config: dict, path: Path):
    host, port = config.get("host", "127.0.0.1"), config.get("port", 0)
    try:
        token = P.parse_token(config.get("token"), f"{path}: token")     # the run's, shared with the peer
    except ValueError as e:
        raise BadInput(str(e)) from None
    try:
        return P.Transport(host, port, token)
    except (OSError, OverflowError, UnicodeError) as e:      # busy port, an address not of this machine
        raise BadInput(f"{path}: cannot listen on UDP {host}:{port}: {getattr(e, 'strerror', None) or e}") from None


def _read_peer(transport) -> None:
    words = sys.stdin.readline().split()
    if len(words) != 3 or words[0] != "PEER" or not words[2].isdigit() or not 1 <= int(words[2]) <= 65535:
        raise BadInput(f"expected 'PEER HOST PORT' (a port from 1 to 65535) on stdin, got {' '.join(words)!r}")
    try:
        transport.connect(words[1], int(words[2]))
    except (OSError, UnicodeError) as e:
        raise BadInput(f"PEER {words[1]} {words[2]}: cannot reach it: {getattr(e, 'strerror', None) or e}") from None


def main(argv=None) -> int:
    """Exit 0: completed; 1: the side failed or was stopped (result.json says why); 2: bad configuration,
    port or PEER line (said on stderr; nothing written)."""
    parser = argparse.ArgumentParser(prog=PROG)
    parser.add_argument("config")
    args = parser.parse_args(argv)
    try:
        with interrupts.handled():
            return _run_side(Path(args.config))
    except KeyboardInterrupt as e:               # before the side started (nothing to keep)
        print(f"{PROG}: {interrupts.reason(e)}: stopped", file=sys.stderr)
        return 1
    except BadInput as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2


def _run_side(config_path: Path) -> int:
    # cycle: split.run imports this module; a child side is __main__, which run at the top would load twice
    from telecosim.orchestrator.split.run import device_scenario, scenario_from_config

    config = read_config(config_path)
    side = config["side"]
    scenario = device_scenario(scenario_from_config(config), config.get("device"))
    plan = plan_split(scenario, config.get("sides"), config.get("realtime", False))
    if side not in plan.names:
        raise BadInput(f"{config_path}: side: expected one of {', '.join(plan.names)}, got {side!r}")
    side_dir = Path(config["side_dir"])
    scheduling = apply_scheduling(config)
    transport = _listen(config, config_path)
    summary = {"side": side, "completed": False, "error": None, "blame": side}
    try:
        print(f"SCHEDULING {json.dumps(scheduling)}\nPORT {transport.address[1]}", flush=True)   # one write
        _read_peer(transport)
        side_dir.mkdir(parents=True, exist_ok=True)
        threading.Thread(target=_watch_stdin, args=(_STOP_REASON,), daemon=True).start()
        run_dir = config.get("run_dir")
        scenario = in_run_folder(scenario, Path(run_dir) if run_dir else None)
        realtime = config.get("realtime", False)
        runner = Side(scenario, plan, side, transport, realtime=realtime,
                      peer_timeout=config.get("peer_timeout", DEFAULT_PEER_TIMEOUT_S),
                      init_timeout=config.get("init_timeout", DEFAULT_INIT_TIMEOUT_S), device=config.get("device"))
        if realtime and "policy" in scheduling and helper_priority(config):
            runner.on_loaded = lambda: scheduling.update(helpers=schedule_helpers(helper_priority(config)))
        elif realtime and "policy" not in scheduling:
            runner.on_loaded = lambda: scheduling.update(helpers=nice_helpers(HELPER_NICE))
        recorder = Recorder.for_run(side_dir, runner.sim.scenario, realtime)
        observers = [recorder]
        if realtime:
            observers.append(pacer_for(runner.sim, plan, side, fifo="policy" in scheduling))
        summary = runner.run(observers)
        summary["rows_written"] = recorder.rows_written
        summary["scheduling"] = scheduling
        summary["columns"] = recorder.columns
    except BadInput:
        raise
    except KeyboardInterrupt as e:
        summary["error"] = interrupts.reason(e)
    except Exception as e:  # noqa: BLE001 — whatever it is, it is this side's failure, reported
        summary["error"] = f"{type(e).__name__}: {e}"
        try:
            transport.send(P.FAILED, text=summary["error"])
        except OSError:
            pass
    finally:
        with interrupts.shielded():
            transport.close()
    with interrupts.shielded():
        _told_as_interrupted(summary)
        try:
            side_dir.mkdir(parents=True, exist_ok=True)
            write_json_atomic(side_dir / "result.json", summary)
        except OSError as e:
            print(f"{PROG}: error: writing {side_dir / 'result.json'} failed: {e}", file=sys.stderr)
            return 1
    if not summary.get("completed"):
        print(f"{PROG}: the {side} side stopped: {summary.get('error')}", file=sys.stderr)
    return 0 if summary.get("completed") else 1


def _told_as_interrupted(summary: dict) -> None:
    """A side that did not complete because of a signal says so: the signal, not the unit it cut into;
    stopped from outside (SIGTERM, or STOP from the coordinator), it is not the side at fault."""
    if summary.get("completed"):
        return
    if interrupts.signalled() and summary.get("failed_unit"):     # it cut into a Python unit's step
        summary.update(error=interrupts.signalled(), failed_unit=None, blame=summary["side"])
    if summary.get("error") == interrupts.HANDLED["SIGTERM"]:
        summary["stopped_from_outside"] = True     # not this side's own failure
        if _STOPPED.is_set():
            summary["error"] = f"stopped by the coordinator: {_STOP_REASON.get('why')}"
            summary["blame"] = _STOP_REASON.get("blame", summary.get("blame"))


if __name__ == "__main__":
    sys.exit(main())
