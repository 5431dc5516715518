"""Only its peer can drive a split run or a device (issue 24, section 3; docs/split.md, "Trust").

Every attack comes from another local socket on 127.0.0.1. The split-run attacks are sent to a side
in the gap between its socket being bound (it has printed PORT) and its knowing its peer (PEER on
stdin): the coordinator's ``_read_port`` is wrapped so that they are queued there, every time. Each
must be dropped and counted, and the run must stay what it is without them (bit for bit as one process
in exact mode). What the peer itself sends is checked against what it can have sent.
"""
from __future__ import annotations

import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from telecosim.orchestrator.front.runner import load_scenario, run_in_memory
from telecosim.orchestrator.split import plan_split, run_split_in_memory
from telecosim.orchestrator.split import protocol as P
from telecosim.orchestrator.split import run as R
from telecosim.orchestrator.split.peer import Peer, PeerFailure, SplitLink

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
CUE = "downlink.pspm.f"            # the haptic loop's one crossing link: robot -> operator, 4 values, every 2 ticks


def _haptic(duration):
    raw = yaml.safe_load((SCENARIOS / "haptic_loop.yaml").read_text(encoding="utf-8"))
    raw["duration"] = duration
    return load_scenario(raw, origin=SCENARIOS / "haptic_loop.yaml")


@pytest.fixture
def attacker():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


def _in_the_gap(monkeypatch, attacker, side, datagrams):
    """``datagrams`` reach ``side`` after it has bound its socket, before it is told its peer."""
    read_port = R._read_port

    def reading(sp, deadline):
        port = read_port(sp, deadline)
        if sp.name == side:
            for data in datagrams:
                attacker.sendto(data, ("127.0.0.1", port))
        return port
    monkeypatch.setattr(R, "_read_port", reading)


def _identical(single, split):
    assert split.summary["completed"], split.summary["error"]
    assert split.columns == single.columns
    assert np.array_equal(split.data, single.data)
    assert split.summary["channels"] == single.summary["channels"]


def _dropped(split, side):
    return split.summary["split"]["sides"][side]["transport"]["dropped"]["foreign"]


# ------------------------------------------------------------------ the start-up gap

def test_a_failed_message_from_another_socket_is_not_the_runs_error(monkeypatch, attacker):
    text = "PWNED: the robot exploded"
    _in_the_gap(monkeypatch, attacker, "operator", [P.pack(P.FAILED, text=text)] * 3)
    scenario = _haptic(0.5)
    split = run_split_in_memory(scenario)
    assert text not in str(split.summary["error"])
    _identical(run_in_memory(scenario), split)
    assert _dropped(split, "operator") == 3


def test_a_500_N_cue_from_another_socket_is_not_fed(monkeypatch, attacker):
    """A forged first sample of the cue (seq 0) would be fed and the genuine one dropped as a duplicate."""
    _in_the_gap(monkeypatch, attacker, "operator", [P.pack(P.SAMPLE, link=0, seq=0, tick=0, values=[500.0] * 4)])
    scenario = _haptic(1.0)
    split = run_split_in_memory(scenario)
    _identical(run_in_memory(scenario), split)
    assert np.abs(split.get("pspm.y")).max() < 500
    assert _dropped(split, "operator") == 1


@pytest.mark.parametrize("kind", [P.PROGRESS, P.FINISHED])
def test_a_forged_progress_does_not_let_a_side_run_ahead(monkeypatch, attacker, kind):
    """READY and 'the robot side has completed tick 10^6' (PROGRESS; FINISHED: 'and sent no cue at all')
    would let the operator side run without the cue while the robot side is held (SIGSTOP for 1 s): the
    run would complete, but not as one process (with FINISHED, the cue link silenced to the end)."""
    forged = [P.pack(P.READY), P.pack(kind, tick=10**6, counts=[0])]
    _in_the_gap(monkeypatch, attacker, "operator", forged)

    def hold_robot(procs):
        pid = procs["robot"].proc.pid
        os.kill(pid, signal.SIGSTOP)
        threading.Timer(1.0, os.kill, (pid, signal.SIGCONT)).start()
    scenario = _haptic(2.0)
    split = run_split_in_memory(scenario, on_started=hold_robot)
    _identical(run_in_memory(scenario), split)
    assert _dropped(split, "operator") == 2


