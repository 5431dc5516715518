"""A bridge to a real haptic device, and a simulated device that speaks the same UDP interface.

The device interface (docs/split.md, "Connecting a device"): UDP datagrams in the split wire format
(orchestrator/split/protocol.py, 56-byte header "TCS2"):

- the handshake: the bridge sends HELLO (token zero) until the device answers READY, whose token field
  is the session's token (16 random bytes the device drew). From then on the device takes commands only
  from that bridge's address with that token, and sends its states only there, with that token; a
  HELLO from anyone else is answered FAILED ("busy"). The session ends with FINISHED from the bridge,
  or after ``SESSION_IDLE_S`` without a command;
- device -> bridge, SAMPLE link 0 ("state"), 1 kHz: 8 f64 values, x[0..3] (m; axis 1 rad) then
  v[0..3] (m/s), seq counting from 0, tick = the device's own sample counter;
- bridge -> device, SAMPLE link 1 ("force"), once per haptic step: 4 f64 values, the force/torque to
  render (N), seq counting from 0, tick = the orchestrator's tick.

Safety: a device that receives no force command for ``WATCHDOG_S`` (50 ms) renders zero force. The
bridge stops the run (``UnitFailure``, so the haptic side fails, tells the robot side, and the robot side
stops: the robot holds), commanding zero force, when the device has been silent for ``timeout`` s or sent
a state that is not finite or beyond ``MAX_POSITION`` / ``MAX_VELOCITY``; it never commands more than
``force_limit`` N per axis (default ``DEFAULT_FORCE_LIMIT_N``), and reports a device that sends its
state at less than half the haptic rate (the side's ``warnings``).

``DeviceUnit`` takes the place of the scenario's MasterDevice unit on the haptic side (same variables,
same value references: every connection, record and plot of it still resolves) and the Operator unit is
dropped (the hand is real): each step it takes the newest device state, commands the device's spring
and damper toward PSPM's ȳ, tau = -B_M v - K_M (x - ȳ), and outputs x_M, v_M, lambda = K_lambda x_M and
the energy terms (work_human estimated from the energy balance: there is no force sensor).

    python -m telecosim.orchestrator.split.device simulate [--port P] [--duration S]    # the simulated device
"""
from __future__ import annotations

if __name__ == "__main__":            # started by hand: Ctrl-C during the imports below is one line, exit 1
    from telecosim.orchestrator.core.interrupts import exit_quietly
    exit_quietly("python -m telecosim.orchestrator.split.device")

import argparse
import dataclasses
import hmac
import json
import math
import secrets
import socket
import sys
import threading
import time

import numpy as np

from telecosim.orchestrator.split import protocol as P
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.fmi.fmu_loader import FMI2
from telecosim.orchestrator.split.options import seconds

STATE_LINK, FORCE_LINK = 0, 1
AXES = 4
WATCHDOG_S = 0.05
DEFAULT_TIMEOUT_S = 0.1
DEFAULT_FORCE_LIMIT_N = 10.0     # per axis (N; N·m on the roll): set it to the device's continuous rating
MAX_POSITION = 10.0              # m (rad on the roll): a device state beyond is absurd
MAX_VELOCITY = 100.0             # m/s (rad/s)
SESSION_IDLE_S = 1.0             # a device frees its session after this long without a command
HELLO_EVERY_S = 0.01
SLOW_DEVICE = 0.5                # a device sending its state at less than this fraction of the haptic rate is reported


# ------------------------------------------------------------------ the scenario with a device

