"""The native inner loop: many ticks of a group of FMUs per call, the master's Python not involved.

``group_loop.c`` (built by ``telecosim build`` into ``build/native_loop/``) steps the
*group*: every FMI 2.0 unit with numeric variables only, its connections, the network
links, the scripted inputs, and the recorder's rows. That includes the units whose FMU runs
Python (SlaveCell, the controllers, Vision): such an FMU is still a C library exporting
fmi2*, so C calls it like any other. ctypes releases the GIL for the call into the loop and
the unit's front end takes it for each FMI call (pythonfmu: PyGILState_Ensure). Units with
String variables and FMI 3.0 units stay in Python.
The master hands the loop a *stretch* of ticks in which no other unit is due and no other
observer looks (``stretch_end``); the C loop then executes the simulation's ``ExchangePlan``
(orchestrator/core/exchange.py) over it, doing per tick exactly what
the Python loop does, with the same FMI calls in the same order and the same floating-point
operations, so recordings are identical byte for byte (tests/orchestrator/test_native_loop.py).

A signal (Ctrl-C, SIGTERM) during a stretch runs Python's handler inside a Python unit's code;
the stretch runs under ``interrupts.deferred``, so the handler only notes it and the run stops
as interrupted when the stretch and its rows' hand-over are complete. A stretch with Python
units takes about ``MAX_PYTHON_STEPS`` of their steps at most (``stretch_ticks``), which bounds
that latency.

State moves between the two loops only at the edges of a stretch:
- a link's state (queue, held value, loss state, statistics) is copied into C when C
  first needs it and back when Python needs it (a Python tick, the end of the run); the
  random draws of the packets C will send on it in a stretch are taken beforehand by
  ``Link.draw_ahead`` (the same draws in the same order; the delays in ticks rounded by
  ``network.delay_ticks``), so C neither draws nor rounds;
- who is due at each tick of the stretch, and after which tick a row is recorded, is the
  plan's table (``ExchangePlan.due_table``), handed to C as data;
- scripted inputs are sampled by Python for the whole stretch beforehand (the same calls
  in the same order), C takes one sample per due tick;
- rows of a ``SignalSampler`` (the recorders) are built in C and handed to its ``keep``, row by
  row, or as one block to its ``keep_rows(block)`` if it has one.

Without the library (not built, or built by another compiler run that failed), with
``native_loop=False``, or with a channel whose loss model or order ``group_loop.c`` does not
implement (``group_implements``: a kind added to network.py before its C branch) the master
steps everything in Python and says why (``summary["native_loop"]``).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
from ctypes import POINTER, c_double, c_int, c_longlong, c_void_p
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from telecosim import paths
from telecosim.errors import BuildError, UnitFailure
from telecosim.orchestrator.core import interrupts
from telecosim.orchestrator.core.exchange import next_due
from telecosim.orchestrator.core.network import LOSS_KINDS, ORDERS
from telecosim.orchestrator.core.recorder import SignalSampler
from telecosim.orchestrator.fmi.fmu_loader import FMI2, LoadedUnit

SOURCE = Path(__file__).with_name("group_loop.c")
LIBRARY_DIR = paths.build_dir() / "native_loop"
LIBRARY = LIBRARY_DIR / "libgrouploop.so"
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared", "-fvisibility=hidden")
ABI_VERSION = 2
MAX_STRETCH = 4096        # ticks per call at most (bounds the row buffer and an interrupt's latency)
MIN_UNIT_STEPS = 24       # with units outside the group, a stretch with fewer unit steps runs in Python:
                          # handing the link state over costs more than it saves
MAX_PYTHON_STEPS = 256    # Python units' steps per stretch at most: bounds an interrupt's latency
                          # (experiment 1: 378 ticks, 0.126 s simulated, ~40 ms of wall time)

COPY_OUTPUT, COPY_LINK, COPY_COUNT, COPY_SCRIPTED = range(4)
TYPE_REAL, TYPE_INT = range(2)
FAIL_NONE, FAIL_SET, FAIL_STEP, FAIL_GET, FAIL_NONFINITE, FAIL_PROBE = range(6)


# ---------------------------------------------------------------- building

def _compiler() -> list[str]:
    return shlex.split(os.environ.get("CC") or "cc")


def _source_digest() -> str:
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest()


def _fingerprint() -> str:
    """What the build depends on: the source, the flags, the compiler (its --version)."""
    h = hashlib.sha256(_source_digest().encode())
    h.update(" ".join([*_compiler(), *CFLAGS]).encode())
    try:
        h.update(subprocess.run([*_compiler(), "--version"], capture_output=True, text=True, encoding="utf-8").stdout.encode())
    except OSError:
        pass
    return h.hexdigest()


def build(out_dir: Path = LIBRARY_DIR, force: bool = False) -> tuple[Path, bool]:
    """Compile group_loop.c into out_dir/libgrouploop.so if missing or stale: (path, rebuilt)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    library, stamp = out_dir / LIBRARY.name, out_dir / (LIBRARY.name + ".sha256")
    digest = _fingerprint()
    if not force and library.is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").split() == [digest, _source_digest()]:
        return library, False
    tmp = library.with_suffix(".so.tmp")
    cmd = [*_compiler(), *CFLAGS, str(SOURCE), "-o", str(tmp), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8")
    except OSError as e:
        raise BuildError(f"native loop: no C compiler ({e})") from None
    if proc.returncode != 0:
        raise BuildError(f"native loop: compilation failed ({shlex.join(cmd)}):\n{proc.stdout}{proc.stderr}")
    os.replace(tmp, library)
    stamp.write_text(f"{digest}\n{_source_digest()}\n", encoding="utf-8")     # the build's fingerprint, the source's digest
    return library, True


_LOADED: dict = {}


def load_library(path: Path = LIBRARY):
    """The loaded library, or a str saying why there is none."""
    path = Path(path)
    if str(path) in _LOADED:
        return _LOADED[str(path)]
    if not path.is_file():
        return f"{path} is not built (telecosim build builds it)"
    stamp = path.with_name(path.name + ".sha256")
    recorded = stamp.read_text(encoding="utf-8").split() if stamp.is_file() else []
    if len(recorded) != 2 or recorded[1] != _source_digest():     # built from another group_loop.c
        return f"{path} is older than {SOURCE.name} (telecosim build rebuilds it)"
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as e:
        return f"{path} cannot be loaded ({e})"
    if lib.group_abi_version() != ABI_VERSION:
        return f"{path} has ABI {lib.group_abi_version()}, expected {ABI_VERSION} (telecosim build rebuilds it)"
    lib.group_implements.argtypes = [c_int, c_int]
    lib.group_run.argtypes = [c_void_p, c_longlong, c_longlong]
    lib.group_run.restype = c_longlong
    _LOADED[str(path)] = lib
    return lib


# ---------------------------------------------------------------- the C structs

class Copy(ctypes.Structure):
    _fields_ = [("kind", c_int), ("n", c_int), ("dest", c_int), ("index", c_int),
                ("src", c_void_p), ("pos", c_void_p)]


class Block(ctypes.Structure):
    _fields_ = [("type", c_int), ("n", c_int), ("vr", c_void_p), ("fn", c_void_p), ("rbuf", c_void_p),
                ("ibuf", c_void_p), ("ncopies", c_int), ("copies", POINTER(Copy)), ("pos", c_int),
                ("fname", c_int)]


class Send(ctypes.Structure):
    _fields_ = [("link", c_int), ("n", c_int), ("pos", c_void_p), ("value", c_void_p)]


class Unit(ctypes.Structure):
    _fields_ = [("component", c_void_p), ("do_step", c_void_p), ("column", c_int), ("step_size", c_double),
                ("nin", c_int), ("inp", POINTER(Block)), ("nout", c_int), ("out", POINTER(Block)),
                ("outputs", c_void_p), ("noutputs", c_int), ("nsends", c_int), ("sends", POINTER(Send))]


class Link(ctypes.Structure):
    _fields_ = [("size", c_int), ("fifo", c_int), ("loss_model", c_int),
                ("fixed_ticks", c_longlong), ("base_step", c_double),
                ("p", c_double), ("p_good_to_bad", c_double), ("p_bad_to_good", c_double),
                ("loss_good", c_double), ("loss_bad", c_double),
                ("delays", c_void_p), ("draws", c_void_p), ("next_delay", c_int), ("next_draw", c_int),
                ("seq", c_longlong), ("last_arrival", c_longlong), ("bad_state", c_int), ("held", c_void_p),
                ("held_seq", c_longlong), ("held_send_tick", c_longlong), ("count", c_longlong),
                ("sent", c_longlong), ("lost", c_longlong), ("delivered", c_longlong), ("stale", c_longlong),
                ("max_age", c_double), ("head", c_int), ("len", c_int), ("cap", c_int),
                ("q_arrival", c_void_p), ("q_seq", c_void_p), ("q_send", c_void_p), ("q_value", c_void_p)]


class Scripted(ctypes.Structure):
    _fields_ = [("column", c_int), ("size", c_int), ("link", c_int), ("held", c_void_p),
                ("values", c_void_p), ("next", c_int)]


class Probe(ctypes.Structure):
    _fields_ = [("kind", c_int), ("n", c_int), ("src", c_void_p), ("pos", c_void_p),
                ("block", POINTER(Block)), ("component", c_void_p)]


class Error(ctypes.Structure):
    _fields_ = [("unit", c_int), ("kind", c_int), ("fname", c_int), ("status", c_int),
                ("position", c_int), ("tick", c_longlong)]


class Group(ctypes.Structure):
    _fields_ = [("nunits", c_int), ("units", POINTER(Unit)), ("nlinks", c_int), ("links", POINTER(Link)),
                ("nscripted", c_int), ("scripted", POINTER(Scripted)), ("jacobi", c_int),
                ("base_step", c_double), ("due", c_void_p), ("ncolumns_due", c_int), ("first_tick", c_longlong),
                ("record_column", c_int), ("nprobes", c_int),
                ("probes", POINTER(Probe)), ("nrecord_links", c_int), ("record_links", c_void_p),
                ("ncolumns", c_int), ("rows", c_void_p), ("max_rows", c_int), ("nrows", c_int),
                ("error", Error)]


def _address(fn) -> int:
    return ctypes.cast(fn, c_void_p).value


def _array(items, struct):
    return (struct * max(len(items), 1))(*items)


# ---------------------------------------------------------------- which units

def python_inside(rt) -> bool:
    """Whether the unit's FMU runs Python (pythonfmu's export library, Python sources in resources)."""
    root = Path(rt.loaded.slave.unzipDirectory)
    return any(root.glob("binaries/*/pythonfmu*")) or any((root / "resources").rglob("*.py"))


#: how the project's builders (fmus/builder) sign the units they build: the only ones the C loop steps
PROJECT_TOOL = "telecosim "


def group_member(rt, python_units: bool = True) -> str | None:
    """None if the unit can be stepped by the native loop, else why not."""
    if type(rt.loaded) is not LoadedUnit or rt.loaded.fmi is not FMI2:
        return "not an FMI 2.0 unit"
    if not str(getattr(rt.loaded.md, "generationTool", "") or "").startswith(PROJECT_TOOL):
        return "a foreign FMU (its request to stop, fmi2Discard with fmi2Terminated, is handled in Python)"
    if not python_units and python_inside(rt):
        return "runs Python (native_loop_python off)"
    if rt.text_block is not None or any(g.block.type == "String" for g in rt.inputs):
        return "has String variables"
    blocks = [g.block for g in rt.inputs] + [b for b, _ in rt.out_blocks]
    blocks += [rt.real_block] if rt.real_block is not None else []
    odd = sorted({b.type for b in blocks if b.buf._type_ not in (c_double, c_int)})    # TYPE_REAL, TYPE_INT
    if odd:
        return f"has {', '.join(odd)} variables the C loop cannot pass (it passes double and int)"
    return None


def unimplemented(lib) -> list[str]:
    """The loss models and orders of network.py's catalogue that the library does not implement."""
    kinds = [f"loss model {kind.name!r} (code {kind.code})" for kind in LOSS_KINDS.values()
             if not lib.group_implements(0, kind.code)]
    orders = [f"order {name!r} (code {code})" for name, code in ORDERS.items() if not lib.group_implements(1, code)]
    return kinds + orders


def declined_channel(lib, sim) -> str | None:
    """Why the C loop cannot carry one of the simulation's links (a loss model or order it lacks), or None."""
    for name, link in sim.links.items():
        cfg = link.config
        if not lib.group_implements(0, LOSS_KINDS[cfg.loss.model].code):
            return (f"link {name!r}: loss model {cfg.loss.model!r} is not in {SOURCE.name} "
                    f"(its branch in link_lost, docs/extending.md)")
        if not lib.group_implements(1, ORDERS[cfg.order]):
            return f"link {name!r}: order {cfg.order!r} is not in {SOURCE.name}"
    return None


class NativeLoop:
    """The C description of a simulation's native group and the state it shares with Python."""

    def __init__(self, lib, sim, members, samplers):
        self.lib = lib
        self.sim = sim
        self.members = members                      # UnitRuntime, listed order
        self.samplers = samplers                    # observers whose rows C builds
        self._keep = []                             # every buffer the structs point into
        self._fnames = []
        self.link_names = list(sim.links)
        self._link_index = {name: k for k, name in enumerate(self.link_names)}
        self._owned = [False] * len(self.link_names)   # C holds the link's current state
        self._queues = [None] * len(self.link_names)
        self._stretch_values = {}
        self._stretch_draws = {}
        self.member_names = {rt.config.name for rt in members}
        self.everyone = len(members) == len(sim.units)      # no unit outside: links never go back
        self.max_ticks = stretch_ticks([rt.config.step_ticks for rt in members if python_inside(rt)])
        self._build()

    # ------------------------------------------------------------ set-up

    def _np(self, values, dtype):
        arr = np.ascontiguousarray(values, dtype=dtype)
        self._keep.append(arr)
        return arr

    def _fname(self, name: str) -> int:
        self._fnames.append(name)
        return len(self._fnames) - 1

    def _positions(self, positions, size=None):
        if isinstance(positions, slice):
            positions = np.arange(size)[positions]
        return self._np(positions, np.int64)

    def _build(self):
        sim = self.sim
        self.links = _array([self._link_struct(sim.links[name]) for name in self.link_names], Link)
        self.scripted = _array([self._scripted_struct(k, inp, held, link)
                                for k, (inp, held, link) in enumerate(sim._scripted)], Scripted)
        self._scripted_held = [self._np(np.array(held["value"], dtype=float), float) for _, held, _ in sim._scripted]
        for k, s in enumerate(self.scripted[:len(sim._scripted)]):
            s.held = self._scripted_held[k].ctypes.data
        self.units = _array([self._unit_struct(k, rt) for k, rt in enumerate(self.members)], Unit)
        group = Group(nunits=len(self.members), units=self.units, nlinks=len(self.link_names), links=self.links,
                      nscripted=len(sim._scripted), scripted=self.scripted,
                      jacobi=int(sim.plan.jacobi), base_step=sim.scenario.base_step, record_column=-1)
        self.group = group
        self._senders = self._sender_columns()
        self._recording(group)

    def _sender_columns(self) -> dict:
        """Link position -> the table's column of what sends on it in C (a member, a scripted input)."""
        senders = {}
        for k, rt in enumerate(self.members):
            for link, _ in rt.sends:
                senders[self._link_index[link.name]] = k
        for k, (_, _, link) in enumerate(self.sim._scripted):
            if link is not None:
                senders[self._link_index[link.name]] = len(self.members) + k
        return senders

    def _table(self, n0: int, n1: int) -> np.ndarray:
        """The plan's table of ticks [n0, n1): who is due (members, scripted inputs), then whether a row follows."""
        plan = self.sim.plan
        steps = [rt.config.step_ticks for rt in self.members] + [inp.rate_ticks for inp, _, _ in self.sim._scripted]
        table = plan.due_table(n0, n1, steps)
        if self.group.record_column >= 0:        # a row after tick n when n + 1 is a recording tick
            table = np.hstack([table, plan.due_table(n0 + 1, n1 + 1, [plan.record_ticks])])
        return np.ascontiguousarray(table)

    def _link_struct(self, link) -> Link:
        cfg, loss = link.config, link.config.loss
        spec = next(spec for spec in self.sim.plan.links if spec.name == link.name)
        held = self._np(np.zeros(len(link.held)), float)
        return Link(size=len(link.held), fifo=int(cfg.order == "fifo"), loss_model=LOSS_KINDS[loss.model].code,
                    fixed_ticks=spec.delay_ticks or 0, base_step=link.base_step, p=loss.p,
                    p_good_to_bad=loss.p_good_to_bad, p_bad_to_good=loss.p_bad_to_good,
                    loss_good=loss.loss_good, loss_bad=loss.loss_bad, held=held.ctypes.data)

    def _scripted_struct(self, k, inp, held, link) -> Scripted:
        return Scripted(column=len(self.members) + k, size=len(np.atleast_1d(held["value"])),
                        link=-1 if link is None else self._link_index[link.name])

    def _unit_struct(self, k, rt) -> Unit:
        inputs = [self._input_block(rt, group) for group in rt.inputs]
        outputs = []
        if rt.real_block is not None:
            outputs.append(self._block(rt.real_block, rt.real_block._get, f"fmi2Get{rt.real_block.type}"))
        for block, positions in rt.out_blocks:
            outputs.append(self._block(block, block._get, f"fmi2Get{block.type}", pos=positions.start))
        sends = []
        for link, positions in rt.sends:
            pos = self._positions(positions, len(rt.outputs))
            sends.append(Send(link=self._link_index[link.name], n=len(pos), pos=pos.ctypes.data,
                              value=self._np(np.zeros(len(pos)), float).ctypes.data))
        keep = [_array(inputs, Block), _array(outputs, Block), _array(sends, Send)]
        self._keep += keep
        return Unit(component=rt.loaded._component, do_step=_address(rt.loaded._do_step),
                    column=k, step_size=rt.step_size, nin=len(inputs), inp=keep[0],
                    nout=len(outputs), out=keep[1], outputs=rt.outputs.ctypes.data, noutputs=len(rt.outputs),
                    nsends=len(sends), sends=keep[2])

    def _block(self, block, fn, fname, copies=(), pos=0) -> Block:
        real = block.type == "Real"
        buf = ctypes.addressof(block.buf)
        ncopies, copies = len(copies), _array(list(copies), Copy)
        self._keep.append(copies)
        return Block(type=TYPE_REAL if real else TYPE_INT, n=block.n, vr=ctypes.addressof(block.vr),
                     fn=_address(fn), rbuf=buf if real else None, ibuf=None if real else buf,
                     ncopies=ncopies, copies=copies, pos=pos, fname=self._fname(fname))

    def _input_block(self, rt, group) -> Block:
        copies = [self._copy(feed, dest) for (dest, _), feed in zip(group.copies, group.feeds)]
        return self._block(group.block, group.block._set, f"fmi2Set{group.block.type}", copies)

    def _copy(self, feed, dest: slice) -> Copy:
        kind, ref = feed.origin
        n = dest.stop - dest.start
        if kind == "output":
            src_rt, positions = ref
            pos = self._positions(positions, len(src_rt.outputs))
            return Copy(kind=COPY_OUTPUT, n=n, dest=dest.start, src=src_rt.outputs.ctypes.data, pos=pos.ctypes.data)
        if kind == "scripted":
            return Copy(kind=COPY_SCRIPTED, n=n, dest=dest.start, index=ref)
        return Copy(kind=COPY_LINK if kind == "link" else COPY_COUNT, n=n, dest=dest.start,
                    index=self._link_index[ref.name])

    def _recording(self, group):
        """Row layout of SignalSampler: time, each recorded port, per link its count and age."""
        sim = self.sim
        if not self.samplers:
            return
        probes = []
        for port in sim.plan.record:
            rt = sim.units[port.unit]
            if all(s.causality == "output" for s in port.scalars):
                pos = self._np([rt.out_index[s.name] for s in port.scalars], np.int64)
                probes.append(Probe(kind=0, n=len(pos), src=rt.outputs.ctypes.data, pos=pos.ctypes.data))
            else:
                block = rt.loaded.block(port.scalars[0].type, port.vrs)
                self._keep.append(block)
                cblock = _array([self._block(block, block._get, f"fmi2Get{block.type}")], Block)
                self._keep.append(cblock)
                probes.append(Probe(kind=1, n=block.n, block=cblock, component=rt.loaded._component))
        self.ncolumns = 1 + sum(p.n for p in probes) + 2 * len(self.link_names)
        self.max_rows = MAX_STRETCH // sim.plan.record_ticks + 1
        self.rows = self._np(np.zeros((self.max_rows, self.ncolumns)), float)
        record_links = self._np(np.arange(len(self.link_names)), np.int32)
        self.probes = _array(probes, Probe)
        group.record_column = len(self.members) + len(sim._scripted)     # the table's last column
        group.nprobes, group.probes = len(probes), self.probes
        group.nrecord_links, group.record_links = len(self.link_names), record_links.ctypes.data
        group.ncolumns, group.rows, group.max_rows = self.ncolumns, self.rows.ctypes.data, self.max_rows

    # ------------------------------------------------------------ link state in and out

    def _take_links(self, reserve: int) -> None:
        """Copy into C every link state it does not hold yet, with room for ``reserve`` more packets."""
        for k, name in enumerate(self.link_names):
            link, c = self.sim.links[name], self.links[k]
            if self._owned[k]:
                if c.head + c.len + reserve > c.cap:
                    self._grow(k, c.len + reserve)
                continue
            queue = sorted(link._queue, key=lambda entry: (entry[0], entry[1]))
            self._grow(k, len(queue) + reserve)
            arrival, seq, send, value = self._queues[k]
            for i, (a, s, t, v) in enumerate(queue):
                arrival[i], seq[i], send[i] = a, s, t
                value[i] = v
            c.head, c.len = 0, len(queue)
            c.seq, c.last_arrival, c.bad_state = link._seq, link._last_arrival, int(link._bad_state)
            np.ctypeslib.as_array((c_double * c.size).from_address(c.held))[:] = link.held
            c.held_seq, c.held_send_tick, c.count = link.held_seq, link.held_send_tick, link.count
            st = link.stats
            c.sent, c.lost, c.delivered, c.stale, c.max_age = st.sent, st.lost, st.delivered, st.stale, st.max_age
            self._owned[k] = True

    def _grow(self, k: int, need: int) -> None:
        """Queue arrays of link k with capacity >= need, keeping its entries (moved to the front)."""
        queues, c = self._queues, self.links[k]
        old = queues[k]
        cap = max(64, 2 * need)
        if old is not None and len(old[0]) >= need:
            return
        new = (np.zeros(cap, np.int64), np.zeros(cap, np.int64), np.zeros(cap, np.int64),
               np.zeros((cap, c.size)))
        if old is not None and c.len:
            for a, b in zip(new, old):
                a[:c.len] = b[c.head:c.head + c.len]
            c.head = 0
        queues[k] = new
        c.cap = cap
        c.q_arrival, c.q_seq, c.q_send, c.q_value = (a.ctypes.data for a in new)

    def _publish_links(self) -> None:
        """What observers read of a link (held value, counts, statistics), from C's state."""
        for k, name in enumerate(self.link_names):
            if self._owned[k]:
                self._publish(self.sim.links[name], self.links[k])

    def _publish(self, link, c) -> None:
        link.held = np.ctypeslib.as_array((c_double * c.size).from_address(c.held)).copy()
        link.held_seq, link.held_send_tick, link.count = c.held_seq, c.held_send_tick, c.count
        link._seq, link._last_arrival, link._bad_state = c.seq, c.last_arrival, bool(c.bad_state)
        st = link.stats
        st.sent, st.lost, st.delivered, st.stale, st.max_age = c.sent, c.lost, c.delivered, c.stale, c.max_age

    def release_links(self) -> None:
        """Hand every link's whole state back to Python (before a Python tick, at the end)."""
        for k, name in enumerate(self.link_names):
            if not self._owned[k]:
                continue
            link, c = self.sim.links[name], self.links[k]
            self._publish(link, c)
            arrival, seq, send, value = self._queues[k]
            span = range(c.head, c.head + c.len)
            link._queue = [(int(arrival[i]), int(seq[i]), int(send[i]), value[i].copy()) for i in span]
            self._owned[k] = False      # a sorted list is a heap: heapq pops it in the same order

    # ------------------------------------------------------------ stepping

    def _draw_links(self, n0: int, table: np.ndarray) -> None:
        """Each link's random draws for the packets C sends on it in this stretch (the table says how many)."""
        for k, column in self._senders.items():
            link, c = self.sim.links[self.link_names[k]], self.links[k]
            delays, draws = link.draw_ahead(int(table[:, column].sum()))
            self._stretch_draws[k] = (delays, draws)              # alive during the call
            c.delays = None if delays is None else delays.ctypes.data
            c.draws = None if draws is None else draws.ctypes.data
            c.next_delay = c.next_draw = 0

    def _sample_scripted(self, n0: int, n1: int) -> None:
        """Python's samples of every scripted input for ticks [n0, n1), input by input.

        The Python loop samples them tick by tick; each input's signal reads only its own state
        (its sample count, its own noise generator: orchestrator/core/resolve.py), so the values are the same.
        """
        for k, (inp, held, _link) in enumerate(self.sim._scripted):
            self._scripted_held[k][:] = held["value"]    # what Python ticks sampled since the last stretch
            first = next_due(n0, inp.rate_ticks)
            count = len(range(first, n1, inp.rate_ticks))
            if not count:
                self.scripted[k].values = None
                continue
            assert first == held["samples"] * inp.rate_ticks, (first, held["samples"])
            values = np.ascontiguousarray(self.sim.scripted_samples(k).take(held["samples"], count))
            held["value"], held["samples"] = values[-1].copy(), held["samples"] + count
            self._stretch_values[k] = values          # alive during the call
            self.scripted[k].values = values.ctypes.data

    def run(self, n0: int, n1: int) -> None:
        """Ticks [n0, n1) in C; rows to the samplers; raises UnitFailure as the Python loop does.

        ``ticks_done`` says how far the run got. A signal arriving during the C call or the rows'
        hand-over is raised after both (``interrupts.deferred``): the stretch counts whole and
        every row of it is recorded."""
        self.ticks_done = n0
        self._take_links(n1 - n0 + 1)
        self._sample_scripted(n0, n1)
        table = self._table(n0, n1)
        self.group.due, self.group.ncolumns_due, self.group.first_tick = table.ctypes.data, table.shape[1], n0
        self._draw_links(n0, table)
        with interrupts.deferred():     # a signal during the stretch or its hand-over: raised after both
            done = self.lib.group_run(ctypes.byref(self.group), n0, n1)
            failed = self.group.error.kind not in (FAIL_NONE, FAIL_PROBE)
            self.ticks_done = n0 + done
            self.sim.tick = n0 + done if failed else n0 + done - 1    # the Python loop's: the tick it stepped last
            self._publish_links()
            self._hand_over_rows()
        if self.group.error.kind != FAIL_NONE:
            self._raise(self.group.error)

    def _hand_over_rows(self) -> None:
        rows = self.group.nrows
        if not rows or not self.samplers:
            return
        block = self.rows[:rows].copy()
        for sampler in self.samplers:
            keep_rows = getattr(sampler, "keep_rows", None)    # a sampler may take a block at once
            if keep_rows is not None:
                keep_rows(block)
            else:
                for row in block:
                    sampler.keep(row)

    def _raise(self, err) -> None:
        sim = self.sim
        if err.kind == FAIL_PROBE:
            raise FMICallException(function=self._fnames[err.fname], status=err.status)
        rt = self.members[err.unit]
        name = rt.config.name
        t = err.tick * sim.scenario.base_step
        last = sim._last_message(name)
        if err.kind == FAIL_SET:
            e = FMICallException(function=self._fnames[err.fname], status=err.status)
            raise UnitFailure(name, t, f"setting inputs: {e}; {last}")
        if err.kind == FAIL_STEP:
            e = FMICallException(function="fmi2DoStep", status=err.status)
            raise UnitFailure(name, t, f"doStep: {e}; {last}")
        t = t + rt.step_size
        if err.kind == FAIL_GET:
            e = FMICallException(function=self._fnames[err.fname], status=err.status)
            raise UnitFailure(name, t, f"reading outputs: {e}; {last}")
        bad = rt.out_names[err.position]
        raise UnitFailure(name, t, f"output '{bad}' is not finite ({rt.outputs[rt.out_index[bad]]})")


def native_samplers(sim, observers) -> tuple[list, list]:
    """(observers whose rows C can build, the others): plain SignalSamplers of end-of-step rows
    whose probes C can read (outputs of any unit; inputs and locals only of group units)."""
    native, other = [], []
    for obs in observers:
        plain = (isinstance(obs, SignalSampler) and "step_complete" not in vars(obs)
                 and type(obs).step_complete is SignalSampler.step_complete
                 and obs.every == sim.plan.record_ticks)
        (native if plain else other).append(obs)
    return native, other


def stretch_ticks(python_steps: list[int]) -> int:
    """The longest stretch: MAX_STRETCH ticks, or fewer, MAX_PYTHON_STEPS over the Python units'
    steps per tick (``python_steps``: each one's step in ticks), so that they take about
    MAX_PYTHON_STEPS steps in it (one more each at most, for a step at the stretch's first tick)."""
    per_tick = sum(1 / st for st in python_steps)
    if per_tick == 0:
        return MAX_STRETCH
    return max(1, min(MAX_STRETCH, int(MAX_PYTHON_STEPS / per_tick)))


def attach(sim, observers, enabled: bool = True, python_units: bool = True):
    """(NativeLoop or None, why it is or is not used, as a dict for the run summary).

    ``python_units=False`` keeps the units that run Python out of the group (in the Python loop)."""
    if not enabled:
        return None, {"used": False, "reason": "switched off (native_loop: false in the scenario, or run(native_loop=False))"}
    lib = load_library()
    if isinstance(lib, str):
        return None, {"used": False, "reason": lib}
    declined = declined_channel(lib, sim)
    if declined:
        return None, {"used": False, "reason": declined}
    members, outside = [], {}
    for name, rt in sim.units.items():
        why = group_member(rt, python_units)
        if why is None:
            members.append(rt)
        else:
            outside[name] = why
    if not members:
        return None, {"used": False, "reason": "no unit the C loop can step", "outside": outside}
    samplers, _ = native_samplers(sim, observers)
    member_names = {rt.config.name for rt in members}
    for port in sim.plan.record:
        outputs = all(s.causality == "output" for s in port.scalars)
        if not outputs and port.unit not in member_names:
            samplers = []       # an input of a unit outside the group: its rows stay in Python
    loop = NativeLoop(lib, sim, members, samplers)
    if any(len(sampler.columns) != loop.ncolumns for sampler in samplers):   # a sampler of another layout
        loop.samplers, loop.group.record_column = [], -1
    return loop, {"used": True, "units": [rt.config.name for rt in members], "outside": outside,
                  "rows_in_c": bool(loop.samplers)}


def stretch_end(sim, loop, n: int, total: int, python_observers) -> int:
    """Where a native stretch from tick n ends: the tick at which Python must act next (a unit
    outside the group due, an observer's look), or n when the stretch is not worth it.

    With every unit in the group any stretch is worth it: the links stay in C (observers read
    what each stretch publishes), so nothing is handed over between stretches."""
    end = min(total, n + loop.max_ticks)
    for obs in python_observers:
        end = min(end, (n // obs.every + 1) * obs.every)
    if loop.everyone:
        return end
    for name, rt in sim.units.items():
        if name not in loop.member_names:
            end = min(end, next_due(n, rt.config.step_ticks))
    steps = sum(len(range(next_due(n, rt.config.step_ticks), end, rt.config.step_ticks)) for rt in loop.members)
    return end if steps >= MIN_UNIT_STEPS else n


