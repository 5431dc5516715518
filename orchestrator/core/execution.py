"""The co-simulation master: integer ticks, per-unit rates, Gauss–Seidel order.

Time is an integer count of base ticks (t = n * base_step), so an hour at
1 kHz has no float drift. At tick n, each unit whose period divides n is, in
the order the scenario lists the units:
  1. fed: its inputs are set from the values currently held by its sources
     (outputs of other units, network receivers, scripted signals);
  2. stepped from t_n to t_n + h;
  3. read: its outputs (values at t_n + h) are stored and sent on its links.
A unit listed after its source therefore sees the value the source produced in
the same tick (no added latency); a unit listed before its source sees the
value of the source's previous step (a latency of one source period). Inputs are held between a
unit's steps (sample and hold). docs/orchestrator.md states this in full.

A unit whose FMI 3.0 Clocks the scenario uses runs in Event Mode (``Clocking``): its steps end at
every tick of its periodic input Clocks (a step is split there), where it is given an event.

With ``exchange: jacobi`` in the scenario, every unit due at tick n is fed first from
the values held before the tick, then all are stepped and read (the parallel order of
libcosim and other masters): no unit sees another's output of the same tick.

What steps when, every link's delay in ticks, the order and what is recorded is the
``ExchangePlan`` (orchestrator/core/exchange.py), computed once from the scenario: this loop,
the C loop (orchestrator/core/native_loop) and each side of a split run (orchestrator/split/side.py,
a Simulation through the hooks below) execute it.

Whatever watches a run (the recorders, the progress bar, the real-time pacer) is an
``Observer`` (orchestrator/core/observers.py): the master hands each one a read-only
``SimulationView`` after initialization, after every ``observer.every`` ticks and at the end.
"""
from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from telecosim.errors import UnitFailure
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core import native_loop as native_loops
from telecosim.orchestrator.fmi import types as fmi_types
from telecosim.orchestrator.fmi.fmu_cache import UnitFolders
from telecosim.orchestrator.fmi.fmu_loader import LoadedUnit, load_unit
from telecosim.orchestrator.core.exchange import ClockSchedule, ExchangePlan, exact, is_due
from telecosim.orchestrator.core.network import Link
from telecosim.orchestrator.core.recorder import SignalSampler
from telecosim.orchestrator.core.scenario import Port, Scenario


class SimulationStopped(Exception):
    """A unit asked to end the simulation (FMI 3.0 terminateSimulation, FMI 2.0 fmi2Discard + fmi2Terminated)
    in tick ``tick``: the run ends normally once that tick is complete."""

    def __init__(self, tick: int, unit: str, time: float, reason: str):
        super().__init__(f"{unit} {reason} at t = {time}")
        self.tick, self.unit, self.time, self.reason = tick, unit, time, reason


@dataclass
class Feed:
    """One connected input port of a unit and where its value comes from."""

    port: Port
    source: callable              # () -> array of values
    producer: str | None = None   # unit whose outputs feed it (None: scripted)
    origin: tuple = ()            # what source() reads, for the native loop: ("output", (UnitRuntime, positions)),
                                  # ("link", Link), ("count", Link), ("scripted", index), ("text", None)


@dataclass
class InputGroup:
    """Every connected input of one type of a unit, set with one FMI call per step."""

    block: object                                # Block over all of them
    copies: list = field(default_factory=list)   # (slice of block.view, source)
    feeds: list = field(default_factory=list)    # the Feed of each copy


@dataclass
class Clocking:
    """A unit's FMI 3.0 periodic input Clocks as the master activates them (docs/orchestrator.md, Clocks)."""

    clocks: list                                   # the Clock variables that tick, in the schedule's order
    raised: list = field(default_factory=list)     # the positions of its output Clocks (the FMU raises them)
    schedule: ClockSchedule | None = None          # made in Initialization Mode, once the intervals are known
    outputs: list = field(default_factory=list)    # per clock: (Block, positions in outputs) of what it clocks
    inputs: list = field(default_factory=list)     # (clock positions, InputGroup): set when one of them ticks


#: fmi3UpdateDiscreteStates calls an event may take before the unit is deemed stuck
MAX_EVENT_ITERATIONS = 1000