def with_device(scenario, unit: str = "master", drop=("operator",)):
    """The scenario with ``unit`` driven by a device and the units in ``drop`` (the simulated hand) removed."""
    drop = set(drop)
    keep = lambda port: port is None or port.unit not in drop  # noqa: E731
    units = {n: u for n, u in scenario.units.items() if n not in drop}
    connections = [c for c in scenario.connections if keep(c.source) and keep(c.target) and keep(c.counter)]
    inputs = [i for i in scenario.inputs if keep(i.target)]
    record = [p for p in scenario.record if keep(p)]
    plots = [pl for pl in scenario.plots if all(keep(p) for p in pl.signals)]

    def mentions(value):
        if isinstance(value, str):
            return any(value.startswith(f"{d}.") for d in drop)
        if isinstance(value, dict):
            return any(mentions(v) for v in value.values())
        if isinstance(value, list):
            return any(mentions(v) for v in value)
        return False
    summary = {k: v for k, v in (scenario.summary or {}).items() if not mentions(v)} or None
    out = dataclasses.replace(scenario, units=units, connections=connections, inputs=inputs, record=record,
                              plots=plots, summary=summary)
    out.device_unit = unit
    return out


def state_problem(state) -> str | None:
    """Why a device state (x[0..3], v[0..3]) cannot be used, or None."""
    if len(state) != 2 * AXES:
        return f"a state of {len(state)} values, expected {2 * AXES}"
    for i, value in enumerate(state):
        name = f"x[{i}]" if i < AXES else f"v[{i - AXES}]"
        limit = MAX_POSITION if i < AXES else MAX_VELOCITY
        if not math.isfinite(value) or abs(value) > limit:
            return f"{name} = {value:g}, not a finite number within ±{limit:g}"
    return None


def force_limits(value) -> np.ndarray:
    """The per-axis force limit from a number or a list of 4 (N), each finite and > 0."""
    try:
        limits = np.broadcast_to(np.asarray(value, dtype=float), (AXES,)).copy()
    except (TypeError, ValueError):
        limits = np.full(AXES, math.nan)
    if isinstance(value, bool) or not (np.all(np.isfinite(limits)) and np.all(limits > 0)):
        raise ValueError(f"device force_limit: expected a finite number of N > 0 (or {AXES} of them), got {value!r}")
    return limits


# ------------------------------------------------------------------ the bridge unit

class _Block:
    """Block/StringBlock's interface over the DeviceUnit's value table."""

    def __init__(self, table: np.ndarray, vrs, buffer=None):
        self.table = table
        self.vrs = np.array(vrs, dtype=int)
        self.view = buffer if buffer is not None else np.zeros(len(vrs))

    def read(self):
        self.view[:] = self.table[self.vrs]
        return self.view

    def get(self):
        return self.read().astype(float)

    def write(self):
        self.table[self.vrs] = self.view

    def set(self, values):
        self.view[:] = values
        self.write()


