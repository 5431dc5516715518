"""A bridge to a real haptic device, and a simulated device that speaks the same UDP interface.

The device interface (docs/split.md, "Connecting a device"): UDP datagrams in the split wire format
(orchestrator/split/protocol.py, 40-byte header "TCS1", type SAMPLE):

- device -> bridge, link 0 ("state"), 1 kHz: 8 f64 values, x[0..3] (m; axis 2 rad if rotational) then
  v[0..3] (m/s), seq counting from 0, tick = the device's own sample counter;
- bridge -> device, link 1 ("force"), once per haptic step: 4 f64 values, the force/torque to render (N),
  seq counting from 0, tick = the orchestrator's tick.

The device listens on a known port; the bridge sends first (zero force) so the device learns where to
send its state. Safety: a device that receives no force command for ``WATCHDOG_S`` (50 ms) renders zero
force; the bridge stops the run (``UnitFailure``, so the haptic side fails, tells the robot side, and the
robot side stops: the robot holds) when the device has been silent for ``timeout`` s.

``DeviceUnit`` takes the place of the scenario's MasterDevice unit on the haptic side (same variables,
same value references: every connection, record and plot of it still resolves) and the Operator unit is
dropped (the hand is real): each step it takes the newest device state, commands the device's spring
and damper toward PSPM's ȳ, tau = -B_M v - K_M (x - ȳ), and outputs x_M, v_M, lambda = K_lambda x_M and
the energy terms (work_human estimated from the energy balance: there is no force sensor).

    python -m orchestrator.split.device simulate [--port P] [--duration S]    # the simulated device
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import socket
import sys
import time

import numpy as np

from orchestrator.split import protocol as P

STATE_LINK, FORCE_LINK = 0, 1
AXES = 4
WATCHDOG_S = 0.05
DEFAULT_TIMEOUT_S = 0.1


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
        self.timeout = float(device.get("timeout", DEFAULT_TIMEOUT_S))
        self.connect_timeout = float(device.get("connect_timeout", 10.0))
        self.vr = {}
        for v in md.modelVariables:
            self.vr.setdefault(v.name.split("[")[0], []).append(v.valueReference)
        self.table = np.zeros(max(v.valueReference for v in md.modelVariables) + 1)
        for v in md.modelVariables:
            if v.start is not None and v.type == "Real":
                self.table[v.valueReference] = float(v.start)
        self.sock = None
        self.seq = 0
        self.state = None
        self.state_seq = -1
        self.heard = 0.0
        self.stats = {"states": 0, "stale": 0, "commands": 0, "max_force_N": 0.0}

    def record(self, label, text):
        self.messages.append(f"{label}: {text}")
        self._log(self.name, label, text)

    def _get(self, name):
        return self.table[self.vr[name]]

    def _set(self, name, values):
        self.table[self.vr[name]] = values

    def instantiate(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1" if self.address[0] in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sock.connect(self.address)
        self.sock.setblocking(False)

    def begin_initialization(self, start, stop, values):
        by_name = {v.name: v for v in self.md.modelVariables}
        for name, value in values.items():
            self.table[by_name[name].valueReference] = value

    def end_initialization(self):
        """Wait for the device's first state (sending zero force meanwhile); it gives x_M and v_M at t = 0."""
        deadline = time.monotonic() + self.connect_timeout
        while self.state is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no state from the device at {self.address[0]}:{self.address[1]} within "
                                   f"{self.connect_timeout:g} s")
            self._command(np.zeros(AXES), 0)
            time.sleep(0.01)
            self._poll()
        self._outputs(np.zeros(AXES), 0.0)

    def _poll(self):
        while True:
            try:
                data = self.sock.recv(P.MAX_DATAGRAM)
            except (BlockingIOError, ConnectionRefusedError):
                return
            try:
                msg = P.unpack(data)
            except P.ProtocolError:
                continue
            if msg.type != P.SAMPLE or msg.link != STATE_LINK or len(msg.payload) != 2 * AXES:
                continue
            self.stats["states"] += 1
            if msg.seq <= self.state_seq:
                self.stats["stale"] += 1
                continue
            self.state, self.state_seq, self.heard = msg.payload, msg.seq, time.monotonic()

    def _command(self, force, tick):
        try:
            self.sock.send(P.pack(P.SAMPLE, link=FORCE_LINK, seq=self.seq, tick=tick, values=force))
        except (BlockingIOError, ConnectionRefusedError):
            pass
        self.seq += 1
        self.stats["commands"] += 1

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
        self._poll()
        silent = time.monotonic() - self.heard
        if silent > self.timeout:
            self._command(np.zeros(AXES), -1)
            raise RuntimeError(f"the device at {self.address[0]}:{self.address[1]} sent no state for "
                               f"{silent * 1e3:.0f} ms (limit {self.timeout * 1e3:.0f} ms): force set to zero, run stopped")
        x, v = self.state[:AXES], self.state[AXES:]
        tau = -self._get("B_M") * v - self._get("K_M") * (x - self._get("y_bar"))
        self._command(tau, int(round(t / h)) if h else 0)
        self.stats["max_force_N"] = max(self.stats["max_force_N"], float(np.abs(tau).max()))
        before = self._stored()
        self._outputs(tau, h)
        power = (self._stored() - before) / h if h else 0.0   # from the energy balance (no force sensor)
        self._set("power_human", power)
        self._set("work_human", self._get("work_human") + power * h)

    def _stored(self):
        return float(self._get("kinetic_energy")[0] + self._get("spring_energy")[0] + self._get("energy_dissipated")[0])

    def block(self, type_, vrs, buffer=None):
        return _Block(self.table, vrs, buffer)

    def close(self):
        if self.sock is not None:
            for _ in range(3):                  # leave the device at zero force
                self._command(np.zeros(AXES), -1)
            self.sock.close()
            self.sock = None
            self.record("INFO", f"device bridge: {json.dumps(self.stats)}")