@dataclass
class UnitRuntime:
    config: object
    loaded: LoadedUnit
    feeds: list = field(default_factory=list)
    inputs: list = field(default_factory=list)       # InputGroup per type
    out_blocks: list = field(default_factory=list)   # (Block, slice into outputs) for non-Real outputs
    outputs: np.ndarray | None = None                # current output values, float64; Reals first
    out_names: list = field(default_factory=list)
    out_index: dict = field(default_factory=dict)    # output name -> position in outputs
    real_block: object | None = None                 # Block reading the Real outputs into outputs
    texts: list = field(default_factory=list)        # current String and Binary output values (str, bytes)
    text_index: dict = field(default_factory=dict)   # String or Binary output name -> position in texts
    text_block: object | None = None                 # StringBlock reading the Strings into texts
    text_blocks: list = field(default_factory=list)  # (block, slice into texts): the Strings', the Binaries'
    exact: dict = field(default_factory=dict)        # 64-bit integer output name -> (its block's view, position)
    sends: list = field(default_factory=list)        # (Link, positions)
    step_size: float = 0.0
    clocking: Clocking | None = None                 # its used Clocks (None: no Event Mode)


class ScriptedSamples:
    """The samples of one scripted signal, evaluated ``BLOCK`` at a time ahead of their ticks.

    Sample k is taken at tick k * rate_ticks, t = that tick * base_step (as the loop computes
    it); ``Signal.values`` gives, row by row, what one ``value`` call per sample gives, and a
    signal's state (its noise generator) is its own, so evaluating ahead changes no value. One
    signal evaluation per sample cost 13-35 µs; a block costs about 0.6 µs a sample.
    """

    BLOCK = 512

    def __init__(self, signal, rate_ticks: int, base_step: float):
        self.signal, self.rate_ticks, self.base_step = signal, rate_ticks, base_step
        self._start = 0                        # the sample in self._values[0]
        self._values = np.zeros((0, signal.size))

    def take(self, first: int, count: int) -> np.ndarray:
        """Rows for the samples first .. first + count - 1 (samples are taken in order)."""
        end = first + count
        stop = self._start + len(self._values)
        if end > stop:
            more = np.arange(stop, max(end, stop + self.BLOCK))
            fresh = self.signal.values((more * self.rate_ticks) * self.base_step, more)
            self._values = np.concatenate([self._values[first - self._start:], fresh])
            self._start = first
        return self._values[first - self._start:end - self._start]