def test_a_huge_sequence_number_does_not_silence_the_cue_in_real_time(monkeypatch, attacker):
    """Real time feeds the newest sample and drops older ones: a forged seq 2^62 would drop every genuine one."""
    _in_the_gap(monkeypatch, attacker, "operator",
                [P.pack(P.SAMPLE, link=0, seq=2**62, tick=0, values=[0.0] * 4)])
    split = run_split_in_memory(_haptic(1.0), realtime=True, peer_timeout=5.0)
    assert split.summary["completed"], split.summary["error"]
    net = split.summary["split"]["network"][CUE]
    assert net["duplicates"] == 0
    assert split.summary["channels"][CUE]["sent"] >= 250          # of 500 in 1 s at 500 Hz (a loaded machine may lag)
    assert _dropped(split, "operator") == 1


# ------------------------------------------------------------------ the transport

def test_the_transport_reads_only_its_peer_with_the_runs_token(attacker):
    token = bytes(range(1, 17))
    a, b = P.Transport(token=token), P.Transport(token=token)
    try:
        attacker.sendto(P.pack(P.READY, token=token), a.address)      # the token, but not the peer's address
        b.connect(*a.address)
        b.send(P.READY)                                               # before a knows its peer: kept
        time.sleep(0.05)
        a.connect(*b.address)
        b.sock.send(P.pack(P.FAILED, text="forged", token=bytes(16)))   # the peer's address, no token
        b.sock.send(b"garbage")
        msg = a.receive(1.0)
        assert msg is not None and msg.type == P.READY
        assert a.receive(0.2) is None
        assert a.dropped == {"foreign": 1, "token": 1, "undecodable": 1}
        assert a.stats()["foreign_senders"] == [f"127.0.0.1:{attacker.getsockname()[1]}"]
    finally:
        a.close()
        b.close()


def test_a_side_refuses_a_config_without_a_token(tmp_path):
    import subprocess
    import sys
    config = tmp_path / "side.json"
    config.write_text('{"side": "operator", "side_dir": "%s", "scenario": {"path": "%s"}}'
                      % (tmp_path / "out", SCENARIOS / "haptic_loop.yaml"), encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "telecosim.orchestrator.split.side", str(config)], capture_output=True,
                          text=True, cwd=ROOT, timeout=60, stdin=subprocess.DEVNULL, encoding="utf-8")
    assert done.returncode == 2, done.stderr
    assert "token: expected 32 hex digits" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ what the peer says

def _peer(realtime=False, own_done=10):
    """The operator side's view of the robot side of the haptic loop, 10 ticks done, started 1 s ago."""
    scenario = _haptic(20.0)
    plan = plan_split(scenario)
    peer = Peer("robot", None, plan, "operator", realtime, 3.0)
    peer.links[0] = SplitLink(CUE, scenario.channels["downlink"], scenario.base_step, scenario.rng(CUE),
                              np.zeros(4))
    peer.own_done = own_done
    peer.started = time.monotonic() - 1.0
    return peer


def _sample(seq, tick, width=4):
    return P.Message(P.SAMPLE, 0, seq, tick, time.time(), np.zeros(width), time.time())


def test_the_peers_genuine_samples_and_progress_pass():
    for realtime in (False, True):
        peer = _peer(realtime)
        for k in range(6):
            peer._handle(_sample(k, 2 * k))
        peer._handle(P.Message(P.PROGRESS, 0, 0, 10, time.time(), [6]))
        assert peer.next_seq[0] == 6 and peer.done == 10


@pytest.mark.parametrize("realtime", [False, True])
def test_a_sequence_number_beyond_what_the_peer_can_have_sent_is_refused(realtime):
    peer = _peer(realtime)
    with pytest.raises(PeerFailure, match=r"the robot side broke the protocol: sample number 4611686018427387904 "
                                          r"on link downlink\.pspm\.f at tick 4") as e:
        peer._handle(_sample(2**62, 4))
    assert e.value.blame == "robot"
    assert peer.next_seq[0] == 0                                 # the link is not taken over


@pytest.mark.parametrize("realtime", [False, True])
def test_a_tick_beyond_the_peers_reachable_progress_is_refused(realtime):
    """Exact: 10 ticks done + the robot side's window (200 ticks); real time: 1 s of 1 ms ticks + 0.5 s."""
    peer = _peer(realtime)
    with pytest.raises(PeerFailure, match="broke the protocol: a sample on link downlink.pspm.f sent at tick 100000"):
        peer._handle(_sample(0, 100_000))
    with pytest.raises(PeerFailure, match="broke the protocol: progress to tick 1000000, but it can have completed"):
        peer._handle(P.Message(P.PROGRESS, 0, 0, 10**6, time.time(), [0]))
    assert peer.done == -1


