"""The network half of a side: its peer over UDP (what it sends, what it waits for, what the real
network did), and the crossing links it receives. orchestrator/split/side.py steps the units."""

from __future__ import annotations

import time

import numpy as np

from telecosim.orchestrator.core.network import Link
from telecosim.orchestrator.split import protocol as P
from telecosim.orchestrator.split.plan import SplitPlan

HEARTBEAT_S = 0.1           # a side sends something at least this often
FLOW_WINDOW = 200           # ticks a side may run ahead of its peer when nothing else bounds it
REALTIME_SLACK_S = 0.5      # real time: how far a peer's clock may seem ahead of this side's (start-up, pacing)


def window(plan: SplitPlan, side: str) -> int:
    """W of ``side``: before stepping tick n it waits for its peer to complete n - W (exact mode)."""
    into = plan.lookahead_into(side)
    return min(into, FLOW_WINDOW) if into is not None else FLOW_WINDOW


class PeerFailure(RuntimeError):
    """The peer side failed, stalled, vanished, or broke the protocol; ``blame`` names the side at fault."""

    def __init__(self, message: str, blame: str):
        super().__init__(message)
        self.blame = blame


class SplitLink(Link):
    """A Link that remembers the delay it drew last (for the real-time 'late' count); draws are unchanged."""

    last_delay = 0

    def _delay_ticks(self) -> int:
        self.last_delay = super()._delay_ticks()
        return self.last_delay


class Outgoing:
    """The sender's end of a crossing link: every sample becomes one SAMPLE datagram."""

    def __init__(self, link_plan, transport):
        self.plan = link_plan
        self.id = link_plan.id
        self.transport = transport
        self.count = 0

    def send(self, tick: int, value) -> None:
        self.transport.send(P.SAMPLE, link=self.id, seq=self.count, tick=tick, values=value)
        self.count += 1


class LinkNetStats:
    """What the real network did to one incoming link (on top of the scenario's channel)."""

    def __init__(self):
        self.received = 0
        self.lost = 0          # seq numbers never seen (gaps), so far
        self.reordered = 0     # arrived after a later seq (exact mode: buffered and fed in order; real time: dropped)
        self.duplicates = 0
        self.late = 0          # real time: fed after the tick the scenario's delay scheduled it for
        self.late_ticks_max = 0
        self.latency = []      # transport latency, s (sender's wall clock to receiver's)

    def as_dict(self, base_step: float) -> dict:
        lat = np.array(self.latency) * 1e3
        return {"received": self.received, "lost": self.lost, "reordered": self.reordered,
                "duplicates": self.duplicates, "late": self.late,
                "late_max_ms": self.late_ticks_max * base_step * 1e3,
                "latency_ms": ({"mean": float(lat.mean()), "p99": float(np.percentile(lat, 99)),
                                "max": float(lat.max())} if len(lat) else None)}