class Simulation:
    """Builds the runtime from a resolved scenario and steps it tick by tick, as its ExchangePlan says.

    A split side is this class over its own units (orchestrator/split/side.py): it overrides the hooks
    (``_here``, ``_plays``, ``_open``, ``_sender``, ``_received``, ``_before_initializing``, ``_hold_initial``,
    ``link_class``), which one process never needs, and nothing of the load, the wiring or the stepping."""

    link_class = Link

    def __init__(self, scenario: Scenario, log=None, plan: ExchangePlan | None = None):
        self.scenario = scenario
        self.plan = plan or ExchangePlan(scenario)
        self.log = log or _ignore
        self.units: dict[str, UnitRuntime] = {}
        self.links: dict[str, Link] = {}
        self.tick = 0
        self._folders = UnitFolders()                 # the units' extracted FMUs (fmu_cache)
        self._scripted = []
        self._stop: SimulationStopped | None = None    # a unit's request to end the run, raised after its tick

    # ------------------------------------------------------------ set-up

    def load(self):
        """Instantiate every unit and put it in initialization mode with its values, wire them, then
        initialize them in listed order.

        Each unit is, in listed order, extracted, instantiated and given its parameters and start values in
        initialization mode (``begin``); only then are they initialized, in listed order (``finish``): a
        unit that starts work when it learns its parameters (the Vision unit's worker process) does it
        while the units after it load. Initialization propagates values: each unit's connected inputs
        are set, in initialization mode, from the outputs of units initialized before it (and from
        scripted signals at t = 0); inputs whose source comes later keep their start values. A network
        receiver starts out holding its producer's value at t = 0.
        """
        try:
            for name, cfg in self.scenario.units.items():
                self._begin_unit(name, cfg)
            self._wire()
            self._runtimes = list(self.units.values())          # the plan's positions
            periods = self.plan.periods()
            self._periods = None if periods is None else [[self._runtimes[i] for i in due] for due in periods]
            ready = set()
            for name, rt in self.units.items():
                self._before_initializing(name, ready)
                self._finish_unit(name, rt, ready)
                ready.add(name)
        except BaseException:
            with interrupts.shielded():
                self._free_units_not_initialized()
            raise

    def _free_units_not_initialized(self):
        """A failed or interrupted load: free the units still in initialization mode now (without fmi2Terminate,
        which FMI 2.0 does not allow there), and collect their Python instances, which pythonfmu leaves in
        reference cycles: what they started (the Vision unit's worker process) ends before the FMUs' folders go."""
        freed = False
        for rt in self.units.values():
            if rt.loaded.instantiated and not rt.loaded.initialized:
                rt.loaded.close()
                freed = True
        if freed:
            gc.collect()

    def _begin_unit(self, name, cfg):
        """Extract, instantiate, enter initialization mode and set the unit's parameters and start values."""
        sc = self.scenario
        loaded = self._open(name, cfg)
        rt = self.units[name] = UnitRuntime(cfg, loaded, step_size=cfg.step_ticks * sc.base_step)
        if getattr(cfg, "uses_clocks", False):
            clocks = [v for v in loaded.md.modelVariables if v.type == "Clock" and fmi_types.clock_refusal(v, True) is None]
            rt.clocking = Clocking(clocks, [i for i, c in enumerate(clocks) if c.causality == "output"])
            loaded.event_mode = True
        try:
            loaded.instantiate()
        except Exception as e:  # noqa: BLE001 — fmpy raises plain Exception here
            raise UnitFailure(name, 0.0, f"instantiate: {e}; {self._last_message(name)}") from None
        self._prepare_outputs(rt)
        try:
            loaded.begin_initialization(0.0, sc.duration, cfg.values)
            if rt.clocking is not None:
                rt.clocking.schedule = self._clock_schedule(rt)
        except Exception as e:  # noqa: BLE001
            raise UnitFailure(name, 0.0, f"initialization: {e}; {self._last_message(name)}") from None

    def _clock_schedule(self, rt) -> ClockSchedule:
        """The ticks of the unit's clocks, in Initialization Mode: a fixed Clock's interval set from the scenario
        (fmi3SetIntervalDecimal) or read from the FMU (fmi3GetIntervalDecimal), a constant one's declared."""
        clocks, loaded, given = rt.clocking.clocks, rt.loaded, rt.config.clock_intervals
        fixed = [c for c in clocks if c.intervalVariability == "fixed"]
        setting = [c for c in fixed if c.name in given]
        if setting:
            loaded.set_intervals([c.valueReference for c in setting], [given[c.name] for c in setting])
        asking = [c for c in fixed if c.name not in given]
        read = dict(zip((c.name for c in asking), loaded.get_intervals([c.valueReference for c in asking])
                        if asking else []))
        intervals = []
        for c in clocks:
            if c.name in given:
                intervals.append(exact(given[c.name]))
                continue
            interval, qualifier = read.get(c.name, (c.intervalDecimal, 1))
            if qualifier == 0 or not math.isfinite(interval) or interval <= 0:
                raise ValueError(f"clock {c.name}: the FMU gives no positive interval (fmi3GetIntervalDecimal: "
                                 f"{interval}, qualifier {qualifier}); set one under units.{rt.config.name}.clocks")
            intervals.append(exact(interval))
        base = getattr(self.scenario, "_base_fraction", None) or exact(self.scenario.base_step)
        return ClockSchedule(intervals, [exact(c.shiftDecimal or 0.0) for c in clocks], base)

    def _finish_unit(self, name, rt, ready):
        """Set the inputs fed by units initialized before, exit initialization mode, read the outputs."""
        try:
            for feed in rt.feeds:
                if feed.producer is None or feed.producer in ready:   # port by port
                    self._block_for(name, feed.port).set(feed.source())
            clocking = rt.clocking
            if clocking is not None:         # the clocked outputs before the first tick, then the event at t = 0
                self._read_clocked(rt, range(len(clocking.clocks)))
            rt.loaded.end_initialization()
            if clocking is not None:
                self._event(rt, 0.0, [c for _, due in clocking.schedule.take(Fraction(0)) for c in due], False)
        except Exception as e:  # noqa: BLE001
            raise UnitFailure(name, 0.0, f"initialization: {e}; {self._last_message(name)}") from None
        self._read_outputs(rt, 0.0)
        for link, positions in rt.sends:
            self._hold_initial(link, rt.outputs[positions])

    # ------------------------------------------------------------ the hooks of a split side

    def _open(self, name, cfg):
        """The unit's FMU, extracted and loaded (FMI 2.0 or 3.0); a split side may put a device in its place."""
        extract_dir = self._folders.folder(cfg.fmu_path, getattr(cfg.interface, "digest", None), name)
        return load_unit(name, cfg.interface, extract_dir, self.log)

    def _here(self, unit: str) -> bool:
        """Whether this process steps the unit (a split side steps its own)."""
        return True

    def _plays(self, index: int) -> bool:
        """Whether this process samples scripted input ``index`` (on a split side: the side the plan gives it)."""
        return True

    def _sender(self, spec):
        """Where the samples of a link whose consumer is elsewhere go (a split side: over the peer)."""
        raise AssertionError(f"{spec.name}: every unit runs in this process")

    def _received(self, spec, link) -> None:
        """A link here whose producer is elsewhere (a split side: the peer feeds its samples)."""
        raise AssertionError(f"{spec.name}: every unit runs in this process")

    def _before_initializing(self, name: str, ready: set) -> None:
        """Before ``name`` leaves initialization mode (a split side waits for remote producers listed before)."""

    def _hold_initial(self, link, values) -> None:
        """A sending link's receiver starts out holding its producer's value at t = 0."""
        link.held = values.copy()

    def _prepare_outputs(self, rt):
        """Order the numeric outputs by get call (Reals first) and read each call's with one call.

        The Real block reads straight into ``rt.outputs``; the others (an Enumeration with its version's
        integer: fmi2GetInteger, fmi3GetInt64) are copied in (as float64) after their read. A 64-bit integer
        output is also kept exact (``rt.exact``: its block's own view) for the connections that carry it.
        String and Binary outputs are not numbers: they are read into ``rt.texts`` (str, bytes). Clocks are
        never read; the outputs they clock are read at their ticks only, into the end of ``rt.outputs``
        (``_prepare_clocked_outputs``), by a unit that uses its clocks (by no other: unused).
        """
        loaded = rt.loaded
        fmi = loaded.fmi
        variables = [v for v in loaded.md.modelVariables if v.causality == "output" and v.type in fmi.functions
                     and not fmi_types.clocks_of(v)]
        by_call = [[v for v in variables if v.type not in fmi_types.HELD_IN_PYTHON and fmi.call(v.type) == call]
                   for call in fmi.numbers]
        held = [[v for v in variables if v.type == type_] for type_ in fmi_types.HELD_IN_PYTHON]
        start = 0
        for members in held:
            if members:
                block = loaded.block(members[0].type, [v.valueReference for v in members], variables=members)
                rt.text_blocks.append((block, slice(start, start + len(members))))
                rt.text_index.update((v.name, start + i) for i, v in enumerate(members))
                start += len(members)
        rt.texts = [""] * start
        rt.text_block = rt.text_blocks[0][0] if rt.text_blocks else None
        ordered = [v for members in by_call for v in members]
        rt.out_names = [v.name for v in ordered]
        rt.out_index = {v.name: i for i, v in enumerate(ordered)}
        clocked = self._clocked_outputs(rt)
        rt.outputs = np.zeros(len(ordered) + len(clocked))
        reals, start = by_call[0], len(by_call[0])
        rt.real_block = loaded.block("Real", [v.valueReference for v in reals], rt.outputs, reals) if reals else None
        for members in by_call[1:]:
            if members:
                block = loaded.block(members[0].type, [v.valueReference for v in members], variables=members)
                rt.out_blocks.append((block, slice(start, start + len(members))))
                rt.exact.update((v.name, (block.view, i)) for i, v in enumerate(members)
                                if v.type in fmi_types.WIDE_INTEGERS)
                start += len(members)
        if clocked:
            self._prepare_clocked_outputs(rt, clocked, len(ordered))

    @staticmethod
    def _clocked_outputs(rt) -> list:
        """The numeric outputs the unit's ticking clocks clock (none without Event Mode)."""
        if rt.clocking is None:
            return []
        fmi, ticking = rt.loaded.fmi, {id(c) for c in rt.clocking.clocks}
        return [v for v in rt.loaded.md.modelVariables if v.causality == "output" and v.type in fmi.functions
                and v.type not in fmi_types.HELD_IN_PYTHON and any(id(c) in ticking for c in fmi_types.clocks_of(v))]

    def _prepare_clocked_outputs(self, rt, clocked: list, start: int) -> None:
        """Per clock, one Block per get call over the outputs it clocks, read at its ticks into their places in
        ``rt.outputs`` (from ``start``), where they are held between ticks."""
        loaded, fmi = rt.loaded, rt.loaded.fmi
        rt.out_names += [v.name for v in clocked]
        rt.out_index.update((v.name, start + i) for i, v in enumerate(clocked))
        for clock in rt.clocking.clocks:
            blocks = []
            for call in fmi.numbers:
                members = [v for v in clocked if fmi.call(v.type) == call and
                           any(c is clock for c in fmi_types.clocks_of(v))]
                if members:
                    block = loaded.block(members[0].type, [v.valueReference for v in members], variables=members)
                    blocks.append((block, np.array([rt.out_index[v.name] for v in members])))
                    rt.exact.update((v.name, (block.view, i)) for i, v in enumerate(members)
                                    if v.type in fmi_types.WIDE_INTEGERS)
            rt.clocking.outputs.append(blocks)

    def _positions(self, rt, port: Port):
        """Where a port's scalars sit in ``rt.outputs`` (``rt.texts`` for Strings): a slice when contiguous."""
        index = rt.text_index if port.scalars[0].type in fmi_types.HELD_IN_PYTHON else rt.out_index
        positions = np.array([index[s.name] for s in port.scalars])
        if np.array_equal(positions, np.arange(positions[0], positions[0] + len(positions))):
            return slice(int(positions[0]), int(positions[0]) + len(positions))
        return positions

    def _block_for(self, unit: str, port: Port):
        return self.units[unit].loaded.block(port.scalars[0].type, port.vrs, variables=port.scalars)

    def _wire(self):
        """Every connection and scripted input with an end here, in listed order (the plan's link order)."""
        sc = self.scenario
        for i, c in enumerate(sc.connections):
            if self._here(c.source.unit) or self._here(c.target.unit):
                self._wire_connection(i, c)
        for i, inp in enumerate(sc.inputs):
            if self._plays(i) or self._here(inp.target.unit):
                self._wire_input(i, inp)
        for rt in self.units.values():
            self._group_inputs(rt)

    def _wire_connection(self, i, c):
        src = self.units.get(c.source.unit)            # None: its producer is on the other side of a split run
        positions = self._positions(src, c.source) if src is not None else None
        if c.source.scalars[0].type in fmi_types.HELD_IN_PYTHON:   # held in Python; never on a channel (pass 2)
            self._feed(c.target, lambda o=src.texts, p=positions: o[p] if isinstance(p, slice)
                       else [o[i] for i in p], c.source.unit, ("text", None))
            return
        if c.channel is None:                          # a split keeps both ends on one side
            source = self._exact_source(src, c.source) or (lambda o=src.outputs, p=positions: o[p])
            self._feed(c.target, _converted(source, c.source, c.target), c.source.unit,
                       ("output", (src, positions)))
            return
        spec = self.plan.connection_link[i]
        if not self._here(c.target.unit):
            src.sends.append((self._sender(spec), positions))
            return
        link = self._link(spec, src.outputs[positions] if src is not None else np.zeros(spec.width))
        if src is not None:
            src.sends.append((link, positions))
        else:
            self._received(spec, link)
        self._feed_link(c.target, link, c.counter, c.source.unit)

    @staticmethod
    def _exact_source(src, port: Port):
        """For 64-bit integer outputs (float64 holds only |n| <= 2**53 exactly): their blocks' own values."""
        if not all(s.name in src.exact for s in port.scalars):
            return None
        picks = [src.exact[s.name] for s in port.scalars]
        return lambda picks=picks: np.array([view[i] for view, i in picks], dtype=picks[0][0].dtype)

    def _wire_input(self, i, inp):
        held = {"value": inp.signal.value(0.0, 0), "samples": 0}
        if inp.channel is None:                        # sampled by the side of its target
            self._feed(inp.target, lambda h=held: h["value"], None, ("scripted", len(self._scripted)))
            self._scripted.append((inp, held, None))
            return
        spec = self.plan.input_link[i]
        if not self._here(inp.target.unit):
            self._scripted.append((inp, held, self._sender(spec)))
            return
        link = self._link(spec, held["value"])
        self._feed_link(inp.target, link, inp.counter)
        if self._plays(i):
            self._scripted.append((inp, held, link))
        else:
            self._received(spec, link)

    def _feed(self, port: Port, source, producer=None, origin=()):
        self.units[port.unit].feeds.append(Feed(port, source, producer, origin))

    def _group_inputs(self, rt):
        """One InputGroup per FMI set call over all of a unit's connected inputs (an Enumeration with its
        version's integer, as _prepare_outputs reads them)."""
        fmi = rt.loaded.fmi
        plain = [feed for feed in rt.feeds if not fmi_types.clocks_of(feed.port.scalars[0])]
        for call in (*fmi.numbers, *fmi_types.HELD_IN_PYTHON):
            group = self._input_group(rt, [feed for feed in plain if fmi.call(feed.port.scalars[0].type) == call])
            if group is not None:
                rt.inputs.append(group)
        if rt.clocking is not None:
            self._group_clocked_inputs(rt)

    @staticmethod
    def _input_group(rt, members: list) -> InputGroup | None:
        if not members:
            return None
        scalars = [s for feed in members for s in feed.port.scalars]
        group = InputGroup(rt.loaded.block(scalars[0].type, [s.valueReference for s in scalars], variables=scalars))
        start = 0
        for feed in members:
            group.copies.append((slice(start, start + len(feed.port.vrs)), feed.source))
            group.feeds.append(feed)
            start += len(feed.port.vrs)
        return group

    def _group_clocked_inputs(self, rt) -> None:
        """The clocked inputs, one InputGroup per set call and set of clocks: filled when the unit is fed (the
        values held over its step, as its other inputs), written at a tick of one of their clocks."""
        fmi, clocks = rt.loaded.fmi, rt.clocking.clocks
        clocked = [feed for feed in rt.feeds if fmi_types.clocks_of(feed.port.scalars[0])]
        keys = [frozenset(i for i, c in enumerate(clocks) for k in fmi_types.clocks_of(feed.port.scalars[0]) if k is c)
                for feed in clocked]
        for key in dict.fromkeys(keys):
            for call in fmi.numbers:
                group = self._input_group(rt, [f for f, k in zip(clocked, keys) if k == key and
                                               fmi.call(f.port.scalars[0].type) == call])
                if group is not None:
                    rt.clocking.inputs.append((key, group))

    def _link(self, spec, initial):
        link = self.link_class(spec.name, self.scenario.channels[spec.channel], self.scenario.base_step,
                               self.scenario.rng(spec.stream), initial)
        self.links[spec.name] = link
        return link

    def _feed_link(self, port, link, counter, producer=None):
        def receive(link=link):
            link.deliver(self.tick)
            return link.held
        self._feed(port, receive, producer, ("link", link))
        if counter is not None:
            self._feed(counter, lambda link=link: (link.count,), producer, ("count", link))

    def due(self, n: int) -> list:
        """The units stepped at tick n, in listed order (the plan's, as runtimes)."""
        if self._periods is not None:
            return self._periods[n % len(self._periods)]
        return [self._runtimes[i] for i in self.plan.due(n)]

    # ------------------------------------------------------------ stepping

    def _last_message(self, unit):
        msgs = self.units[unit].loaded.messages if unit in self.units else []
        return msgs[-1] if msgs else "no message from the unit"

    def _read_outputs(self, rt, t):
        outputs = rt.outputs
        try:
            if rt.real_block is not None:
                rt.real_block.read()          # straight into outputs
            for block, positions in rt.out_blocks:
                outputs[positions] = block.read()
            for block, positions in rt.text_blocks:
                rt.texts[positions] = block.read()
        except Exception as e:  # noqa: BLE001 — FMICallException or ctypes errors
            raise UnitFailure(rt.config.name, t, f"reading outputs: {e}; {self._last_message(rt.config.name)}") from None
        if not math.isfinite(outputs.sum()) and not np.all(np.isfinite(outputs)):   # the sum: one cheap test
            bad = rt.out_names[int(np.flatnonzero(~np.isfinite(outputs))[0])]
            raise UnitFailure(rt.config.name, t, f"output '{bad}' is not finite ({outputs[rt.out_index[bad]]})")

    def scripted_samples(self, k: int) -> "ScriptedSamples":
        """The samples of scripted input k (evaluated a block ahead)."""
        ahead = self.__dict__.setdefault("_ahead", {})
        if k not in ahead:
            inp = self._scripted[k][0]
            ahead[k] = ScriptedSamples(inp.signal, inp.rate_ticks, self.scenario.base_step)
        return ahead[k]

    def _sample_scripted(self, n):
        for k, (inp, held, link) in enumerate(self._scripted):
            if is_due(n, inp.rate_ticks):
                held["value"] = self.scripted_samples(k).take(held["samples"], 1)[0]
                held["samples"] += 1
                if link is not None:
                    link.send(n, held["value"])

    def step_unit(self, rt, n: int) -> None:
        """Feed, step and read one unit at tick n (it must be due)."""
        self._feed_inputs(rt, n)
        self._advance(rt, n)

    def _feed_inputs(self, rt, n: int) -> None:
        try:
            for group in rt.inputs:
                view = group.block.view
                for dest, source in group.copies:
                    view[dest] = source()
                group.block.write()
            if rt.clocking is not None:       # the clocked inputs: held here, set at their clocks' ticks
                for _, group in rt.clocking.inputs:
                    view = group.block.view
                    for dest, source in group.copies:
                        view[dest] = source()
        except Exception as e:  # noqa: BLE001 — FMICallException: error/fatal status
            t = n * self.scenario.base_step
            raise UnitFailure(rt.config.name, t, f"setting inputs: {e}; {self._last_message(rt.config.name)}") \
                from None

    def _advance(self, rt, n: int) -> None:
        """Step one unit from t_n and read its outputs (sending them on its links)."""
        t = n * self.scenario.base_step
        try:
            if rt.clocking is None:
                rt.loaded.do_step(t, rt.step_size)
            else:
                self._step_clocked(rt, n, t)
        except UnitFailure:
            raise
        except Exception as e:  # noqa: BLE001 — FMICallException: error/fatal status
            raise UnitFailure(rt.config.name, t, f"doStep: {e}; {self._last_message(rt.config.name)}") from None
        self._read_outputs(rt, t + rt.step_size)
        for link, positions in rt.sends:
            link.send(n, rt.outputs[positions])
        if rt.loaded.stop_request is not None and self._stop is None:
            self._stop = SimulationStopped(n, rt.config.name, *rt.loaded.stop_request)

    def _step_clocked(self, rt, n: int, t: float) -> None:
        """Step a unit in Event Mode from tick n to its next step: the step ends at each tick of its clocks in
        between (and at its end), where the unit is given the event; an event the FMU asks for
        (eventHandlingNeeded) is given at the end of the step that asked."""
        loaded, schedule = rt.loaded, rt.clocking.schedule
        if loaded.stop_request is not None:    # asked in the event at t = 0: never stepped
            return
        end_n = n + rt.config.step_ticks
        t_end = end_n * self.scenario.base_step
        now = t
        ticks = schedule.take(end_n * schedule.base, n * schedule.base)
        if not ticks or ticks[-1][0] != t_end:
            ticks.append((t_end, None))            # the step's end, no tick there
        for when, due in ticks:
            loaded.do_step(now, when - now)
            now = when
            if loaded.stop_request is not None:
                return
            if due is not None or loaded.event_needed():
                try:
                    self._event(rt, when, due or [])
                except Exception as e:  # noqa: BLE001 — FMICallException: error/fatal status
                    raise UnitFailure(rt.config.name, when, f"event: {e}; {self._last_message(rt.config.name)}") \
                        from None
                if loaded.stop_request is not None:
                    return

    def _event(self, rt, when: float, due: list, enter: bool = True) -> None:
        """An event at ``when`` (in Event Mode already unless ``enter``): the ``due`` input clocks activated, the
        output clocks the FMU raised read (fmi3GetClock), the inputs the ticking clocks clock set, the discrete
        states updated until settled, the outputs they clock read; then Step Mode, or the FMU's request to stop
        (terminateSimulation: the run ends, as after its doStep's)."""
        loaded, clocking = rt.loaded, rt.clocking
        if enter:
            loaded.enter_event_mode()
        if clocking.raised:
            raised = loaded.active_clocks([clocking.clocks[c].valueReference for c in clocking.raised])
            due = [c for c in due if c not in clocking.raised] + [c for c, on in zip(clocking.raised, raised) if on]
        activate = [c for c in due if c not in clocking.raised]
        if activate:
            loaded.set_clocks([clocking.clocks[c].valueReference for c in activate])
        if due:
            ticking = set(due)
            for key, group in clocking.inputs:
                if key & ticking:
                    group.block.write()
        for _ in range(MAX_EVENT_ITERATIONS):
            again, stop = loaded.update_discrete_states()
            if stop or not again:
                break
        else:
            raise RuntimeError(f"fmi3UpdateDiscreteStates still asks for an update after {MAX_EVENT_ITERATIONS} calls")
        self._read_clocked(rt, due)
        if stop:
            loaded.stop_request = (when, "asked to end the simulation (fmi3UpdateDiscreteStates set terminateSimulation)")
        else:
            loaded.enter_step_mode()

    @staticmethod
    def _read_clocked(rt, clocks) -> None:
        """The outputs the clocks clock, into their held places in ``rt.outputs``."""
        for c in clocks:
            for block, positions in rt.clocking.outputs[c]:
                rt.outputs[positions] = block.read()

    def step_tick(self, n):
        self.tick = n
        if self._scripted:
            self._sample_scripted(n)
        due = self.due(n)
        if self.plan.jacobi:                       # every due unit sees the values held before this tick
            for rt in due:
                self._feed_inputs(rt, n)
            for rt in due:
                self._advance(rt, n)
        else:
            for rt in due:                         # Gauss–Seidel: fed, stepped, read, in listed order
                self.step_unit(rt, n)
        if self._stop is not None:                 # a unit asked to stop: the tick is complete, the run ends
            raise self._stop

    def channel_stats(self) -> dict:
        return {name: link.stats.as_dict(link.in_flight) for name, link in self.links.items()}

    def close(self):
        for rt in self.units.values():
            rt.loaded.close()
        self._folders.close()