def test_a_sample_of_the_wrong_width_is_the_peers_protocol_error():
    """Not fed to PSPM (whose input would fail and be blamed): the peer broke the protocol."""
    peer = _peer()
    with pytest.raises(PeerFailure, match=r"the robot side broke the protocol: a sample of 3 values on link "
                                          r"downlink\.pspm\.f, which carries 4") as e:
        peer._handle(_sample(0, 0, width=3))
    assert e.value.blame == "robot"
    assert peer.links[0].stats.sent == 0


# ------------------------------------------------------------------ the device

from telecosim.orchestrator.split import device as D  # noqa: E402


class FakeDevice(threading.Thread):
    """A device's end (DeviceSession) that sends ``states(k, n)`` every millisecond (k: its sample
    counter, n: the force commands it has had) and keeps every force."""

    def __init__(self, states, period=0.001):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.session = D.DeviceSession(self.sock)
        self.states, self.period = states, period
        self.forces = []
        self.stop = threading.Event()

    def run(self):
        k = 0
        while not self.stop.wait(self.period):
            self.forces += self.session.commands()
            if self.session.send_state(k, k, self.states(k, len(self.forces))):
                k += 1

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        time.sleep(0.05)                   # the bridge's last commands (zero force)
        self.stop.set()
        self.join()
        self.sock.close()


def _master():
    return _haptic(1.0).units["master"]


def _bridge(port, **device):
    cfg = _master()
    unit = D.DeviceUnit("master", cfg.interface.md, {"host": "127.0.0.1", "port": port, "timeout": 0.5, **device},
                        lambda *a: None)
    unit.instantiate()
    unit.begin_initialization(0.0, 1.0, cfg.values)
    unit.end_initialization()
    return unit


def _steps(unit, n, h=0.001):
    for k in range(n):
        unit.do_step(k * h, h)
        time.sleep(h)


@pytest.mark.parametrize("bad", [math.nan, -math.inf, -5e301])
def test_an_unusable_device_state_gives_zero_force_and_a_clean_stop(bad):
    good = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0])
    with FakeDevice(lambda k, n: good if k < 100 else np.where(np.arange(8) == 1, bad, good)) as device:
        unit = _bridge(device.port)
        with pytest.raises(RuntimeError) as e:
            _steps(unit, 2000)
        unit.close()
    assert f"the device at 127.0.0.1:{device.port} sent an unusable state (x[1] = {bad:g}" in str(e.value)
    assert "force set to zero, run stopped" in str(e.value)
    forces = np.array(device.forces)
    assert np.all(np.isfinite(forces)) and np.abs(forces).max() <= D.DEFAULT_FORCE_LIMIT_N
    assert np.array_equal(forces[-1], np.zeros(4))


def test_the_force_is_clamped_to_the_declared_limit():
    """x_M = 0.5 m from ybar = 0 with K_M = 50 N/m asks for 25 N on axis 0; the device is declared for 2 N."""
    with FakeDevice(lambda k, n: np.array([0.5, 0, 0, 0, 0, 0, 0, 0.0])) as device:
        unit = _bridge(device.port, force_limit=2.0)
        _steps(unit, 50)
        stats = unit.report()
        unit.close()
    assert np.abs(np.array(device.forces)).max() == 2.0
    assert stats["clamped"] == 50 and stats["max_force_N"] == 2.0 and stats["force_limit_N"] == [2.0] * 4


def test_a_device_far_below_its_rate_leaves_a_warning():
    with FakeDevice(lambda k, n: np.zeros(8), period=0.05) as device:        # 20 Hz instead of 1 kHz
        unit = _bridge(device.port)
        _steps(unit, 600)
        report = unit.report()
        unit.close()
    assert report["state_rate_hz"] < 40
    assert any(f"the device at 127.0.0.1:{device.port} sent its state at" in w and "far below the haptic rate of "
               "1000 Hz" in w for w in report["warnings"]), report["warnings"]