class Peer:
    """The other side as this side sees it: its progress, its samples, its state.

    What it says is checked against what it can have done (``_check_sample``, ``_check_progress``): no sample or progress beyond the
    ticks it can have reached (exact mode: this side's progress plus the peer's window; real time: the
    wall clock since this side said READY), no more samples on a link than its sender's rate allows by
    that tick, no sample of another width than its link's. Anything else is a protocol error of the peer."""

    def __init__(self, name, transport, plan: SplitPlan, side: str, realtime: bool, timeout: float):
        self.name = name
        self.transport = transport
        self.realtime = realtime
        self.timeout = timeout
        self.base_step = plan.scenario.base_step
        self.incoming = plan.incoming(side)          # id order = the peer's outgoing order
        self.plans = {lk.id: lk for lk in self.incoming}
        self.last_tick = plan.scenario.duration_ticks - 1
        self.peer_window = window(plan, plan.peer(side))
        self.slack_ticks = int(REALTIME_SLACK_S / self.base_step)
        self.own_done = -1                           # this side's last completed tick
        self.started = None                          # time.monotonic() when this side first said READY
        self.links: dict[int, SplitLink] = {}        # id -> Link, filled by the SideSimulation
        self.next_seq = {lk.id: 0 for lk in self.incoming}
        self.buffer = {lk.id: {} for lk in self.incoming}
        self.net = {lk.id: LinkNetStats() for lk in self.incoming}
        self.done = -1
        self.pending = []                            # PROGRESS not yet covered by the samples fed
        self.finished = False
        self.ready = False
        self.init_values: dict[int, np.ndarray] = {}
        self.last_heard = time.monotonic()
        self.now = 0                                 # this side's tick about to be stepped (late count)
        self.messages = 0

    # -------------------------------------------------------------- receiving

    def poll(self) -> None:
        """Take every message that has arrived."""
        while True:
            msg = self.transport.receive(0.0)
            if msg is None:
                break
            self._handle(msg)
        if self.transport.peer_gone and not self.finished:
            raise PeerFailure(f"the {self.name} side is gone: its port refuses datagrams (the process ended)",
                              self.name)

    def _handle(self, msg) -> None:
        self.last_heard = time.monotonic()
        self.messages += 1
        kind = msg.type
        if kind == P.SAMPLE:
            self._check_sample(msg)
            self._sample(msg)
        elif kind in (P.PROGRESS, P.FINISHED):
            counts = msg.payload
            if len(counts) != len(self.incoming):
                raise PeerFailure(f"the {self.name} side reports {len(counts)} links, this side expects "
                                  f"{len(self.incoming)}: the two sides disagree on the split", self.name)
            self._check_progress(msg.tick, counts)
            self.pending.append((msg.tick, counts))
            self._covered()
            if kind == P.FINISHED:
                self.finished = True
                self.final_counts = counts
        elif kind == P.INIT:
            self._check_width(msg, "an initial value")
            self.init_values[msg.link] = msg.payload
        elif kind == P.READY:
            self.ready = True
        elif kind == P.FAILED:
            raise PeerFailure(f"the {self.name} side failed: {msg.payload}", self.name)

    # -------------------------------------------------------------- what the peer can have sent

    def reachable(self) -> int:
        """The last tick the peer can have completed by now."""
        if self.started is None:                     # it starts once it has this side's READY
            return -1
        if self.realtime:
            ticks = int((time.monotonic() - self.started) / self.base_step) + self.slack_ticks
        else:
            ticks = self.own_done + self.peer_window
        return min(ticks, self.last_tick)

    def _broken(self, what: str) -> PeerFailure:
        return PeerFailure(f"the {self.name} side broke the protocol: {what}", self.name)

    def _check_width(self, msg, what: str) -> None:
        lk = self.plans.get(msg.link)
        if lk is None:
            raise PeerFailure(f"the {self.name} side sent {what} on link {msg.link}, which does not cross into "
                              f"this side: the two sides disagree on the split", self.name)
        if len(msg.payload) != lk.width:
            raise self._broken(f"{what} of {len(msg.payload)} values on link {lk.name}, which carries {lk.width}")

    def _check_sample(self, msg) -> None:
        self._check_width(msg, "a sample")
        lk = self.plans[msg.link]
        reachable = min(self.reachable() + 1, self.last_tick)     # stepping the tick after its last completed
        if not 0 <= msg.tick <= reachable:
            raise self._broken(f"a sample on link {lk.name} sent at tick {msg.tick}, but it can have reached "
                               f"tick {reachable} at most")
        if msg.seq > msg.tick // lk.sender_step + 1:
            raise self._broken(f"sample number {msg.seq} on link {lk.name} at tick {msg.tick}, but its sender "
                               f"(every {lk.sender_step} ticks) can have sent {msg.tick // lk.sender_step + 1}")

    def _check_progress(self, tick: int, counts) -> None:
        reachable = self.reachable()
        if not -1 <= tick <= reachable:
            raise self._broken(f"progress to tick {tick}, but it can have completed tick {reachable} at most")
        for lk, count in zip(self.incoming, counts):
            if count > tick // lk.sender_step + 2:
                raise self._broken(f"{count} samples sent on link {lk.name} by tick {tick}, but its sender "
                                   f"(every {lk.sender_step} ticks) can have sent {tick // lk.sender_step + 1}")

    # -------------------------------------------------------------- samples in order

    def _sample(self, msg) -> None:
        lid = msg.link
        net = self.net[lid]
        net.received += 1
        net.latency.append(msg.received - msg.wall)
        expected = self.next_seq[lid]
        if msg.seq < expected or msg.seq in self.buffer[lid]:
            if self.realtime and msg.seq < expected and net.lost > 0:
                net.reordered += 1       # a gap filled too late: reordered, not lost
                net.lost -= 1
            else:
                net.duplicates += 1
            return
        if self.realtime:
            if msg.seq > expected:
                net.lost += msg.seq - expected
            self._feed(lid, msg)
            self.next_seq[lid] = msg.seq + 1
            return
        if msg.seq > expected:           # exact mode: keep it until the gap before it is filled
            net.reordered += 1
            self.buffer[lid][msg.seq] = msg
            return
        self._feed(lid, msg)
        seq = msg.seq + 1
        buffered = self.buffer[lid]
        while seq in buffered:
            self._feed(lid, buffered.pop(seq))
            seq += 1
        self.next_seq[lid] = seq
        if self.pending:
            self._covered()

    def _feed(self, lid, msg) -> None:
        link = self.links[lid]
        lost_before = link.stats.lost
        link.send(msg.tick, msg.payload)
        if self.realtime and link.stats.lost == lost_before:
            behind = self.now - (msg.tick + link.last_delay)
            if behind > 0:
                net = self.net[lid]
                net.late += 1
                net.late_ticks_max = max(net.late_ticks_max, behind)

    def _covered(self) -> None:
        """Advance ``done`` over the PROGRESS messages whose samples have all been fed."""
        keep = []
        for tick, counts in self.pending:
            if all(self.next_seq[lk.id] >= c for lk, c in zip(self.incoming, counts)):
                self.done = max(self.done, tick)
            elif self.realtime:
                self.done = max(self.done, tick)     # real time: lost samples are not waited for
            else:
                keep.append((tick, counts))
        self.pending = keep

    # -------------------------------------------------------------- waiting

    def wait(self, condition, what: str, heartbeat, timeout: float | None = None) -> None:
        """Until ``condition()``; a peer silent for ``timeout`` s (default: the peer timeout) has stalled."""
        timeout = self.timeout if timeout is None else timeout
        start = time.monotonic()
        last_beat = 0.0
        while True:
            self.poll()
            if condition():
                return
            now = time.monotonic()
            silent = now - max(self.last_heard, start)
            if silent > timeout:
                missing = self._missing()
                raise PeerFailure(f"the {self.name} side stalled: no message for {silent:.1f} s while this side "
                                  f"waited for {what}{missing}", self.name)
            if now - last_beat >= HEARTBEAT_S:
                heartbeat()
                last_beat = now
            msg = self.transport.receive(min(0.05, HEARTBEAT_S))
            if msg is not None:
                self._handle(msg)

    def _missing(self) -> str:
        gaps = [f"{lk.name} seq {self.next_seq[lk.id]}" for lk in self.incoming if self.buffer[lk.id]]
        return f" (samples missing on the transport: {', '.join(gaps)})" if gaps else ""

    def net_stats(self) -> dict:
        return {lk.name: self.net[lk.id].as_dict(self.base_step) for lk in self.incoming}