class SimulationView:
    """What an observer may see of a running simulation: read-only probes, resolved once.

    Observers never touch the units' runtime: they ask for a probe of a port (a
    callable returning the port's current values) or of a network link, then call it.
    """

    def __init__(self, sim: Simulation):
        self._sim = sim
        self.scenario = sim.scenario

    @property
    def tick(self) -> int:
        return self._sim.tick

    def port_probe(self, port: Port):
        """() -> the port's current values: held outputs for outputs, an FMI get otherwise."""
        rt = self._sim.units[port.unit]
        if all(s.causality == "output" for s in port.scalars):
            outputs, positions = rt.outputs, np.array([rt.out_index[s.name] for s in port.scalars])
            return lambda: outputs[positions]
        return rt.loaded.block(port.scalars[0].type, port.vrs, variables=port.scalars).get

    def link_names(self) -> list[str]:
        return list(self._sim.links)

    def link_probe(self, name: str):
        """tick -> array [samples delivered so far, age of the held sample in s] of one link."""
        link = self._sim.links[name]
        return lambda tick: np.array([link.count, link.age(tick)])


def _ignore(*_args):
    pass


def _last_looks(observers, view, ticks_done: int) -> None:
    """The observers' looks after the last tick of a run a unit ended; a recorder whose grid misses it records
    a last row there (that time's values, whatever record.instant), as fmpy and fmusim keep the last sample."""
    for obs in observers:
        if is_due(ticks_done, obs.every):
            obs.step_complete(view, ticks_done)
        elif isinstance(obs, SignalSampler):
            SignalSampler.step_complete(obs, view, ticks_done)