def test_the_simulated_device_obeys_only_the_bridge_that_did_the_handshake(attacker):
    """A second local process sends 30 N commands (without the session's token, and with a guessed one) and
    asks for a session: the device renders none of it and sends it no state."""
    ports, stats = [], {}
    sim = threading.Thread(target=lambda: stats.update(D.simulate(0, 1.5, ready=ports.append, out=open(os.devnull, "w", encoding="utf-8"))),
                           daemon=True)
    sim.start()
    while not ports:
        time.sleep(0.01)
    unit = _bridge(ports[0])
    attacker.setblocking(False)
    for k in range(300):
        unit.do_step(k * 0.001, 0.001)
        attacker.sendto(P.pack(P.SAMPLE, link=D.FORCE_LINK, seq=10**6 + k, tick=k, values=[30.0] * 4),
                        ("127.0.0.1", ports[0]))
        if k % 50 == 0:
            attacker.sendto(P.pack(P.HELLO), ("127.0.0.1", ports[0]))
        time.sleep(0.001)
    unit.close()
    sim.join()
    got = []
    while True:
        try:
            got.append(P.unpack(attacker.recv(P.MAX_DATAGRAM)))
        except BlockingIOError:
            break
    assert stats["max_force_N"] < 30
    assert not [m for m in got if m.type == P.SAMPLE]                 # no state for it
    assert {m.type for m in got} == {P.FAILED} and "busy" in got[0].payload
    assert stats["refused"] == 6 and stats["rejected"] >= 300


def test_a_device_reporting_nan_stops_the_split_run_keeping_its_data(tmp_path):
    """Through the whole chain: the operator side fails naming the device, the robot side stops, data kept."""
    from telecosim.orchestrator.split.run import run_split_to_folder
    good = np.zeros(8)
    with FakeDevice(lambda k, n: good if n < 1500 else np.full(8, math.nan)) as device:   # about 1 s into the run
        meta = run_split_to_folder(_haptic(20.0), tmp_path, ["test"], realtime=True, plots=False,
                                   device={"host": "127.0.0.1", "port": device.port, "timeout": 0.5})
    assert not meta["completed"] and meta["failed_side"] == "operator"
    assert f"the device at 127.0.0.1:{device.port} sent an unusable state (x[0] = nan" in meta["error"]
    assert meta["rows"] > 0 and (tmp_path / "sides" / "operator" / "signals.arrows").stat().st_size > 0
    assert np.all(np.isfinite(device.forces)) and np.array_equal(device.forces[-1], np.zeros(4))


STUB_DHD = r"""/* A stand-in for the Force Dimension SDK's dhdc.h: a device held still that prints the largest
   force (or torque) it was asked to render. */
#include <math.h>
#include <stdio.h>
#define DHD_ON 1
static double stub_max = 0.0;
static int dhdOpen(void) { return 0; }
static int dhdEnableForce(int on) { (void)on; return 0; }
static int dhdGetPosition(double *x, double *y, double *z) { *x = 0.01; *y = 0.002; *z = -0.003; return 0; }
static int dhdGetLinearVelocity(double *x, double *y, double *z) { *x = *y = *z = 0.0; return 0; }
static int dhdGetOrientationRad(double *a, double *b, double *g) { *a = *b = 0.0; *g = 0.05; return 0; }
static int dhdGetAngularVelocityRad(double *a, double *b, double *g) { *a = *b = *g = 0.0; return 0; }
static int dhdSetForceAndTorque(double fx, double fy, double fz, double ta, double tb, double tg) {
    double m = fmax(fmax(fabs(fx), fabs(fy)), fmax(fmax(fabs(fz), fabs(ta)), fmax(fabs(tb), fabs(tg))));
    if (m > stub_max) { stub_max = m; printf("RENDERED %.17g\n", m); fflush(stdout); }
    return 0;
}
"""