class DeviceUnit:
    """Stands in for a LoadedUnit of MasterDevice: the same variables, backed by a device over UDP."""

    def __init__(self, name: str, md, device: dict, log):
        self.name, self.md, self._log = name, md, log
        self.messages: list[str] = []
        self.address = (device.get("host", "127.0.0.1"), int(device["port"]))
        self.where = f"the device at {self.address[0]}:{self.address[1]}"
        self.timeout = float(device.get("timeout", DEFAULT_TIMEOUT_S))
        self.connect_timeout = float(device.get("connect_timeout", 10.0))
        self.force_limit = force_limits(device.get("force_limit", DEFAULT_FORCE_LIMIT_N))
        self.vr = {}
        for v in md.modelVariables:
            self.vr.setdefault(v.name.split("[")[0], []).append(v.valueReference)
        self.table = np.zeros(max(v.valueReference for v in md.modelVariables) + 1)
        for v in md.modelVariables:
            if v.start is not None and v.type == "Real":
                self.table[v.valueReference] = float(v.start)
        self.transport = None
        self.seq = 0
        self.state = None
        self.state_seq = -1
        self.invalid = None             # why the device's first unusable state was unusable
        self.heard = 0.0
        self.first_heard = None
        self.step_h = None
        self.stats = {"states": 0, "stale": 0, "ignored": 0, "commands": 0, "max_force_N": 0.0, "clamped": 0,
                      "force_limit_N": self.force_limit.tolist()}
        self.warnings: list[str] = []
        self._keeping = None            # (thread, stop event) between initialization and the first step
        # what the master reads of every unit (fmu_loader.LoadedUnit's): the device stands for the FMI 2.0
        # MasterDevice whose description it has, and never asks to stop
        self.fmi = FMI2
        self.instantiated = self.initialized = False
        self.stop_request = None

    def record(self, label, text):
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def _get(self, name):
        return self.table[self.vr[name]]

    def _set(self, name, values):
        self.table[self.vr[name]] = values

    def instantiate(self):
        local = self.address[0] in ("127.0.0.1", "localhost")
        self.transport = P.Transport("127.0.0.1" if local else "0.0.0.0", 0, token=None)   # None until the handshake
        self.transport.connect(*self.address)
        self.instantiated = True

    def begin_initialization(self, start, stop, values):
        by_name = {v.name: v for v in self.md.modelVariables}
        for name, value in values.items():
            self.table[by_name[name].valueReference] = value

    def end_initialization(self):
        """The handshake, then the device's first state (sending zero force meanwhile): x_M and v_M at t = 0."""
        deadline = time.monotonic() + self.connect_timeout
        self._handshake(deadline)
        while self.state is None and self.invalid is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no state from {self.where} within {self.connect_timeout:g} s")
            self._command(np.zeros(AXES), 0)
            time.sleep(0.01)
            self._poll()
        if self.invalid is not None:
            self._stop(f"sent an unusable state ({self.invalid})")
        self._outputs(np.zeros(AXES), 0.0)
        stop = threading.Event()
        thread = threading.Thread(target=self._keep_session, args=(stop,), daemon=True)
        self._keeping = (thread, stop)
        thread.start()
        self.initialized = True

    def _keep_session(self, stop):
        """Until the first step (the peer may take minutes to load): zero force, which keeps the session
        (and the device's watchdog) alive, and the newest state read."""
        while not stop.wait(HELLO_EVERY_S):
            self._poll()
            self._command(np.zeros(AXES), 0)

    def _stop_keeping(self):
        if self._keeping is not None:
            thread, stop = self._keeping
            stop.set()
            thread.join()
            self._keeping = None

    def _handshake(self, deadline):
        """HELLO until the device gives this bridge its session (READY and the token)."""
        while True:
            if time.monotonic() > deadline:
                raise RuntimeError(f"{self.where} did not answer the handshake (HELLO) within "
                                   f"{self.connect_timeout:g} s")
            self.transport.send(P.HELLO)
            msg = self.transport.receive(HELLO_EVERY_S)
            while msg is not None:
                if msg.type == P.READY and msg.token != P.NO_TOKEN:
                    self.transport.token = msg.token
                    return
                if msg.type == P.FAILED:
                    raise RuntimeError(f"{self.where} refused the session: {msg.payload[:200]}")
                msg = self.transport.receive(0.0)

    def _poll(self):
        while (msg := self.transport.receive(0.0)) is not None:
            if msg.type != P.SAMPLE or msg.link != STATE_LINK:
                self.stats["ignored"] += 1            # e.g. a READY repeated for a repeated HELLO
                continue
            self.stats["states"] += 1
            if msg.seq <= self.state_seq:
                self.stats["stale"] += 1
                continue
            problem = state_problem(msg.payload)
            if problem is not None:
                self.invalid = self.invalid or problem
                continue
            now = time.monotonic()
            self.state, self.state_seq, self.heard = msg.payload, msg.seq, now
            self.first_heard = self.first_heard or now
            self.stats["accepted"] = self.stats.get("accepted", 0) + 1

    def _command(self, force, tick):
        self.transport.send(P.SAMPLE, link=FORCE_LINK, seq=self.seq, tick=tick, values=force)
        self.seq += 1
        self.stats["commands"] += 1

    def _stop(self, why):
        """Zero force, and the run stops naming the device."""
        self._command(np.zeros(AXES), -1)
        raise RuntimeError(f"{self.where} {why}: force set to zero, run stopped")

    def _outputs(self, tau, h):
        x, v = self.state[:AXES], self.state[AXES:]
        y_bar = self._get("y_bar")
        M, B, K = self._get("M"), self._get("B_M"), self._get("K_M")
        self._set("x_M", x)
        self._set("v_M", v)
        self._set("lambda", self._get("K_lambda") * x)
        self._set("tau", tau)
        self._set("kinetic_energy", np.sum(0.5 * M * v * v))
        self._set("spring_energy", np.sum(0.5 * K * (x - y_bar) ** 2))
        self._set("energy_dissipated", self._get("energy_dissipated") + np.sum(B * v * v) * h)

    def do_step(self, t, h):
        self._stop_keeping()
        self.step_h = h
        self._poll()
        if self.invalid is not None:
            self._stop(f"sent an unusable state ({self.invalid})")
        silent = time.monotonic() - self.heard
        if silent > self.timeout:
            self._stop(f"sent no state for {silent * 1e3:.0f} ms (limit {self.timeout * 1e3:.0f} ms)")
        x, v = self.state[:AXES], self.state[AXES:]
        wanted = -self._get("B_M") * v - self._get("K_M") * (x - self._get("y_bar"))
        if not np.all(np.isfinite(wanted)):
            self._stop(f"would be commanded a force that is not finite ({wanted.tolist()})")
        tau = np.clip(wanted, -self.force_limit, self.force_limit)
        if not np.array_equal(tau, wanted):
            self.stats["clamped"] += 1
        self._command(tau, int(round(t / h)) if h else 0)
        self.stats["max_force_N"] = max(self.stats["max_force_N"], float(np.abs(tau).max()))
        before = self._stored()
        self._outputs(tau, h)
        power = (self._stored() - before) / h if h else 0.0   # from the energy balance (no force sensor)
        self._set("power_human", power)
        self._set("work_human", self._get("work_human") + power * h)

    def _stored(self):
        return float(self._get("kinetic_energy")[0] + self._get("spring_energy")[0] + self._get("energy_dissipated")[0])

    def block(self, type_, vrs, buffer=None, variables=None):
        """The master's view of some of the device's variables (all Real scalars: ``variables`` has no arrays)."""
        return _Block(self.table, vrs, buffer)

    def report(self) -> dict:
        """The bridge's statistics: states, commands, forces, the device's rate (and a warning if it is slow)."""
        out = {**self.stats, "transport": self.transport.stats() if self.transport else None}
        accepted = self.stats.get("accepted", 0)
        if accepted >= 2 and self.heard > self.first_heard:
            out["state_rate_hz"] = (accepted - 1) / (self.heard - self.first_heard)
            if self.step_h:
                expected = 1.0 / self.step_h
                out["expected_rate_hz"] = expected
                if out["state_rate_hz"] < SLOW_DEVICE * expected:
                    text = (f"{self.where} sent its state at {out['state_rate_hz']:.3g} Hz, far below the haptic "
                            f"rate of {expected:.4g} Hz: the bridge rendered stale states")
                    if text not in self.warnings:
                        self.warnings.append(text)
        out["warnings"] = list(self.warnings)
        return out

    def close(self):
        self._stop_keeping()
        if self.transport is not None:
            for _ in range(3):                  # leave the device at zero force, and end the session
                self._command(np.zeros(AXES), -1)
            self.transport.send(P.FINISHED, tick=-1, counts=[])
            report = self.report()
            self.transport.close()
            self.transport = None
            for text in report["warnings"]:
                self.record("WARNING", text)
            self.record("INFO", f"device bridge: {json.dumps({k: v for k, v in report.items() if k != 'warnings'})}")


