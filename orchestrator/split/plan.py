"""Where the cut goes: which unit runs on which side, which links cross, and whether they may.

A split run has exactly two sides. Each is declared in the scenario (``sides:``) or given by the
caller, or inferred: the units joined by direct (zero-delay) connections must run together, so the
connected components of the direct-connection graph are the candidates; the component of the first
listed unit is the ``operator`` side and everything else the ``robot`` side. A scripted input carried
on a channel stands for what the remote side sends (``haptic_loop.yaml``: "the robot side sends cues
at 500 Hz"), so it is played by the side that does not hold its target; every other scripted input
belongs to the side of its target.

A crossing link must delay by at least one base tick: its *lookahead* ``L = ceil((delay - jitter) /
base_step)`` ticks is what lets the receiver step tick n knowing every packet that can arrive by then
was sent at a tick <= n - L. ``L = 0`` (a zero-delay channel, or a direct connection across the cut)
would need the two sides to exchange within one tick: such a cut is refused (``SplitError``).

The links, their ids and lookaheads are the master's (``ExchangePlan.links``, orchestrator/core/exchange.py):
numbered in the order a single-process ``Simulation`` creates them (connections with a channel in listed
order, then scripted inputs with a channel), the id on the wire and the column order of the merged recording.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from telecosim.errors import BadInput
from telecosim.orchestrator.core.exchange import ExchangePlan, lookahead_ticks  # noqa: F401 (the package exports it)
from telecosim.orchestrator.core.yamlsource import Mapping

DEFAULT_SIDES = ("operator", "robot")


class SplitError(BadInput):
    """A scenario cannot be split as asked: the message says which unit, link or channel and why."""


@dataclass
class LinkPlan:
    id: int                       # position in the single-process Simulation.links order
    name: str                     # "<channel>.<target label>", as in the single process
    channel: str
    sender: str                   # side that produces the samples
    receiver: str                 # side that holds the Link (delay, loss, RNG) and the consumer
    kind: str                     # "connection" | "input"
    index: int                    # into scenario.connections or scenario.inputs
    width: int                    # values per sample
    lookahead: int                # ticks: no packet arrives earlier than send tick + lookahead
    sender_step: int              # ticks between the sender's samples
    producer: str | None          # the producing unit (None: a scripted input)

    @property
    def crossing(self) -> bool:
        return self.sender != self.receiver


@dataclass
class SplitPlan:
    scenario: object
    sides: dict                   # side name -> [unit names, in listed order]
    side_of: dict                 # unit name -> side name
    input_side: list              # per scenario.inputs entry: the side that samples it
    links: list                   # every link, single-process order (LinkPlan)
    declared: bool = False        # sides given (scenario or caller), else inferred
    notes: list = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return list(self.sides)

    def peer(self, side: str) -> str:
        a, b = self.names
        return b if side == a else a

    def crossing(self) -> list:
        return [lk for lk in self.links if lk.crossing]

    def incoming(self, side: str) -> list:
        return [lk for lk in self.links if lk.crossing and lk.receiver == side]

    def outgoing(self, side: str) -> list:
        return [lk for lk in self.links if lk.crossing and lk.sender == side]

    def lookahead_into(self, side: str) -> int | None:
        """The smallest lookahead of the links into ``side`` (None: nothing crosses into it)."""
        values = [lk.lookahead for lk in self.incoming(side)]
        return min(values) if values else None

    def describe(self) -> list[str]:
        """Lines for ``validate``: the sides and the crossing links with their lookahead."""
        how = "declared" if self.declared else "inferred from the channels"
        lines = [f"split ({how}):"]
        for side, units in self.sides.items():
            played = [self.scenario.inputs[i].target.label for i, s in enumerate(self.input_side)
                      if s == side and self.scenario.inputs[i].channel is not None
                      and self.side_of[self.scenario.inputs[i].target.unit] != side]
            extra = f" (plays the scripted {', '.join(played)})" if played else ""
            lines.append(f"  {side:<9} {', '.join(units) or '(no units)'}{extra}")
        for lk in self.crossing():
            lines.append(f"  link {lk.name}: {lk.sender} -> {lk.receiver}, lookahead {lk.lookahead} ticks "
                         f"({lk.lookahead * self.scenario.base_step * 1e3:.4g} ms), sender every {lk.sender_step} ticks")
        return lines + [f"  note: {n}" for n in self.notes]


def _declared_sides(scenario, sides):
    raw = sides
    where = "sides"
    if raw is None:
        raw = scenario.raw.get("sides") if isinstance(scenario.raw, dict) else None
        if raw is None:
            return None
        where = f"{scenario.path}:{scenario.raw.line_of('sides') if isinstance(scenario.raw, Mapping) else 0}: sides"
    if not isinstance(raw, dict) or len(raw) != 2:
        raise SplitError(f"{where}: expected a mapping of exactly two sides to their unit lists, got {raw!r}")
    out, seen = {}, {}
    for side, units in raw.items():
        if not isinstance(side, str) or not side.isidentifier():
            raise SplitError(f"{where}: a side name must be an identifier, got {side!r}")
        if units is None:
            units = []
        if not isinstance(units, list) or not all(isinstance(u, str) for u in units):
            raise SplitError(f"{where}.{side}: expected a list of unit names, got {units!r}")
        for u in units:
            if u not in scenario.units:
                raise SplitError(f"{where}.{side}: '{u}' is not a unit of the scenario ({', '.join(scenario.units)})")
            if u in seen:
                raise SplitError(f"{where}.{side}: unit '{u}' is already on side '{seen[u]}'")
            seen[u] = side
        out[side] = units
    missing = [u for u in scenario.units if u not in seen]
    if missing:
        raise SplitError(f"{where}: units on no side: {', '.join(missing)} (every unit runs on exactly one side)")
    return {side: [u for u in scenario.units if seen[u] == side] for side in out}


def _inferred_sides(scenario):
    parent = {u: u for u in scenario.units}

    def find(u):
        while parent[u] != u:
            parent[u] = parent[parent[u]]
            u = parent[u]
        return u
    for c in scenario.connections:
        if c.channel is None:
            parent[find(c.source.unit)] = find(c.target.unit)
    first = find(next(iter(scenario.units)))
    operator = [u for u in scenario.units if find(u) == first]
    robot = [u for u in scenario.units if find(u) != first]
    return {DEFAULT_SIDES[0]: operator, DEFAULT_SIDES[1]: robot}


def plan_split(scenario, sides: dict | None = None, realtime: bool = False) -> SplitPlan:
    """The split of a resolved scenario; ``SplitError`` if the cut would need a zero-delay exchange.

    ``realtime``: no side waits for the other, so a crossing link of lookahead 0 is allowed (its delay is
    then whatever the real network takes; noted, not refused); a direct connection across is still refused."""
    declared = _declared_sides(scenario, sides)
    side_map = declared or _inferred_sides(scenario)
    side_of = {u: s for s, units in side_map.items() for u in units}
    names = list(side_map)
    other = {names[0]: names[1], names[1]: names[0]}
    base = scenario.base_step
    problems = []
    for c in scenario.connections:
        src, dst = side_of[c.source.unit], side_of[c.target.unit]
        if c.channel is None and src != dst:
            problems.append(f"connection {c.source.label} -> {c.target.label} (line {c.line}) joins side "
                            f"'{src}' to side '{dst}' without a channel: a zero-delay exchange cannot cross "
                            f"the cut (put it on a channel with a delay, or both units on one side)")
    input_side = [other[side_of[inp.target.unit]] if inp.channel is not None else side_of[inp.target.unit]
                  for inp in scenario.inputs]
    links = []
    for spec in ExchangePlan(scenario).links:            # the master's links, ids and lookaheads
        if spec.kind == "connection":
            c = scenario.connections[spec.index]
            sender, receiver = side_of[c.source.unit], side_of[c.target.unit]
        else:
            sender, receiver = input_side[spec.index], side_of[scenario.inputs[spec.index].target.unit]
        links.append(LinkPlan(spec.id, spec.name, spec.channel, sender, receiver, spec.kind, spec.index, spec.width,
                              spec.lookahead, spec.sender_ticks, spec.producer))
    plan = SplitPlan(scenario, side_map, side_of, input_side, links, declared is not None)
    for lk in plan.crossing():
        ch = scenario.channels[lk.channel]
        if lk.lookahead < 1 and realtime:
            plan.notes.append(f"link {lk.name} on channel '{lk.channel}' has no lookahead (delay - jitter < one "
                              f"base tick): allowed in real time only, where its delay is the real network's")
        elif lk.lookahead < 1:
            problems.append(f"link {lk.name} crosses from side '{lk.sender}' to side '{lk.receiver}' on channel "
                            f"'{lk.channel}' with delay {ch.delay} s - jitter {ch.jitter} s, less than one base tick "
                            f"({base:.6g} s): the sides would have to exchange within a tick (zero-delay exchange). "
                            f"Give the channel a delay of at least {base:.6g} s + its jitter, or keep both ends on one side")
        elif lk.lookahead < lk.sender_step:
            plan.notes.append(f"link {lk.name}: lookahead {lk.lookahead} ticks is shorter than its sender's period "
                              f"({lk.sender_step} ticks): still exact, but the sides synchronize more often")
    if problems:
        raise SplitError("cannot split the scenario:\n  " + "\n  ".join(problems))
    if not plan.crossing():
        raise SplitError(f"cannot split the scenario: no link crosses between the sides "
                         f"({'; '.join(f'{s}: {u}' for s, u in side_map.items())}), nothing to run apart")
    return plan