def _converted(source, from_port: Port, to_port: Port):
    """``source`` with its values converted to the target's types where they differ (orchestrator/fmi/types.py:
    rounded, range-checked; validation allowed it, asked for with ``types: convert`` when lossy)."""
    a, b = from_port.scalars[0].type, to_port.scalars[0].type     # a port's elements share their variable's type
    if fmi_types.conversion(a, b) == "exact":
        return source                  # the target's view takes the held values exactly (integers in range)
    return lambda: fmi_types.convert(np.asarray(source()), a, b, from_port.label)


def run(scenario: Scenario, observers=(), log=None, native_loop: bool = True,
        native_loop_python: bool = True) -> dict:
    """Run to the end or to the first failure; always closes the units and finishes every observer.

    Observers are called in the order given (a recorder before the real-time pacer, so that
    a write uses the period's slack). Returns the run summary: completed flag, error, timing,
    channel statistics, and what each observer adds at the end (e.g. the pacer's deadlines).

    With ``native_loop`` (the default) the stretches of ticks in which only the group's units
    are due and only recorders look are stepped by the C loop of orchestrator/core/native_loop, with
    the same results; ``summary["native_loop"]`` says whether it was used, and if not, why.
    The group includes the units that run Python unless ``native_loop_python`` is False
    (then only the plain-C units are, as before).
    """
    sim = Simulation(scenario, log)
    view = SimulationView(sim)
    summary = {"completed": False, "error": None, "failed_unit": None, "failed_time": None}
    wall0 = time.perf_counter()
    ticks_done = 0
    started = []
    native = None
    try:
        sim.load()
        for obs in observers:
            obs.simulation_initialized(view)
            started.append(obs)
        native, summary["native_loop"] = native_loops.attach(sim, observers, native_loop and scenario.native_loop,
                                                              native_loop_python)
        in_python = [obs for obs in observers if native is None or obs not in native.samplers]
        schedules = {False: [(obs.every, obs.step_complete) for obs in observers],
                     True: [(obs.every, obs.step_complete) for obs in in_python]}
        n, total = 0, scenario.duration_ticks
        while n < total:
            end = native_loops.stretch_end(sim, native, n, total, in_python) if native else n
            stretch = end > n
            if stretch:
                try:
                    native.run(n, end)
                finally:
                    ticks_done = native.ticks_done
            else:
                if native is not None:
                    native.release_links()
                sim.step_tick(n)
                ticks_done = n + 1
            n = ticks_done
            for every, step_complete in schedules[stretch]:
                if is_due(ticks_done, every):
                    step_complete(view, ticks_done)
        summary["completed"] = True
    except SimulationStopped as stop:   # the unit's own request: complete up to its tick, its last sample kept
        ticks_done = stop.tick + 1
        _last_looks(started, view, ticks_done)
        summary.update(completed=True, terminated={"unit": stop.unit, "time": stop.time, "reason": stop.reason})
    except UnitFailure as e:
        if interrupts.signalled():      # the signal cut into a Python unit's step: the interrupt, not the unit
            summary.update(error=interrupts.signalled())
        else:
            summary.update(error=str(e), failed_unit=e.unit, failed_time=e.time)
    except KeyboardInterrupt as e:
        summary.update(error=interrupts.reason(e))
    except OSError as e:        # the recording's disk: full, gone, no permission
        summary.update(error=f"writing the results failed: {e}")
    finally:
        with interrupts.shielded():
            if native is not None:
                native.release_links()
            wall = time.perf_counter() - wall0
            sim_time = ticks_done * scenario.base_step
            summary.update(wall_time_s=wall, simulated_time_s=sim_time,
                           real_time_factor=(sim_time / wall) if wall > 0 else math.inf,
                           channels=sim.channel_stats())
            try:
                for obs in started:
                    summary.update(obs.simulation_finished(view, ticks_done) or {})
            finally:
                sim.close()
    return summary