# ------------------------------------------------------------------ the device's end

class DeviceSession:
    """The device's end of the interface: one bridge at a time, the one that did the handshake.

    ``commands()`` takes what has arrived: HELLOs (answered: READY with a new token, or FAILED "busy"),
    and the force commands of the session's bridge (its address, its token, 4 finite values, newer seq);
    everything else is dropped and counted. ``send_state`` sends to that bridge only."""

    def __init__(self, sock):
        self.sock = sock
        self.bridge = None
        self.token = None
        self.last_seq = -1
        self.opened = self.last_command = None          # time.monotonic()
        self.stats = {"sessions": 0, "refused": 0, "rejected": 0}

    def commands(self) -> list[np.ndarray]:
        forces = []
        now = time.monotonic()
        if self.bridge is not None and now - (self.last_command or self.opened) > SESSION_IDLE_S:
            self._end()
        while True:
            try:
                data, sender = self.sock.recvfrom(P.MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                return forces
            try:
                msg = P.unpack(data)
            except P.ProtocolError:
                self.stats["rejected"] += 1
                continue
            if msg.type == P.HELLO:
                self._hello(sender, now)
            elif sender != self.bridge or not hmac.compare_digest(msg.token, self.token):
                self.stats["rejected"] += 1
            elif msg.type == P.FINISHED:
                self._end()
            elif (msg.type == P.SAMPLE and msg.link == FORCE_LINK and len(msg.payload) == AXES
                  and msg.seq > self.last_seq and np.all(np.isfinite(msg.payload))):
                self.last_seq, self.last_command = msg.seq, now
                forces.append(msg.payload)
            else:
                self.stats["rejected"] += 1

    def _hello(self, sender, now):
        if self.bridge is None:
            self.bridge, self.token, self.last_seq = sender, secrets.token_bytes(P.TOKEN_BYTES), -1
            self.opened, self.last_command = now, None
            self.stats["sessions"] += 1
        if sender == self.bridge:                 # again for a repeated HELLO: the first answer may be lost
            self.sock.sendto(P.pack(P.READY, token=self.token), sender)
        else:
            self.stats["refused"] += 1
            self.sock.sendto(P.pack(P.FAILED, text="busy: the device serves another bridge"), sender)

    def _end(self):
        self.bridge = self.token = None

    def send_state(self, seq: int, tick: int, values) -> bool:
        if self.bridge is None:
            return False
        try:
            self.sock.sendto(P.pack(P.SAMPLE, token=self.token, link=STATE_LINK, seq=seq, tick=tick, values=values),
                             self.bridge)
        except OSError:
            return False
        return True


# ------------------------------------------------------------------ the simulated device

def simulate(port: int = 0, duration: float = 60.0, M: float = 0.3, B: float = 0.5, K_h: float = 200.0,
             B_h: float = 5.0, amplitude=(0.02, 0.01, 0.0, 0.0), frequency: float = 0.25, ready=None,
             out=sys.stdout, rate_hz: float = 1000.0) -> dict:
    """A 4-axis device held by a hand (a spring-damper to a slowly moving intended position), at 1 kHz.

    Integrates M dv/dt = F_cmd + F_hand - B v (semi-implicit Euler, 1 ms, paced to the wall clock),
    serves one bridge at a time (DeviceSession: the one that did the handshake), sends it its state
    ``rate_hz`` times a second (every millisecond by default), renders zero force after WATCHDOG_S
    without a command, and stops ``duration`` s after the first command."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    print(f"DEVICE PORT {sock.getsockname()[1]}", file=out, flush=True)
    if ready is not None:
        ready(sock.getsockname()[1])
    session = DeviceSession(sock)
    x, v = np.zeros(AXES), np.zeros(AXES)
    force, last_cmd = np.zeros(AXES), None
    stats = {"sent": 0, "commands": 0, "watchdog_trips": 0, "max_force_N": 0.0, "late_periods": 0}
    dt, seq, k = 0.001, 0, 0
    send_every = max(1, round(1.0 / (rate_hz * dt)))
    amp = np.array(amplitude)
    while last_cmd is None:                 # idle until a bridge has a session and sends its first command
        commands = session.commands()
        if commands:
            force, last_cmd = commands[-1], time.monotonic()
        else:
            time.sleep(0.001)
    start = time.monotonic()
    tripped = False
    while time.monotonic() - start < duration:
        commands = session.commands()
        if commands:
            force, last_cmd = commands[-1], time.monotonic()
            stats["commands"] += len(commands)
            tripped = False
        if time.monotonic() - last_cmd > WATCHDOG_S or session.bridge is None:
            if not tripped:
                stats["watchdog_trips"] += 1
                tripped = True
            force = np.zeros(AXES)
        t = k * dt
        x_d = amp * np.sin(2 * np.pi * frequency * t)
        hand = K_h * (x_d - x) - B_h * v
        v = v + dt * (force + hand - B * v) / M
        x = x + dt * v
        stats["max_force_N"] = max(stats["max_force_N"], float(np.abs(force).max()))
        if k % send_every == 0 and session.send_state(seq, k, np.concatenate([x, v])):
            seq += 1
            stats["sent"] += 1
        k += 1
        deadline = start + k * dt
        now = time.monotonic()
        if now > deadline:
            stats["late_periods"] += 1
        elif deadline - now > 0.0003:
            time.sleep(deadline - now - 0.0003)
        while time.monotonic() < deadline:
            pass
    sock.close()
    stats["periods"] = k
    stats.update(session.stats)
    return stats


PROG = "python -m telecosim.orchestrator.split.device"


def _port(text: str) -> int:
    if not text.isdigit() or not 0 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a UDP port from 0 (any free one) to 65535, got {text!r}")
    return int(text)


def _writable_file(path) -> bool:
    import os
    try:                          # a name too long for the OS, a NUL in it: not a file it can write
        return not path.is_dir() and path.parent.is_dir() and os.access(path.parent, os.W_OK)
    except (OSError, ValueError):
        return False


def main(argv=None) -> int:
    """Exit 0: the device ran its duration; 1: it failed or was interrupted; 2: bad options, or a port it
    cannot listen on (nothing written)."""
    import errno
    from pathlib import Path

    p = argparse.ArgumentParser(prog=PROG)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="a simulated 4-axis device on UDP (prints 'DEVICE PORT n')")
    s.add_argument("--port", type=_port, default=0, help="the UDP port on 127.0.0.1 (default: any free one)")
    s.add_argument("--duration", type=seconds, default=60.0, help="seconds to run once a bridge has connected")
    s.add_argument("--stats", help="write the device's statistics (JSON) here at the end")
    args = p.parse_args(argv)
    stats_path = Path(args.stats) if args.stats else None
    if stats_path is not None and not _writable_file(stats_path):
        print(f"{PROG}: error: --stats {args.stats!r}: expected a new or writable file in an existing folder",
              file=sys.stderr)
        return 2
    try:
        with interrupts.handled():
            stats = simulate(args.port, args.duration, out=sys.stdout)   # the stdout of now, not of import
    except KeyboardInterrupt as e:
        print(f"{PROG}: {interrupts.reason(e)}: stopped", file=sys.stderr)
        return 1
    except OSError as e:
        if e.errno in (errno.EADDRINUSE, errno.EACCES, errno.EADDRNOTAVAIL):
            print(f"{PROG}: error: --port {args.port}: cannot listen on UDP 127.0.0.1:{args.port}: "
                  f"{e.strerror}", file=sys.stderr)
            return 2
        print(f"{PROG}: error: the simulated device failed: {e}", file=sys.stderr)
        return 1
    if stats_path is not None:
        try:
            stats_path.write_text(json.dumps(stats), encoding="utf-8")
        except OSError as e:
            print(f"{PROG}: error: writing --stats {args.stats} failed: {e.strerror or e}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