def test_the_c_reference_device_serves_only_its_bridge(tmp_path, attacker):
    """docs/split.md's C code, compiled against a stand-in dhdc.h: the bridge's handshake, its states
    (x = 1 cm, roll 0.05 rad), a second process's 30 N and HELLOs refused, the session ended by the
    bridge's FINISHED so that the next bridge gets the device."""
    import re
    import subprocess
    doc = (ROOT / "docs" / "split.md").read_text(encoding="utf-8")
    (tmp_path / "tcs_device.c").write_text(re.search(r"```c\n(/\* tcs_device\.c.*?)```", doc, re.S).group(1), encoding="utf-8")
    (tmp_path / "dhdc.h").write_text(STUB_DHD, encoding="utf-8")
    subprocess.run(["cc", "-O2", "-Wall", "-Wextra", "-Werror", "tcs_device.c", "-o", "tcs_device", "-lm"],
                   cwd=tmp_path, check=True)
    proc = subprocess.Popen([str(tmp_path / "tcs_device"), "0"], stdout=subprocess.PIPE, text=True, encoding="utf-8")
    try:
        port = int(proc.stdout.readline().split()[2])
        unit = _bridge(port)
        attacker.setblocking(False)
        for k in range(300):
            unit.do_step(k * 0.001, 0.001)
            attacker.sendto(P.pack(P.SAMPLE, link=D.FORCE_LINK, seq=10**6 + k, tick=k, values=[30.0] * 4),
                            ("127.0.0.1", port))
            if k % 50 == 0:
                attacker.sendto(P.pack(P.HELLO), ("127.0.0.1", port))
            time.sleep(0.001)
        x_M = unit._get("x_M").tolist()
        unit.close()
        second = _bridge(port)
        _steps(second, 20)
        second.close()
    finally:
        proc.kill()
        proc.wait()
    assert x_M == [0.01, 0.05, 0.002, -0.003]
    rendered = [float(line.split()[1]) for line in proc.stdout.read().splitlines() if line.startswith("RENDERED")]
    assert max(rendered) == pytest.approx(2.5)           # K_M (x - ybar) on the roll: the bridge's, not 30 N
    got = []
    while True:
        try:
            got.append(P.unpack(attacker.recv(P.MAX_DATAGRAM)))
        except BlockingIOError:
            break
    assert len(got) == 6 and all(m.type == P.FAILED and m.payload.startswith("busy") for m in got)


def test_a_slow_device_is_a_warning_of_the_split_run(tmp_path):
    from telecosim.orchestrator.split.run import run_split_to_folder
    said = []
    with FakeDevice(lambda k, n: np.zeros(8), period=0.05) as device:      # 20 Hz
        meta = run_split_to_folder(_haptic(1.0), tmp_path, ["test"], realtime=True, plots=False, warn=said.append,
                                   device={"host": "127.0.0.1", "port": device.port, "timeout": 0.5})
    assert meta["completed"], meta["error"]
    assert meta["split"]["sides"]["operator"]["device"]["state_rate_hz"] < 40
    slow = [w for w in meta["warnings"] if f"the device at 127.0.0.1:{device.port} sent its state at" in w]
    assert len(slow) == 1 and "far below the haptic rate of 1000 Hz" in slow[0] and said == meta["warnings"]


@pytest.mark.parametrize("limit", [0.0, -5.0, math.nan, math.inf, [1.0, 2.0], "ten", True])
def test_a_bad_force_limit_is_refused_before_anything_starts(tmp_path, limit):
    from telecosim.errors import BadInput
    with pytest.raises(BadInput, match=r"device force_limit: expected a finite number of N > 0 \(or 4 of them\)"):
        R.run_split(_haptic(1.0), tmp_path / "run", realtime=True,
                    device={"host": "127.0.0.1", "port": 9, "force_limit": limit})
    assert not (tmp_path / "run").exists()
    assert D.force_limits([1.0, 2.0, 3.0, 4.0]).tolist() == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize("front", ["telecosim run --split", "python -m telecosim.orchestrator.split run"])
def test_the_device_force_limit_option_reaches_the_bridge(tmp_path, front, monkeypatch):
    """--device-force-limit N,N,N,N on both front ends: the bridge clamps to it (x_M = 0.5 m from ybar asks
    for 25 N on axis 0; declared 1.5 N there)."""
    import json

    from telecosim.orchestrator.front.cli import main as telecosim
    from telecosim.orchestrator.split.__main__ import main as split_main
    scenario = tmp_path / "haptic.yaml"
    scenario.write_text(f"extends: {SCENARIOS / 'haptic_loop.yaml'}\nduration: 0.5\nplots: []\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    with FakeDevice(lambda k, n: np.array([0.5, 0, 0, 0, 0, 0, 0, 0.0])) as device:
        options = ["--realtime", "--no-plots", "--out", "run", "--device", f"127.0.0.1:{device.port}",
                   "--device-force-limit", "1.5,3,3,0.25"]
        if front.startswith("telecosim"):
            code = telecosim(["run", str(scenario), "--split", "--quiet", *options])
        else:
            code = split_main(["run", str(scenario), *options])
    assert code == 0
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text(encoding="utf-8"))
    bridge = meta["split"]["sides"]["operator"]["device"]
    assert bridge["force_limit_N"] == [1.5, 3.0, 3.0, 0.25] and bridge["clamped"] > 0
    forces = np.abs(np.array(device.forces))
    assert forces[:, 0].max() == 1.5 and np.all(forces <= [1.5, 3.0, 3.0, 0.25])