# ------------------------------------------------------------------ the simulated device

def simulate(port: int = 0, duration: float = 60.0, M: float = 0.3, B: float = 0.5, K_h: float = 200.0,
             B_h: float = 5.0, amplitude=(0.02, 0.01, 0.0, 0.0), frequency: float = 0.25, ready=None,
             out=sys.stdout) -> dict:
    """A 4-axis device held by a hand (a spring-damper to a slowly moving intended position), at 1 kHz.

    Integrates M dv/dt = F_cmd + F_hand - B v (semi-implicit Euler, 1 ms, paced to the wall clock),
    sends its state every millisecond to whoever sent it a force command, renders zero force after
    WATCHDOG_S without a command, and stops ``duration`` s after the first command."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    print(f"DEVICE PORT {sock.getsockname()[1]}", file=out, flush=True)
    if ready is not None:
        ready(sock.getsockname()[1])
    x, v = np.zeros(AXES), np.zeros(AXES)
    force, last_cmd, peer = np.zeros(AXES), None, None
    stats = {"sent": 0, "commands": 0, "watchdog_trips": 0, "max_force_N": 0.0, "late_periods": 0}
    dt, seq, k = 0.001, 0, 0
    amp = np.array(amplitude)
    while peer is None:                     # idle until a bridge sends its first command
        try:
            data, addr = sock.recvfrom(P.MAX_DATAGRAM)
            msg = P.unpack(data)
            if msg.type == P.SAMPLE and msg.link == FORCE_LINK and len(msg.payload) == AXES:
                peer, force, last_cmd = addr, msg.payload, time.monotonic()
        except (BlockingIOError, P.ProtocolError):
            time.sleep(0.001)
    start = time.monotonic()
    tripped = False
    while time.monotonic() - start < duration:
        while True:
            try:
                data, addr = sock.recvfrom(P.MAX_DATAGRAM)
            except BlockingIOError:
                break
            try:
                msg = P.unpack(data)
            except P.ProtocolError:
                continue
            if msg.type == P.SAMPLE and msg.link == FORCE_LINK and len(msg.payload) == AXES:
                peer, force, last_cmd = addr, msg.payload, time.monotonic()
                stats["commands"] += 1
                tripped = False
        if last_cmd is not None and time.monotonic() - last_cmd > WATCHDOG_S:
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
        if peer is not None:
            try:
                sock.sendto(P.pack(P.SAMPLE, link=STATE_LINK, seq=seq, tick=k, values=np.concatenate([x, v])), peer)
                seq += 1
                stats["sent"] += 1
            except OSError:
                pass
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
    return stats


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator.split.device")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="a simulated 4-axis device on UDP (prints 'DEVICE PORT n')")
    s.add_argument("--port", type=int, default=0)
    s.add_argument("--duration", type=float, default=60.0, help="seconds to run once a bridge has connected")
    s.add_argument("--stats", help="write the device's statistics (JSON) here at the end")
    args = p.parse_args(argv)
    stats = simulate(args.port, args.duration)
    if args.stats:
        with open(args.stats, "w", encoding="utf-8") as f:
            json.dump(stats, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
